"""Run files under hostile and unlucky faults, round two: one writer (atomic, never through a
planted symlink) and one reader (a regular file of bounded size, never a FIFO) for every file;
zip-bomb checkpoints; a poisoned environment; ``evaluate --along`` beside a training run and
after kills; torn last metrics rows; damaged files where one line is promised; a start killed
before its config.json. docs/reliability.md lists them."""

import json
import os
import shutil
import signal
import tracemalloc
import zipfile
from contextlib import contextmanager
from pathlib import Path

import jax
import numpy as np
import pytest
from cli_helpers import TINY, checkpoint_meta, point_mass_spec, refused, untrained_run

from dads import checkpoint, safe_io
from dads.checkpoint import CheckpointError
from dads.config import ConfigError, preset_config
from dads.errors import Interrupted
from dads.metrics import read_metrics, truncate_metrics, whole_rows
from dads.runs import Models, checkpoint_path, list_checkpoints, load_latest, load_run

PRETRAINED = Path(__file__).parents[1] / "pretrained" / "point-mass-dads"


_spec, _meta, _run = point_mass_spec, checkpoint_meta, untrained_run


@pytest.fixture
def outside(tmp_path):
    target = tmp_path / "outside.txt"
    target.write_text("precious\n")
    return target


def _plant(path, target):
    path.parent.mkdir(parents=True, exist_ok=True)
    path.symlink_to(target)


def _replaced(path, target):
    """``path`` is a regular file now and the link's target is untouched."""
    return path.is_file() and not path.is_symlink() and target.read_text() == "precious\n"


@contextmanager
def _no_hang(seconds=30):
    """Fail (instead of hanging the suite) when a read blocks, e.g. on a FIFO."""

    def alarm(signum, frame):
        raise AssertionError(f"blocked for {seconds} s")

    previous = signal.signal(signal.SIGALRM, alarm)
    signal.alarm(seconds)
    try:
        yield
    finally:
        signal.alarm(0)
        signal.signal(signal.SIGALRM, previous)


# ---- 1. one writer: never through a planted link -----------------------------------------------


def test_plan_replaces_planted_links_and_never_writes_through_them(tmp_path, outside, capsys):
    from dads.cli import main

    run = Path(shutil.copytree(PRETRAINED.resolve(), tmp_path / "pm"))
    for name in ("plan_3_3_dense.json", "plan_3_3_dense.png"):
        _plant(run / "plans" / name, outside)
    assert main(["plan", "--run", str(run), "--goal", "3,3", "--steps", "20"]) == 0
    capsys.readouterr()
    for name in ("plan_3_3_dense.json", "plan_3_3_dense.png"):
        assert _replaced(run / "plans" / name, outside), name
    assert json.loads((run / "plans" / "plan_3_3_dense.json").read_text())["goal"] == [3.0, 3.0]


def test_a_video_is_never_written_through_a_planted_temporary_link(tmp_path, outside):
    from dads.video import write_mp4

    _plant(tmp_path / ".plan.mp4.tmp", outside)  # the fixed name the encoder wrote to before
    frames = [np.full((16, 16, 3), i * 40, np.uint8) for i in range(4)]
    write_mp4(frames, tmp_path / "plan.mp4")
    assert outside.read_text() == "precious\n"
    assert (tmp_path / "plan.mp4").stat().st_size > 0
    assert sorted(p.name for p in tmp_path.iterdir()) == [".plan.mp4.tmp", "outside.txt", "plan.mp4"]


def test_protocol_outputs_replace_planted_links(tmp_path, outside):
    from dads.protocols import evaluate_protocol

    run = load_run(PRETRAINED)
    out = tmp_path / "eval"
    for name in ("summary.json", "episodes.csv", "delta_vs_distance.csv", "delta_vs_distance.png"):
        _plant(out / name, outside)
    evaluate_protocol(run, "paper-goals", out, ("dense",), (0,), steps=10, scale=0.3)
    for name in ("summary.json", "episodes.csv", "delta_vs_distance.csv", "delta_vs_distance.png"):
        assert _replaced(out / name, outside), name


