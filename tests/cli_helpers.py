"""Shared by the CLI tests: run ``dads`` in a subprocess, and the overrides of a tiny run."""

import os
import subprocess
import sys

TINY = ["--total-env-steps", "300", "--collect-steps", "100", "--initial-collect-steps", "100",
        "--dynamics-steps", "2", "--agent-steps", "2", "--batch-size", "32",
        "--num-alt-skills", "8", "--eval-skills", "4", "--episode-length", "60",
        "--no-progress"]  # fmt: skip
"""A few hundred steps of a DADS run (``--num-alt-skills`` is DADS's own field)."""
TINY_DIAYN = [a for a in TINY if a not in ("--num-alt-skills", "8")]
"""``TINY`` for a DIAYN run: a DIAYN run refuses DADS's ``--num-alt-skills``."""


def dads(*args, timeout=300):
    return subprocess.run([sys.executable, "-m", "dads.cli", *map(str, args)], capture_output=True,
                          text=True, timeout=timeout)  # fmt: skip


def one_line_error(r, needle):
    """Exit status 2, exactly one non-empty stderr line containing ``needle``, no traceback."""
    lines = [ln for ln in r.stderr.splitlines() if ln.strip()]
    return r.returncode == 2 and "Traceback" not in r.stderr and len(lines) == 1 and needle in lines[0]


def refused(capsys, needle, *argv) -> bool:
    """``dads.cli.main`` in-process (no JAX start-up per call, for refusals that stop before any
    work): exit status 2 and exactly one stderr line, containing ``needle``."""
    from dads.cli import main

    try:
        code = main([str(a) for a in argv])
    except SystemExit as e:  # argparse's errors exit from the parser
        code = e.code
    err = [ln for ln in capsys.readouterr().err.splitlines() if ln.strip()]
    return code == 2 and len(err) == 1 and needle in err[0]


def ran(capsys, *argv, in_subprocess: bool) -> str:
    """The stdout of ``dads ARGV``, which must exit 0 (the stderr's tail if not): in a subprocess
    (what a user runs), or through ``dads.cli.main`` in this process (no start-up of Python, JAX
    and MuJoCo; the test process's compiled programs reused), for the variants of a command one
    subprocess already covers."""
    if in_subprocess:
        r = dads(*argv)
        assert r.returncode == 0, r.stderr[-2000:]
        return r.stdout
    from dads.cli import main

    assert main([str(a) for a in argv]) == 0
    return capsys.readouterr().out


def forbid_compiled_init(monkeypatch) -> None:
    """Make ``Models.init_fast`` fail: loading a run reads its checkpoint into ``Models.template``
    (shapes only) and must compile no initialisation."""
    from dads.runs import Models

    def compiled_init(self, key):
        raise AssertionError("loading a run compiled an initialisation (its template is shapes only)")

    monkeypatch.setattr(Models, "init_fast", compiled_init)


def no_jax_cache_env(own_cache=None) -> dict[str, str]:
    """The environment without the suite's JAX compilation cache (see conftest): for processes a
    test kills, which could otherwise leave a torn entry in it. Without ``own_cache`` nothing is
    cached (nor in the CLI's own cache in the user's cache directory: ``DADS_JAX_CACHE=off``);
    with it, the CLI's own cache in that directory, which drops torn entries when a process
    starts (``dads.jax_cache``): for a test whose processes run one after another, so that a
    resumed process loads what a killed one compiled."""
    env = {k: v for k, v in os.environ.items() if k != "JAX_COMPILATION_CACHE_DIR"}
    return {**env, "DADS_JAX_CACHE": "off" if own_cache is None else str(own_cache)}


def point_mass_spec():
    """The EnvSpec of the point-mass (what an untrained test run is built for)."""
    from dads.envs import EnvSpec

    return EnvSpec("point-mass", 3, 2, (0, 1), (0, 1))


def checkpoint_meta(it: int) -> dict:
    """The metadata of a test checkpoint of iteration ``it`` (counters and generator states)."""
    import numpy as np

    return {"iteration": it, "env_steps": 1000 + 400 * it, "episodes": it,
            "rng": {"collector": np.random.default_rng(0).bit_generator.state,
                    "sample": np.random.default_rng(1).bit_generator.state}}  # fmt: skip


def untrained_run(tmp_path, iterations=(1, 2), kept=()):
    """A run directory with config.json, env_spec.json, and untrained checkpoints of ``iterations``
    (rotating) and ``kept`` (checkpoints/kept/): (run, models)."""
    import json

    import jax

    from dads import checkpoint
    from dads.config import preset_config
    from dads.runs import Models, checkpoint_path, kept_dir, spec_to_json

    run = tmp_path / "run"
    cfg = preset_config("point-mass", hidden=16, run_dir=str(run))
    (run / "checkpoints").mkdir(parents=True)
    (run / "config.json").write_text(cfg.to_json())
    (run / "env_spec.json").write_text(json.dumps(spec_to_json(point_mass_spec())))
    models = Models.build(cfg, point_mass_spec())
    for it in iterations:
        checkpoint.save(checkpoint_path(run, it), models.init_fast(jax.random.PRNGKey(it)),
                        checkpoint_meta(it))  # fmt: skip
    for it in kept:
        kept_dir(run).mkdir(parents=True, exist_ok=True)
        checkpoint.save(kept_dir(run) / f"ckpt_{it:06d}.npz", models.init_fast(jax.random.PRNGKey(it)),
                        checkpoint_meta(it))  # fmt: skip
    return run, models
