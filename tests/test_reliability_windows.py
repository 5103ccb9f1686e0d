"""Run directories under faults, the windows of issue 20 that tests/test_reliability_files.py does not
cover: 2 (stopped during the initial collection), 4 (stopped between the final checkpoint and
summary.json), 6 (readers racing the rotation), 7 (export over a run), 9 (resume with changed
flags) and 10 (SIGINT and SIGTERM). docs/reliability.md lists them."""

import csv
import fcntl
import json
import os
import shutil
import signal
import subprocess
import sys
import time
import warnings
from pathlib import Path

import jax
import pytest
from cli_helpers import checkpoint_meta, dads, refused, untrained_run

from dads import checkpoint
from dads.config import preset_config
from dads.envs import EnvSpec
from dads.method import get_method
from dads.runs import checkpoint_path, list_checkpoints, load_latest, load_run

SMALL = ["--checkpoint-every", "1", "--eval-every", "0", "--hidden", "16", "--num-alt-skills", "4",
         "--no-progress"]  # fmt: skip
"""A point-mass run of 1000 initial steps and 400 per iteration."""
SKILLS = Path(__file__).parents[1] / "pretrained" / "point-mass-dads"


def _rows(run):
    with open(run / "metrics.csv", newline="") as f:
        return list(csv.DictReader(f))


def _iterations(run):
    return [int(r["iteration"]) for r in _rows(run)]


def _spec():
    return EnvSpec("point-mass", 3, 2, (0, 1), (0, 1))


@pytest.fixture(scope="module")
def finished(tmp_path_factory):
    """One finished SMALL run of 2 iterations (trained in-process once); tests copy it."""
    from dads.cli import main

    run = tmp_path_factory.mktemp("finished") / "run"
    assert main(["train", "--run-dir", str(run), "--total-env-steps", "1800", *SMALL]) == 0
    return run


def _copy(run, tmp_path, name="run"):
    return Path(shutil.copytree(run, tmp_path / name))


# ---- 2. stopped during the initial collection -------------------------------------------------


class _Killed(BaseException):
    """What a SIGKILL leaves: the process stops where it is, nothing after runs."""


def _stopped_in_initial_collection(run, monkeypatch):
    from dads.cli import main
    from dads.collect import Collector

    def killed(self, *args, **kwargs):
        raise _Killed

    with monkeypatch.context() as m:
        m.setattr(Collector, "collect", killed)
        with pytest.raises(_Killed):
            main(["train", "--run-dir", str(run), "--total-env-steps", "1400", *SMALL])
    assert (run / "metrics.csv").is_file() and (run / "config.json").is_file() and not list_checkpoints(run)


@pytest.mark.parametrize("how", ["train", "resume"])
def test_a_run_stopped_during_the_initial_collection_starts_over(tmp_path, monkeypatch, capsys, how):
    from dads.cli import main

    run = tmp_path / "run"
    _stopped_in_initial_collection(run, monkeypatch)
    again = (["train", "--run-dir", str(run), "--total-env-steps", "1400", *SMALL] if how == "train"
             else ["train", "--resume", str(run), "--no-progress"])  # fmt: skip
    with pytest.warns(UserWarning, match="stopped before its first checkpoint: starting it over"):
        assert main(again) == 0, capsys.readouterr().err
    assert _iterations(run) == [1] and [int(r["env_steps"]) for r in _rows(run)] == [1400]
    assert json.loads((run / "summary.json").read_text())["env_steps"] == 1400
    assert [p.name for p in list_checkpoints(run)] == ["ckpt_000001.npz", "ckpt_000000.npz"]


def _config_only(run, **fields):
    run.mkdir(parents=True, exist_ok=True)
    cfg = preset_config("point-mass", run_dir=str(run), **fields)
    (run / "config.json").write_text(cfg.to_json())
    return cfg


@pytest.mark.parametrize("holds", ["exported", "rows", "summary"])
def test_a_directory_with_no_checkpoint_that_is_no_stopped_run_is_refused_the_same_both_ways(
        tmp_path, capsys, holds):  # fmt: skip
    from dads.cli import main

    run = tmp_path / "run"
    _config_only(run)
    (run / "metrics.csv").write_text("iteration,env_steps\n1,1400\n" if holds == "rows" else "iteration\n")
    marker = {"exported": "model.npz", "rows": "metrics.csv", "summary": "summary.json"}[holds]
    if holds != "rows":
        (run / marker).write_bytes(b"{}")
    before = {p.name: p.read_bytes() for p in run.iterdir()}
    lines = []
    for argv in (["train", "--run-dir", str(run)], ["train", "--resume", str(run)]):
        assert main(argv) == 2
        err = [ln for ln in capsys.readouterr().err.splitlines() if ln.strip()]
        assert len(err) == 1 and "no checkpoints to resume from; choose a new --run-dir" in err[0], err
        assert marker in err[0] and "--resume it" not in err[0]
        lines.append(err[0])
    assert lines[0] == lines[1]  # the two commands say the same thing
    assert {p.name: p.read_bytes() for p in run.iterdir()} == before  # nothing created or removed


