"""The command line in a subprocess: every preset for a few hundred steps, the demo, and bad input
(one line on stderr, exit status 2, no traceback, nothing overwritten)."""

import json
import subprocess
import sys

import pytest

from dads.config import PRESETS

TINY = ["--total-env-steps", "300", "--collect-steps", "100", "--initial-collect-steps", "100",
        "--dynamics-steps", "2", "--agent-steps", "2", "--batch-size", "32",
        "--num-alt-skills", "8", "--eval-skills", "4", "--episode-length", "60",
        "--no-progress"]  # fmt: skip


def dads(*args, timeout=300):
    return subprocess.run([sys.executable, "-m", "dads.cli", *args], capture_output=True,
                          text=True, timeout=timeout)  # fmt: skip


@pytest.mark.parametrize("preset", list(PRESETS))
def test_every_preset_trains_a_few_hundred_steps(preset, tmp_path):
    run = tmp_path / "run"
    r = dads("train", "--preset", preset, "--run-dir", str(run), *TINY)
    assert r.returncode == 0, r.stderr[-2000:]
    summary = json.loads(r.stdout[r.stdout.index("{"):])
    assert summary["env_steps"] >= 300
    cfg = json.loads((run / "config.json").read_text())
    assert cfg["hidden"] == PRESETS[preset]["hidden"] and cfg["env"] == PRESETS[preset]["env"]
    rows = (run / "metrics.csv").read_text().splitlines()
    assert len(rows) >= 3 and rows[0].startswith("iteration,env_steps")
    assert list((run / "checkpoints").glob("ckpt_*.npz"))
    assert (run / "plots" / "traces_final.png").stat().st_size > 1000
    assert list((run / "tb").iterdir())


def test_print_config_applies_overrides():
    r = dads("train", "--preset", "ant-xy-offpolicy", "--seed", "3", "--no-xy-prior",
             "--print-config")  # fmt: skip
    assert r.returncode == 0, r.stderr
    cfg = json.loads(r.stdout)
    assert cfg["seed"] == 3 and cfg["xy_prior"] is False and cfg["env"] == "ant"


def test_demo_writes_figure_and_summary(tmp_path):
    run = tmp_path / "demo"
    r = dads("demo", "--run-dir", str(run), "--total-env-steps", "1500")
    assert r.returncode == 0, r.stderr[-2000:]
    assert (run / "skills.png").stat().st_size > 1000
    text = (run / "summary.txt").read_text()
    assert "predictability" in text and "distinctness" in text
    # a second demo replaces the first
    assert dads("demo", "--run-dir", str(run), "--total-env-steps", "1500").returncode == 0


@pytest.mark.parametrize(
    "args,needle",
    [(["train", "--preset", "nope"], "--preset"),
     (["train", "--batch-size", "0"], "--batch-size must be >= 1"),
     (["train", "--num-alt-skills", "0"], "--num-alt-skills"),
     (["train", "--is-clip", "0.5"], "--is-clip"),
     (["train", "--batch-size", "many"], "--batch-size"),
     (["train", "--no-such-field", "1"], "unrecognized"),
     (["train", "--env", "Nope-v0"], "unknown env"),
     (["train", "--xy-dims", "a,b"], "--xy-dims"),
     (["frobnicate"], "invalid choice")],
)  # fmt: skip
def test_bad_input_gives_one_line_and_exit_2(args, needle, tmp_path):
    r = dads(*args, "--run-dir", str(tmp_path / "r")) if args[0] == "train" else dads(*args)
    assert r.returncode == 2
    assert "Traceback" not in r.stderr
    lines = [ln for ln in r.stderr.splitlines() if ln.strip()]
    assert len(lines) == 1 and needle in lines[0], r.stderr
    assert not (tmp_path / "r").exists()


def test_existing_run_is_never_overwritten(tmp_path):
    run = tmp_path / "run"
    run.mkdir()
    (run / "metrics.csv").write_text("precious\n")
    r = dads("train", "--run-dir", str(run), *TINY)
    assert r.returncode == 2 and "already holds a run" in r.stderr
    assert (run / "metrics.csv").read_text() == "precious\n"


def test_unwritable_run_dir(tmp_path):
    blocker = tmp_path / "file"
    blocker.write_text("")
    r = dads("train", "--run-dir", str(blocker / "run"), *TINY)
    assert r.returncode == 2 and "cannot write run directory" in r.stderr
    assert "Traceback" not in r.stderr