def _writers():
    from dads.analysis import _write_csv
    from dads.jsonio import write_json
    from dads.run_dir import write_json as write_run_json

    return {"jsonio.write_json": lambda p: write_json(p, {"a": 1}),
            "run_dir.write_json": lambda p: write_run_json(p, {"a": 1}),
            "analysis csv": lambda p: _write_csv(p, ["a"], [[1]]),
            "safe_io.write_csv": lambda p: safe_io.write_csv(p, ["a"], [{"a": 1}]),
            "safe_io.write_text": lambda p: safe_io.write_text(p, "a")}  # fmt: skip


@pytest.mark.parametrize("writer", list(_writers()))
def test_every_writer_replaces_a_planted_link(tmp_path, outside, writer):
    _plant(tmp_path / "out" / "file", outside)
    _plant(tmp_path / "out" / ".file.tmp", outside)
    _writers()[writer](tmp_path / "out" / "file")
    assert _replaced(tmp_path / "out" / "file", outside)
    assert not os.path.lexists(tmp_path / "out" / ".file.tmp")


def test_export_copies_no_linked_file_and_writes_through_no_link(tmp_path, outside):
    from dads.runs import export_run

    run = Path(shutil.copytree(PRETRAINED.resolve(), tmp_path / "pm"))
    (run / "metrics.csv").unlink()
    (run / "metrics.csv").symlink_to(outside)  # a run's metrics.csv linking elsewhere (/etc/passwd)
    out = tmp_path / "out"
    _plant(out / "env_spec.json", outside)  # an OUT whose files are links (export --force)
    with pytest.warns(UserWarning, match="not exported.*symbolic link"):
        export_run(run, out)
    assert _replaced(out / "env_spec.json", outside)
    assert not os.path.lexists(out / "metrics.csv")  # the linked file is not copied
    assert load_run(out).meta["env_steps"] == load_run(PRETRAINED).meta["env_steps"]


# ---- 2. zip bombs and lying headers ------------------------------------------------------------


def _bombed(path, inflated=64 << 20):
    """Add an entry of ``inflated`` zero bytes, deflated (a few KB on disk), to the npz ``path``."""
    with zipfile.ZipFile(path, "a", compression=zipfile.ZIP_DEFLATED) as zf:
        with zf.open("extra/bomb.npy", "w", force_zip64=True) as f:
            header = np.lib.format.header_data_from_array_1_0(np.zeros(0, np.uint8))
            header["shape"] = (inflated,)
            np.lib.format.write_array_header_1_0(f, header)
            chunk = bytes(1 << 20)
            for _ in range(inflated >> 20):
                f.write(chunk)


def test_a_zip_bomb_checkpoint_is_skipped_before_it_is_inflated(tmp_path):
    run, models = _run(tmp_path, iterations=(1, 2))
    _bombed(checkpoint_path(run, 2))
    assert checkpoint_path(run, 2).stat().st_size < (1 << 20)
    tracemalloc.start()
    try:
        with pytest.warns(UserWarning, match="skipping checkpoint.*inflates to 67108"):
            _, meta, _ = load_latest(models, run)
        peak = tracemalloc.get_traced_memory()[1]
    finally:
        tracemalloc.stop()
    assert meta["iteration"] == 1
    assert peak < (16 << 20), peak  # the 64 MB entry was never inflated


def test_a_checkpoint_entry_declaring_a_shape_larger_than_its_bytes_is_refused(tmp_path):
    run, models = _run(tmp_path, iterations=(1,))
    with zipfile.ZipFile(checkpoint_path(run, 1), "a") as zf:  # stored, 16 bytes, "holds" 10^12 floats
        with zf.open("extra/liar.npy", "w") as f:
            header = np.lib.format.header_data_from_array_1_0(np.zeros(0, np.float32))
            header["shape"] = (10**12,)
            np.lib.format.write_array_header_1_0(f, header)
            f.write(bytes(16))
    with pytest.raises(CheckpointError, match="declares shape .* does not fit its"):
        checkpoint.load(checkpoint_path(run, 1), models.template())