# ---- 4. stopped between the final checkpoint and summary.json ----------------------------------


def test_a_summary_lost_after_the_final_checkpoint_is_rebuilt_as_the_run_wrote_it(finished, tmp_path, capsys):
    from dads.cli import main

    run = _copy(finished, tmp_path)
    original = json.loads((run / "summary.json").read_text())
    assert original["eval_reward"] is not None and original["final_intrinsic_reward"] is not None
    metrics = (run / "metrics.csv").read_text()
    (run / "summary.json").unlink()  # what a kill right after the final checkpoint leaves
    assert main(["train", "--resume", str(run), "--no-progress"]) == 0
    rebuilt = json.loads((run / "summary.json").read_text())
    assert json.loads(capsys.readouterr().out) == rebuilt
    assert {k: v for k, v in rebuilt.items() if k != "seconds"} == {
        k: v for k, v in original.items() if k != "seconds"}  # fmt: skip
    assert (run / "metrics.csv").read_text() == metrics  # nothing trained again
    (line,) = (run / "resumes.jsonl").read_text().splitlines()
    assert json.loads(line)["from_iteration"] == 2 and json.loads(line)["overrides"] == {}


def test_an_mbrl_summary_lost_after_the_final_checkpoint_is_rebuilt(tmp_path, capsys):
    from dads.cli import main

    run = tmp_path / "mbrl"
    assert main(["mbrl", "--env", "point-mass", "--total-env-steps", "400", "--initial-collect-steps", "200",
                 "--collect-steps", "200", "--hidden", "16", "--plan-candidates", "4", "--plan-refinements",
                 "1", "--plan-horizon", "3", "--dynamics-steps", "2", "--episode-length", "20",
                 "--run-dir", str(run), "--no-progress"]) == 0  # fmt: skip
    original = json.loads((run / "summary.json").read_text())
    assert "eval_delta" in original and "model_nll" in original
    (run / "summary.json").unlink()
    capsys.readouterr()
    assert main(["mbrl", "--resume", str(run), "--no-progress"]) == 0
    rebuilt = json.loads((run / "summary.json").read_text())
    assert {k: v for k, v in rebuilt.items() if k != "seconds"} == {
        k: v for k, v in original.items() if k != "seconds"}  # fmt: skip


# ---- 6. readers racing the rotation ------------------------------------------------------------


def _training_run(tmp_path, iterations):
    """A run directory with config.json, env_spec.json and checkpoints of ``iterations``."""
    return untrained_run(tmp_path, iterations)


def _save(run, models, it):
    checkpoint.save(checkpoint_path(run, it), models.init_fast(jax.random.PRNGKey(it)), checkpoint_meta(it))


def _rotate_after_listing(monkeypatch, run, models, rotations):
    """``list_checkpoints`` as a reader sees it while the run trains with --checkpoint-every 1: by
    the time the listed files are opened, the rotation has replaced all of them (``rotations``
    times)."""
    import dads.runs

    real, calls = dads.runs.list_checkpoints, []

    def listing(run_dir):
        listed = real(run_dir)
        if len(calls) < rotations:
            calls.append(1)
            newest = int(listed[0].name[5:11])
            for it in range(newest + 1, newest + 4):  # three new checkpoints, the listed ones deleted
                _save(run, models, it)
            for p in listed:
                p.unlink()
        return listed

    monkeypatch.setattr(dads.runs, "list_checkpoints", listing)
    return calls


@pytest.mark.parametrize("reader", ["load_latest", "load_run"])
def test_a_reader_lists_again_when_the_rotation_deletes_what_it_listed(tmp_path, monkeypatch, reader):
    run, models = _training_run(tmp_path, [1, 2, 3])
    calls = _rotate_after_listing(monkeypatch, run, models, rotations=2)
    with warnings.catch_warnings():
        warnings.simplefilter("error")  # a rotated checkpoint is not a corrupt one: no warning
        meta = load_latest(models, run)[1] if reader == "load_latest" else load_run(run).meta
    assert len(calls) == 2 and meta["iteration"] == 9  # the newest after two rotations


