"""The command line: the demo and bad input (one line on stderr, exit status 2, no
traceback, nothing overwritten)."""

import json
import os

import pytest
from cli_helpers import TINY, dads, one_line_error, refused


def test_print_config_applies_overrides():
    r = dads("train", "--preset", "ant-xy-offpolicy", "--seed", "3", "--no-xy-prior",
             "--print-config")  # fmt: skip
    assert r.returncode == 0, r.stderr
    cfg = json.loads(r.stdout)
    assert cfg["seed"] == 3 and cfg["xy_prior"] is False and cfg["env"] == "ant"


def test_demo_writes_figure_and_summary(tmp_path, capsys):
    from dads.cli import main

    run = tmp_path / "demo"
    r = dads("demo", "--run-dir", str(run), "--total-env-steps", "1500")
    assert r.returncode == 0, r.stderr[-2000:]
    assert (run / "skills.png").stat().st_size > 1000
    text = (run / "summary.txt").read_text()
    assert "predictability" in text and "distinctness" in text
    # a second demo (in-process: no second JAX start-up) replaces the first
    (run / "summary.txt").write_text("stale")
    assert main(["demo", "--run-dir", str(run), "--total-env-steps", "600"]) == 0
    assert "predictability" in (run / "summary.txt").read_text()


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
     (["train", "--gamma", "nan"], "--gamma must be a finite number"),
     (["train", "--tau", "0"], "--tau"),
     (["train", "--skill-dim", "0"], "--skill-dim"),
     (["train", "--resample-prob", "2"], "--resample-prob"),
     (["train", "--skill-type", "discrete", "--skill-dim", "200"], "<= 128"),
     (["train", "--preset", "point-mass", "--resume", "/nonexistent/run"], "--resume"),
     (["frobnicate"], "invalid choice")],
)  # fmt: skip
def test_bad_input_gives_one_line_and_exit_2(args, needle, tmp_path, capsys):
    argv = [*args, "--run-dir", str(tmp_path / "r")] if args[0] == "train" else args
    if args in (["train", "--preset", "nope"], ["frobnicate"]):  # a refusal and a parser error as run
        r = dads(*argv)
        assert one_line_error(r, needle), r.stderr
    else:  # the others in this process (no Python, JAX and MuJoCo start-up: ~4 s each)
        assert refused(capsys, needle, *argv)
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


PLAN = ["plan", "--run", "point-mass-dads", "--goal", "2,2", "--steps", "5", "--out", "{tmp}"]


@pytest.mark.parametrize("argv", [["train", "--print-config"], PLAN])
def test_a_reader_that_goes_away_is_no_traceback(argv, tmp_path):
    # `dads train --print-config | head -c 1`: the pipe closes before dads writes to it
    import subprocess
    import sys

    cmd = [sys.executable, "-m", "dads.cli", *[a.format(tmp=tmp_path) for a in argv]]
    r, w = os.pipe()
    os.close(r)  # the reader is gone before the first byte
    proc = subprocess.run(cmd, stdout=w, stderr=subprocess.PIPE, text=True, timeout=300)
    os.close(w)
    assert "Traceback" not in proc.stderr and "Exception" not in proc.stderr, proc.stderr
    assert proc.returncode == 141