def test_a_checkpoint_of_another_shape_is_a_mismatch_before_its_arrays_are_read(tmp_path, monkeypatch):
    run, _ = _run(tmp_path, iterations=(1,))
    other = Models.build(preset_config("point-mass", hidden=8), _spec())
    monkeypatch.setattr(np, "load", lambda *a, **k: pytest.fail("arrays read before the shapes were checked"))
    with pytest.raises(checkpoint.CheckpointMismatch, match="the model needs"):
        checkpoint.load(checkpoint_path(run, 1), other.template())


# ---- 3. one reader: a FIFO is refused, never waited on --------------------------------------------


def test_a_fifo_at_the_newest_checkpoint_is_skipped_without_blocking(tmp_path):
    run, models = _run(tmp_path, iterations=(1,))
    os.mkfifo(checkpoint_path(run, 2))
    with _no_hang(), pytest.warns(UserWarning, match="is a FIFO, not a regular file"):
        _, meta, _ = load_latest(models, run)
    assert meta["iteration"] == 1


FIFO_LINES = {"env_spec.json": "cannot read the env_spec.json: it is a FIFO, not a regular file",
              "config.json": "(no config.json)"}


@pytest.mark.parametrize("name, needle", list(FIFO_LINES.items()))
def test_plan_with_a_fifo_run_file_is_one_line_without_blocking(tmp_path, capsys, name, needle):
    run = Path(shutil.copytree(PRETRAINED.resolve(), tmp_path / "pm"))
    (run / name).unlink()
    os.mkfifo(run / name)
    with _no_hang():
        assert refused(capsys, needle, "plan", "--run", run, "--goal", "1,1")


def test_a_fifo_or_link_at_metrics_csv_is_replaced_on_resume_never_read(tmp_path, outside):
    os.mkfifo(tmp_path / "metrics.csv")
    with _no_hang(), pytest.warns(UserWarning, match="is a FIFO"):
        truncate_metrics(tmp_path, 0, columns=["iteration", "env_steps"])
    assert (tmp_path / "metrics.csv").read_text() == "iteration,env_steps\n"


# ---- 4. a poisoned environment ------------------------------------------------------------------


def test_a_poisoned_environment_stops_the_run_with_exit_3_and_keeps_the_checkpoints_before_it(
        tmp_path, monkeypatch, capsys):  # fmt: skip
    import dads.trainer
    from dads.cli import main
    from dads.collect import MAX_NONFINITE_STEPS

    real = dads.trainer.make_env
    bad_at = 600  # env steps (all envs together) before every observation turns NaN

    def poisoned(cfg):
        venv, spec = real(cfg)
        step, count = venv.step, [0]

        def step_nan(action):
            obs, r, term, trunc, info = step(action)
            count[0] += venv.num_envs
            return (obs * np.nan if count[0] > bad_at else obs), r, term, trunc, info

        venv.step = step_nan
        return venv, spec

    monkeypatch.setattr(dads.trainer, "make_env", poisoned)
    run = tmp_path / "run"
    args = [*TINY, "--total-env-steps", "100000", "--checkpoint-every", "1", "--eval-every", "0"]
    with _no_hang(120):  # it looped for ever: the dropped transitions are no env steps
        code = main(["train", "--run-dir", str(run), *args])
    err = [ln for ln in capsys.readouterr().err.splitlines() if ln.strip()]
    assert code == 3 and len(err) == 1, err
    assert f"non-finite observations on {MAX_NONFINITE_STEPS} consecutive steps" in err[0]
    kept = list_checkpoints(run)
    assert kept and f"last good checkpoint: {kept[0]}" in err[0]
    newest = checkpoint.read_meta(kept[0])
    assert newest["env_steps"] <= bad_at  # the checkpoints from before the fault, none after it
    assert [int(r["iteration"]) for r in read_metrics(run)][:newest["iteration"]] == list(
        range(1, newest["iteration"] + 1))


# ---- 6, 7. evaluate --along beside a training run, and after kills ----------------------------------


ALONG = {"protocol": "paper-goals", "rewards": ("dense",), "seeds": (0,), "steps": 10, "scale": 0.3}