def test_a_reader_gives_up_on_a_run_that_keeps_rotating_with_one_line(tmp_path, monkeypatch):
    run, models = _training_run(tmp_path, [1, 2, 3])
    _rotate_after_listing(monkeypatch, run, models, rotations=100)
    with pytest.raises(checkpoint.CheckpointError, match="no readable checkpoint"):
        load_latest(models, run)


def test_the_rotation_deletes_old_checkpoints_only_once_the_new_one_is_complete(tmp_path, monkeypatch):
    from dads import run_dir

    run, models = _training_run(tmp_path, [1, 2, 3])
    real, seen = checkpoint.save, []

    def save(path, *args, **kwargs):
        real(path, *args, **kwargs)
        seen.append(sorted(p.name for p in list_checkpoints(run)))  # right after the rename

    monkeypatch.setattr(checkpoint, "save", save)
    tree = models.init_fast(jax.random.PRNGKey(0))
    run_dir.save_rotating(run, 4, tree, {"iteration": 4}, {})
    assert seen == [["ckpt_000001.npz", "ckpt_000002.npz", "ckpt_000003.npz", "ckpt_000004.npz"]]
    assert [p.name for p in list_checkpoints(run)] == [f"ckpt_00000{i}.npz" for i in (4, 3, 2)]


# ---- 7. export over a run -----------------------------------------------------------------------


def _tree_bytes(d):
    return {str(p.relative_to(d)): p.read_bytes() for p in sorted(Path(d).rglob("*")) if p.is_file()}


def test_export_never_writes_into_a_run_directory_even_with_force(finished, tmp_path, capsys):
    other = _copy(finished, tmp_path, "other")  # a training run
    exported = tmp_path / "exported"
    exported.mkdir()
    (exported / "config.json").write_text("{}")  # an exported run's marker (no checkpoints/)
    for out in (other, exported):
        before = _tree_bytes(out)
        for force in ([], ["--force"]):
            assert refused(capsys, "dads export never writes into a run directory",
                           "export", "--run", finished, "--out", out, *force)  # fmt: skip
        assert _tree_bytes(out) == before
    from dads.config import ConfigError
    from dads.runs import export_run

    before = _tree_bytes(other)
    with pytest.raises(ConfigError, match="holds a run"):  # the library refuses too
        export_run(finished, other)
    assert _tree_bytes(other) == before


@pytest.mark.parametrize("stage", ["model", "config"])
def test_an_export_stopped_midway_leaves_no_half_run(finished, tmp_path, capsys, monkeypatch, stage):
    # config.json is what makes a directory a run (holds_run): it is written last, atomically, so an
    # export killed before it ends leaves files that are not a run, and the same command with
    # --force writes a whole one over them (a half run with config.json and no model would be
    # refused by every later export and by every command that loads it)
    from dads import checkpoint
    from dads.cli import main

    out = tmp_path / "out"
    real_save, real_atomic = checkpoint.save, checkpoint.atomic_write_bytes

    def save(path, *args, **kwargs):
        if stage == "model":
            raise _Killed
        return real_save(path, *args, **kwargs)

    def torn(f):  # killed while it writes config.json
        f.write(b'{"alg')
        raise _Killed

    def atomic(path, write):
        return real_atomic(path, torn if stage == "config" and Path(path).name == "config.json" else write)

    monkeypatch.setattr(checkpoint, "save", save)
    monkeypatch.setattr(checkpoint, "atomic_write_bytes", atomic)
    with pytest.raises(_Killed):
        main(["export", "--run", str(finished), "--out", str(out)])
    monkeypatch.undo()
    capsys.readouterr()
    assert not (out / "config.json").exists()
    assert main(["export", "--run", str(finished), "--out", str(out), "--force"]) == 0
    capsys.readouterr()
    from dads.runs import load_run

    assert load_run(out).meta["iteration"] == 2
    assert json.loads((out / "config.json").read_text())["run_dir"] == str(out)


def test_export_into_an_existing_non_empty_directory_needs_force(finished, tmp_path, capsys):
    from dads.cli import main

    out = tmp_path / "out"
    out.mkdir()
    (out / "notes.txt").write_text("mine")
    assert refused(capsys, "--force", "export", "--run", finished, "--out", out)
    assert [p.name for p in out.iterdir()] == ["notes.txt"]
    assert main(["export", "--run", str(finished), "--out", str(out), "--force"]) == 0
    assert (out / "model.npz").is_file() and (out / "notes.txt").read_text() == "mine"
    empty = tmp_path / "empty"
    empty.mkdir()
    assert main(["export", "--run", str(finished), "--out", str(empty)]) == 0  # an empty one is fine
    capsys.readouterr()


