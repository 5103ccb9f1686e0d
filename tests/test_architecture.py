"""The code's shape (docs/architecture.md): the import layers hold and can fail, the core names no
method, no module imports another's private names, and a method registered from this file alone
trains through `dads train --algorithm NAME`."""

import ast
import csv
import re
import shutil
import subprocess
import sys
from dataclasses import replace
from pathlib import Path

import numpy as np
import pytest

ROOT = Path(__file__).resolve().parents[1]
SRC = ROOT / "src" / "dads"
LINT = Path(sys.executable).with_name("lint-imports")


def _lint(tmp_path: Path, edit=None) -> subprocess.CompletedProcess:
    """lint-imports with the project's contracts on a copy of src/dads (``edit(copy)`` first)."""
    copy = tmp_path / "src"
    shutil.copytree(SRC, copy / "dads", ignore=shutil.ignore_patterns("__pycache__"))
    if edit:
        edit(copy / "dads")
    shutil.copy(ROOT / "pyproject.toml", tmp_path / "pyproject.toml")
    return subprocess.run([str(LINT), "--config", str(tmp_path / "pyproject.toml"), "--no-cache"],
                          cwd=tmp_path, capture_output=True, text=True, timeout=300,
                          env={"PYTHONPATH": str(copy), "PATH": "/usr/bin:/bin"})  # fmt: skip


def test_import_layers_hold(tmp_path):
    r = _lint(tmp_path)
    assert r.returncode == 0, r.stdout + r.stderr
    assert "2 kept, 0 broken" in r.stdout


def test_an_upward_import_breaks_the_layers(tmp_path):
    def bad(pkg: Path):  # a leaf importing the trainer
        tasks = pkg / "tasks.py"
        tasks.write_text(tasks.read_text() + "\nfrom dads import trainer  # noqa\n")

    r = _lint(tmp_path, bad)
    assert r.returncode == 1 and "dads.tasks is not allowed to import dads.trainer" in r.stdout, r.stdout


def test_the_core_importing_a_method_module_breaks_a_contract(tmp_path):
    def bad(pkg: Path):  # the CLI (above the methods in the layers) naming one directly
        cli = pkg / "cli.py"
        cli.write_text(cli.read_text() + "\nfrom dads.methods import gcrl  # noqa\n")

    r = _lint(tmp_path, bad)
    assert r.returncode == 1 and "the core never imports a method module BROKEN" in r.stdout, r.stdout


def test_the_core_names_no_method():
    pattern = re.compile(r"algorithm (==|!=|in|not in)\b")
    found = [f"{p.relative_to(SRC)}:{i}" for p in SRC.rglob("*.py") if "methods" not in p.parts
             for i, line in enumerate(p.read_text().splitlines(), 1) if pattern.search(line)]  # fmt: skip
    assert not found, found


def test_no_module_imports_private_names_of_another():
    found = []
    for p in SRC.rglob("*.py"):
        for node in ast.walk(ast.parse(p.read_text())):
            if isinstance(node, ast.ImportFrom) and (node.module or "").startswith("dads"):
                found += [f"{p.name}: {node.module}.{a.name}" for a in node.names
                          if a.name.startswith("_") and a.name != "__version__"]  # fmt: skip
    assert not found, found


# ---- a method registered from this file alone ------------------------------------------------


def _random_skills_method():
    """'random-skills': DADS's models and evaluation, but SAC is given a constant reward (its own
    config field ``skill_reward``, default 0), so the policy never learns to make its skills
    predictable: the planner's baseline. Its field is declared here alone (no edit of config.py)."""
    from dataclasses import dataclass

    from dads.method import get_method
    from dads.methods.configs import DADSConfig

    @dataclass(frozen=True)
    class RandomSkillsConfig(DADSConfig):
        """Random skills' own field, besides DADS's."""

        skill_reward: float = 0.0
        """The constant reward SAC is given for every transition."""

    dads_method = get_method("dads")

    def make_rewards(models, block_rows):
        import jax.numpy as jnp

        value = models.cfg.method.skill_reward

        def rewards(skill_state, b, key):
            reward = jnp.full(b["obs"].shape[0], value)
            return reward, {"intrinsic_reward": jnp.mean(reward)}

        return rewards

    return replace(dads_method, name="random-skills", make_rewards=make_rewards,
                   progress=lambda row: {"r": "0"}, config=RandomSkillsConfig)  # fmt: skip