def _along(run, **kwargs):
    from dads.protocols import evaluate_along

    o = {**ALONG, **kwargs}
    return evaluate_along(run, o.pop("protocol"), o.pop("out_dir", None), o.pop("rewards"), o.pop("seeds"),
                          o.pop("steps"), o.pop("scale"), **o)  # fmt: skip


class _Killed(BaseException):
    """What a SIGKILL leaves: the process stops where it is."""


def test_along_skips_a_checkpoint_that_vanished_and_takes_the_newest_instead(tmp_path):
    run, models = _run(tmp_path, iterations=(3,), kept=(1,))
    from dads.protocols import along_checkpoints

    listed = along_checkpoints(run)  # kept/ckpt_1, ckpt_3
    checkpoint.save(checkpoint_path(run, 4), models.init_fast(jax.random.PRNGKey(4)), _meta(4))
    checkpoint_path(run, 3).unlink()  # the rotation of the run training deleted what was listed
    lines = []
    curve = _along(run, checkpoints=listed, log=lines.append)
    assert [e["checkpoint"] for e in curve["checkpoints"]] == ["kept/ckpt_000001.npz", "ckpt_000004.npz"]
    assert any("ckpt_000003.npz: the checkpoint vanished" in m for m in lines)


def test_along_saves_each_row_as_it_goes_and_reuses_them_after_a_kill(tmp_path, monkeypatch):
    import dads.protocols

    run, _ = _run(tmp_path, iterations=(3,), kept=(1, 2))
    real, calls = dads.protocols._evaluate_one, []

    def killed_at_the_third(*args, **kwargs):
        calls.append(1)
        if len(calls) == 3:
            raise _Killed
        return real(*args, **kwargs)

    monkeypatch.setattr(dads.protocols, "_evaluate_one", killed_at_the_third)
    with pytest.raises(_Killed):
        _along(run)
    cache = json.loads((run / "eval" / "along-paper-goals" / "curve.json").read_text())
    assert [e["iteration"] for e in cache["checkpoints"]] == [1, 2]
    monkeypatch.setattr(dads.protocols, "_evaluate_one", real)
    curve = _along(run)
    assert (curve["evaluated"], curve["reused"]) == (1, 2)
    assert [e["iteration"] for e in curve["checkpoints"]] == [1, 2, 3]


def test_a_torn_curve_json_is_recomputed_with_one_warning(tmp_path):
    run, _ = _run(tmp_path, iterations=(2,), kept=(1,))
    out = run / "eval" / "along-paper-goals"
    out.mkdir(parents=True)
    (out / "curve.json").write_text('{"run": "x", "checkpoints": [{"key": "kept/ck')
    with pytest.warns(UserWarning, match="curve.json is damaged"):
        curve = _along(run)
    assert (curve["evaluated"], curve["reused"]) == (2, 0)
    assert json.loads((out / "curve.json").read_text())["evaluated"] == 2


@pytest.mark.parametrize("signum, code", [(signal.SIGTERM, 143), (signal.SIGINT, 130)])
def test_along_stops_on_a_signal_after_the_checkpoint_it_evaluates(tmp_path, monkeypatch, signum, code):
    import dads.protocols

    run, _ = _run(tmp_path, iterations=(3,), kept=(1, 2))
    real = dads.protocols._evaluate_one

    def signalled(*args, **kwargs):
        os.kill(os.getpid(), signum)  # arrives while the first checkpoint is evaluated
        return real(*args, **kwargs)

    monkeypatch.setattr(dads.protocols, "_evaluate_one", signalled)
    # a suite started in the background by a shell (`make test &`) inherits SIGINT ignored, which
    # stop_on_signals rightly leaves ignored: give this process the default handler it has in a terminal
    before = signal.signal(signum, signal.default_int_handler if signum == signal.SIGINT else signal.SIG_DFL)
    try:
        with pytest.raises(Interrupted, match="1 checkpoint evaluations saved") as e:
            _along(run)
    finally:
        signal.signal(signum, before)
    assert e.value.exit_code == code
    cache = json.loads((run / "eval" / "along-paper-goals" / "curve.json").read_text())
    assert [c["iteration"] for c in cache["checkpoints"]] == [1]


# ---- 9. a torn last metrics row -----------------------------------------------------------------