# ---- 9. resume with changed flags ---------------------------------------------------------------


@pytest.mark.parametrize("flags,name", [
    (["--buffer-size", "5000"], "--buffer-size"), (["--on-policy"], "--on-policy"),
    (["--seed", "3"], "--seed"), (["--arena-size", "5"], "--arena-size"),
    (["--episode-length", "60"], "--episode-length"), (["--num-envs", "2"], "--num-envs"),
    (["--hidden", "64"], "--hidden"), (["--algorithm", "diayn"], "--algorithm"),
])  # fmt: skip
def test_a_resume_refuses_to_change_the_runs_own_fields(tmp_path, capsys, flags, name):
    run = tmp_path / "run"
    _config_only(run)
    before = (run / "config.json").read_text()
    assert refused(capsys, f"{name} cannot change on resume", "train", "--resume", run, *flags)
    assert (run / "config.json").read_text() == before and sorted(os.listdir(run)) == ["config.json"]


@pytest.mark.parametrize("command", ["gcrl", "mbrl", "hierarchical"])
def test_the_other_commands_resume_the_same_way(tmp_path, capsys, command):
    run = tmp_path / "run"
    run.mkdir()
    values = {"skills_run": str(SKILLS), "goal": "1,1"} if command == "hierarchical" else {}
    cfg = get_method(command).defaults("point-mass" if command != "hierarchical" else "",
                                       {**values, "run_dir": str(run)})  # fmt: skip
    (run / "config.json").write_text(cfg.to_json())
    assert refused(capsys, "--seed cannot change on resume", command, "--resume", run, "--seed", "7")
    assert refused(capsys, "--num-envs cannot change on resume", command, "--resume", run, "--num-envs", "9")


def test_preset_with_resume_is_refused(tmp_path, capsys):
    run = tmp_path / "run"
    _config_only(run)
    assert refused(capsys, "--preset cannot be given with --resume", "train", "--preset", "point-mass",
                   "--resume", run)  # fmt: skip


def test_a_resume_may_change_the_budget_and_cadence_and_name_its_directory_any_way(tmp_path, monkeypatch,
                                                                                   capsys):  # fmt: skip
    from dads.cli import main

    monkeypatch.chdir(tmp_path)
    _config_only(Path("runs/f1"), seed=5)
    assert main(["train", "--resume", "runs/f1", "--run-dir", "runs/../runs/f1", "--total-env-steps", "9000",
                 "--eval-every", "3", "--checkpoint-every", "2", "--keep-every", "5000", "--no-progress",
                 "--seed", "5", "--print-config"]) == 0  # the run's own value given again is no change
    cfg = json.loads(capsys.readouterr().out)
    assert cfg["run_dir"] == "runs/f1" and cfg["total_env_steps"] == 9000 and cfg["eval_every"] == 3
    assert cfg["checkpoint_every"] == 2 and cfg["keep_every"] == 5000 and cfg["seed"] == 5
    assert refused(capsys, "--run-dir cannot differ", "train", "--resume", "runs/f1", "--run-dir", "runs/f2")


def test_a_library_resume_refuses_a_changed_field_before_writing(finished, tmp_path):
    from dataclasses import replace

    from dads.config import ConfigError
    from dads.run_files import load_config_file
    from dads.trainer import train

    run = _copy(finished, tmp_path)
    before = _tree_bytes(run)
    cfg = replace(load_config_file(run / "config.json"), run_dir=str(run), seed=9)
    with pytest.raises(ConfigError, match="--seed cannot change on resume"):
        train(cfg, resume=True)
    assert _tree_bytes(run) == before


# ---- 10. SIGINT and SIGTERM ---------------------------------------------------------------------


def test_stop_on_signals_sets_a_flag_and_restores_the_handlers():
    from dads.run_dir import stop_on_signals

    before = signal.getsignal(signal.SIGTERM)
    with stop_on_signals() as stop:
        os.kill(os.getpid(), signal.SIGTERM)
        deadline = time.time() + 10
        while stop.signum is None and time.time() < deadline:
            time.sleep(0.01)  # polling for the handler to run, not a fixed wait
        assert stop.signum == signal.SIGTERM
    assert signal.getsignal(signal.SIGTERM) == before
    signal.signal(signal.SIGTERM, signal.SIG_IGN)
    try:
        with stop_on_signals():  # an ignored signal stays ignored
            assert signal.getsignal(signal.SIGTERM) is signal.SIG_IGN
    finally:
        signal.signal(signal.SIGTERM, before)