def test_a_method_registered_in_a_test_trains_through_the_cli(tmp_path, capsys):
    from dads.cli import main
    from dads.method import method_names, register, unregister

    register(_random_skills_method())
    try:
        assert "random-skills" in method_names()
        run = tmp_path / "rs"
        code = main(["train", "--algorithm", "random-skills", "--total-env-steps", "400", "--collect-steps",
                     "100", "--initial-collect-steps", "100", "--dynamics-steps", "2", "--agent-steps", "2",
                     "--batch-size", "32", "--num-alt-skills", "8", "--eval-skills", "4", "--no-progress",
                     "--skill-reward", "0.25", "--run-dir", str(run)])  # fmt: skip
        assert code == 0, capsys.readouterr().err
        helped = subprocess.run([sys.executable, "-c", "import sys; sys.path.insert(0, sys.argv[1]); "
                                 "import test_architecture as t; from dads.method import register; "
                                 "register(t._random_skills_method()); from dads.cli import main; "
                                 "main(['train', '--help'])", str(Path(__file__).parent)],
                                capture_output=True, text=True, timeout=120)  # fmt: skip
        help_text = helped.stdout.split("random-skills fields (--algorithm random-skills)")[1]
        assert "--skill-reward SKILL_REWARD" in help_text and "--num-alt-skills NUM" not in help_text  # above
        # its own field, refused by a run of another method in one line
        assert main(["train", "--skill-reward", "1", "--run-dir", str(tmp_path / "d")]) == 2
        assert "--skill-reward is a random-skills field; a DADS run has none" in capsys.readouterr().err
    finally:
        unregister("random-skills")
    rows = list(csv.DictReader(open(run / "metrics.csv")))
    assert [int(r["env_steps"]) for r in rows] == [208, 312, 416]  # 8 envs: 13 steps each per 100
    assert all(float(r["intrinsic_reward"]) == 0.25 for r in rows)  # its own field at work
    import json

    saved = json.loads((run / "config.json").read_text())
    assert saved["method"]["skill_reward"] == 0.25 and saved["method"]["num_alt_skills"] == 8
    assert "skill_reward" not in (SRC / "config.py").read_text()  # config.py knows nothing of it
    assert np.isfinite(float(rows[-1]["eval_distinctness"]))
    assert (run / "checkpoints").is_dir() and (run / "summary.json").is_file()
    # once unregistered, the name is refused in one line
    assert main(["train", "--algorithm", "random-skills", "--run-dir", str(tmp_path / "x")]) == 2


def test_unknown_algorithm_is_refused_with_the_registered_names():
    from dads.config import ConfigError, preset_config

    with pytest.raises(ConfigError, match="dads, diayn, hierarchical, gcrl, mbrl"):
        preset_config("point-mass", algorithm="lsd").validate()


def test_matplotlib_is_imported_at_the_first_figure_not_with_dads(tmp_path):
    # importing Matplotlib costs 0.6-0.8 s of every process's start; only a figure needs it
    png = tmp_path / "f.png"
    code = ("import sys, dads.cli, dads.trainer, dads.reproduce, dads.plots, dads.methods; "
            "assert 'matplotlib' not in sys.modules, 'imported with dads'; "
            "import numpy as np; from dads.plots import plot_points; "
            f"plot_points(np.arange(3), {{'a': (np.arange(3), np.ones(3))}}, {str(png)!r}, 'x', 'y'); "
            "import matplotlib; assert matplotlib.get_backend().lower() == 'agg'")  # fmt: skip
    r = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, timeout=120,
                       env={"PATH": "/usr/bin:/bin", "HOME": str(tmp_path)})  # fmt: skip
    assert r.returncode == 0, r.stderr[-2000:]
    assert png.stat().st_size > 1000


def test_make_test_runs_the_suite_in_conftests_order_of_files():
    """conftest's LONG_FILES names test files that exist, each once, and the Makefile's pytest
    keeps collection order (xdist's default reorders loadfile's files by their number of tests)."""
    import conftest

    files = {p.stem for p in (ROOT / "tests").glob("test_*.py")}
    assert len(set(conftest.LONG_FILES)) == len(conftest.LONG_FILES)
    assert set(conftest.LONG_FILES) <= files, set(conftest.LONG_FILES) - files
    test_cmd = re.search(r"^test:.*\n\t(.*)$", (ROOT / "Makefile").read_text(), re.M).group(1)
    assert "--dist loadfile" in test_cmd and "--no-loadscope-reorder" in test_cmd, test_cmd


def test_the_install_compiles_the_bytecode():
    """The Makefile's install writes the .pyc files of every installed package and of this one:
    where PYTHONDONTWRITEBYTECODE is set no process writes them, and every Python process of the
    suite would compile the JAX stack from source (uv leaves the bytecode out by default)."""
    makefile = (ROOT / "Makefile").read_text()
    recipe = re.search(r"^\$\(STAMP\):.*\n((?:\t.*\n)+)", makefile, re.M).group(1)
    lock_install = [ln for ln in recipe.splitlines() if "uv pip install" in ln and "$(LOCK)" in ln]
    assert lock_install and all("--compile-bytecode" in ln for ln in lock_install), recipe
    assert "--no-compile" not in recipe  # pip, the fallback, compiles by default
    assert re.search(r"-m compileall .*\bsrc\b", recipe), recipe