def test_a_resume_starts_from_the_newest_checkpoint_whose_row_is_whole(tmp_path):
    run, models = _run(tmp_path, iterations=(6, 7, 8))
    rows = "".join(f"{i},{1000 + 400 * i}\n" for i in range(1, 8))
    (run / "metrics.csv").write_text("iteration,env_steps\n" + rows + "8,42")  # row 8 torn
    assert whole_rows(run) == set(range(1, 8))
    with pytest.warns(UserWarning, match="passing over .*ckpt_000008.npz"):
        _, meta, _ = load_latest(models, run, whole_rows(run))
    assert meta["iteration"] == 7  # iteration 8 is trained again: rows stay consecutive
    (run / "metrics.csv").write_text("iteration,env_steps\n")  # no rows at all (lost): the newest
    assert load_latest(models, run, whole_rows(run))[1]["iteration"] == 8


# ---- 11. one line, never a traceback --------------------------------------------------------------


@pytest.mark.parametrize("text", ['{"env_steps": 30', "[" * 100_000 + "]" * 100_000, '"a string"',
                                  '{"env_steps": "many"}'])  # fmt: skip
def test_a_damaged_summary_of_a_finished_run_is_rebuilt(tmp_path, text):
    from dads.run_dir import finish, read_summary

    (tmp_path / "summary.json").write_text(text)
    (tmp_path / "metrics.csv").write_text("iteration,env_steps,eval_reward\n1,300,0.5\n")
    with pytest.warns(UserWarning, match="summary.json is damaged"):
        assert read_summary(tmp_path) is None
    with pytest.warns(UserWarning, match="summary.json is damaged"):
        summary = finish(tmp_path, 1, {}, lambda row: {"env_steps": row["env_steps"], **row})
    assert summary["env_steps"] == 300 and json.loads((tmp_path / "summary.json").read_text()) == summary


@pytest.mark.parametrize("content", [b"\xff\xfe\x00binary\n" * 10, b"iteration,env_steps\n1," + b"9" * 200_000
                                     + b"\n"])  # fmt: skip
def test_binary_or_huge_line_metrics_are_one_line_everywhere(tmp_path, capsys, content):
    from dads.protocols import training_seconds

    (tmp_path / "metrics.csv").write_bytes(content)
    with pytest.raises(ConfigError, match="cannot read the metrics"):
        read_metrics(tmp_path)
    assert training_seconds(tmp_path) is None
    run = tmp_path / "new"
    run.mkdir()
    (run / "metrics.csv").write_bytes(content)
    argv = ["train", "--run-dir", run, *TINY]
    assert refused(capsys, "already holds a run", *argv)
    with pytest.warns(UserWarning):
        truncate_metrics(tmp_path, 1, columns=["iteration", "env_steps"])
    assert whole_rows(tmp_path) == set()


def test_a_resumes_jsonl_link_is_replaced_not_followed(tmp_path, outside):
    from dads.run_dir import RESUMES_FILE, record_resume

    _plant(tmp_path / RESUMES_FILE, outside)
    with pytest.warns(UserWarning, match="not a regular file"):
        record_resume(tmp_path, 3, 1200, {})
    assert _replaced(tmp_path / RESUMES_FILE, outside)
    assert json.loads((tmp_path / RESUMES_FILE).read_text())["from_iteration"] == 3


# ---- 12. killed after .lock, before config.json -----------------------------------------------------


def test_a_start_killed_before_its_config_is_started_again_not_a_dead_end(tmp_path, capsys):
    from dads.run_dir import prepare_run_dir

    run = tmp_path / "run"
    for sub in ("checkpoints", "plots"):
        (run / sub).mkdir(parents=True)
    (run / ".lock").write_text("12345\n")
    assert refused(capsys, f"start it again with dads train --run-dir {run}", "train", "--resume", run)
    cfg = preset_config("point-mass", hidden=16, run_dir=str(run))
    prepared = prepare_run_dir(cfg, resume=False)  # what dads train --run-dir RUN does first
    try:  # config.json is written at once, under the lock: a kill from here on leaves a resumable start
        assert (run / "config.json").is_file() and not prepared.resume
    finally:
        prepared.lock.close()