def test_the_interrupt_line_names_the_command_that_resumes_the_run(tmp_path):
    """Each method's runs are resumed by its own subcommand (a GCRL run by ``dads gcrl --resume``,
    not ``dads train``, which refuses it): the interrupt line names it, and it is a subcommand
    with ``--resume``."""
    from dads.cli import build_parser
    from dads.errors import Interrupted
    from dads.method import get_method, method_names
    from dads.run_dir import StopFlag

    commands = {n: get_method(n).command for n in method_names()}
    assert commands == {"dads": "train", "diayn": "train", "gcrl": "gcrl", "mbrl": "mbrl",
                        "hierarchical": "hierarchical"}  # fmt: skip
    parser = build_parser()
    for command in set(commands.values()):
        ns = parser.parse_args([command, "--resume", str(tmp_path)])
        assert ns.resume == str(tmp_path)
    flag = StopFlag("gcrl")
    flag.check(tmp_path, 7, None)  # no signal: nothing happens
    flag.signum = signal.SIGTERM
    saved = []
    with pytest.raises(Interrupted) as e:
        flag.check(tmp_path, 7, lambda: saved.append(7))
    assert saved == [7] and e.value.exit_code == 143
    assert str(e.value) == f"interrupted: checkpoint 7 written; resume with dads gcrl --resume {tmp_path}"


def _default_sigint():
    """SIGINT as a terminal's foreground process has it (a shell's background job, e.g. this test
    run started with `&`, inherits it ignored, and an ignored SIGINT stays ignored)."""
    signal.signal(signal.SIGINT, signal.SIG_DFL)


@pytest.mark.parametrize("sig,code", [(signal.SIGINT, 130), (signal.SIGTERM, 143)])
def test_a_signal_writes_a_checkpoint_releases_the_lock_and_exits(tmp_path, sig, code):
    run = tmp_path / "run"
    proc = subprocess.Popen([sys.executable, "-m", "dads.cli", "train", "--run-dir", str(run),
                             "--total-env-steps", "41000", *SMALL, "--checkpoint-every", "1000"],
                            stdout=subprocess.DEVNULL, stderr=subprocess.PIPE, text=True,
                            start_new_session=True, preexec_fn=_default_sigint)  # fmt: skip
    # the suite's compilation cache: the signal is handled between two Python bytecodes, so an
    # entry being written is written whole (only a failing test's clean-up below kills the process)
    try:
        deadline = time.time() + 300
        while time.time() < deadline and proc.poll() is None:
            if (run / "metrics.csv").is_file() and len(_rows(run)) >= 1:
                break
            time.sleep(0.05)
        assert proc.poll() is None, proc.stderr.read()[-2000:]
        assert [p.name for p in list_checkpoints(run)] == ["ckpt_000000.npz"]  # none since the first
        os.kill(proc.pid, sig)
        _, err = proc.communicate(timeout=300)
    finally:
        if proc.poll() is None:
            os.killpg(proc.pid, signal.SIGKILL)
            proc.wait()
    assert proc.returncode == code, err[-2000:]
    lines = [ln for ln in err.splitlines() if ln.strip()]
    n = len(_rows(run))
    assert lines == [f"dads: interrupted: checkpoint {n} written; resume with dads train --resume {run}"]
    assert list_checkpoints(run)[0].name == f"ckpt_{n:06d}.npz" and n >= 1
    with open(run / ".lock", "a") as f:  # released
        fcntl.flock(f, fcntl.LOCK_EX | fcntl.LOCK_NB)
    budget = 1000 + 400 * (n + 1)
    r = dads("train", "--resume", run, "--total-env-steps", budget, "--no-progress")
    assert r.returncode == 0, r.stderr[-2000:]
    assert _iterations(run) == list(range(1, n + 2))
    assert [int(x["env_steps"]) for x in _rows(run)] == [1000 + 400 * i for i in range(1, n + 2)]
    assert json.loads((run / "summary.json").read_text())["env_steps"] == budget
    (line,) = (run / "resumes.jsonl").read_text().splitlines()
    record = json.loads(line)
    assert record["from_iteration"] == n and record["overrides"] == {"total_env_steps": budget}
    assert record["before"] == {"total_env_steps": 41000}
