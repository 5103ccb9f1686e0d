"""Run files under faults: disk full, torn and empty metrics, damaged metadata and configs, planted
symlinks, set-aside corrupt checkpoints (issue 20, windows 1, 3, 5, 8, 11, 12)."""

import csv
import errno
import io
import json
import math
import os
import zipfile
from pathlib import Path

import jax
import numpy as np
import pytest
from cli_helpers import refused

from dads import checkpoint
from dads.checkpoint import CheckpointError, atomic_write_bytes, open_nofollow
from dads.config import ConfigError, TrainConfig
from dads.errors import DiskFullError
from dads.methods.mbrl import MBRL_COLUMNS
from dads.metrics import (
    COLUMNS,
    DIAYN_COLUMNS,
    HIERARCHICAL_COLUMNS,
    MetricsLogger,
    fsync_metrics,
    truncate_metrics,
)
from dads.run_files import load_config_file, load_env_spec_file, set_aside_corrupt
from dads.sac import SAC


def _tree():
    sac = SAC(obs_dim=3, skill_dim=2, act_dim=2, hidden=8)
    return {"sac": jax.jit(sac.init)(jax.random.PRNGKey(0)),  # jitted: op by op ~100 programs compile
            "key": jax.random.PRNGKey(1)}  # fmt: skip


def _enospc(*_args, **_kwargs):
    raise OSError(errno.ENOSPC, os.strerror(errno.ENOSPC))


def _run_with_checkpoint(tmp_path, iteration=4):
    run = tmp_path / "run"
    (run / "checkpoints").mkdir(parents=True)
    meta = {"iteration": iteration, "env_steps": 1, "episodes": 0,
            "rng": {"collector": np.random.default_rng(0).bit_generator.state,
                    "sample": np.random.default_rng(1).bit_generator.state}}  # fmt: skip
    good = run / "checkpoints" / f"ckpt_{iteration:06d}.npz"
    checkpoint.save(good, _tree(), meta)
    return run, good


def _leftovers(d):
    return sorted(p.name for p in Path(d).rglob("*") if p.name.endswith(".tmp"))


# ---- 1. disk full ----------------------------------------------------------------------------


def test_disk_full_during_a_checkpoint_write_leaves_no_temporary_file(tmp_path, monkeypatch):
    run, good = _run_with_checkpoint(tmp_path)
    monkeypatch.setattr(np, "savez", lambda f, **a: (f.write(b"x" * 1000), _enospc()))
    with pytest.raises(DiskFullError) as e:
        checkpoint.save(run / "checkpoints" / "ckpt_000005.npz", _tree(), {"iteration": 5})
    msg = str(e.value)
    assert "\n" not in msg and e.value.errno == errno.ENOSPC
    assert msg == (f"no space left on device writing {run / 'checkpoints' / 'ckpt_000005.npz'}: "
                   f"the last good checkpoint is {good}; free space and --resume")  # fmt: skip
    assert _leftovers(run) == [] and not (run / "checkpoints" / "ckpt_000005.npz").exists()


def test_disk_full_at_fsync_and_before_any_checkpoint(tmp_path, monkeypatch):
    monkeypatch.setattr(os, "fsync", _enospc)
    with pytest.raises(DiskFullError, match="no checkpoint yet"):
        atomic_write_bytes(tmp_path / "config.json", lambda f: f.write(b"{}"))
    assert _leftovers(tmp_path) == [] and not (tmp_path / "config.json").exists()


def test_disk_full_while_cutting_back_metrics_on_resume(tmp_path, monkeypatch):
    run, good = _run_with_checkpoint(tmp_path)
    logger = MetricsLogger(run, tensorboard=False)
    for i in range(1, 6):
        logger.log({"iteration": i, "env_steps": 100 * i})
    logger.close()
    before = (run / "metrics.csv").read_bytes()
    monkeypatch.setattr(os, "fsync", _enospc)  # the rewrite's temporary file finds the disk full
    with pytest.raises(DiskFullError, match=f"writing {run / 'metrics.csv'}: the last good checkpoint is"):
        truncate_metrics(run, 4)
    monkeypatch.undo()
    assert _leftovers(run) == [] and (run / "metrics.csv").read_bytes() == before


def test_disk_full_appending_a_metrics_row(tmp_path, monkeypatch):
    run, good = _run_with_checkpoint(tmp_path)
    logger = MetricsLogger(run, tensorboard=False)
    monkeypatch.setattr(logger._file, "flush", _enospc)
    with pytest.raises(DiskFullError, match=f"the last good checkpoint is {good}"):
        logger.log({"iteration": 1, "env_steps": 100})
    monkeypatch.undo()
    logger.close()


def test_cli_exit_code_and_one_line_for_a_full_disk(tmp_path, monkeypatch, capsys):
    from dads import cli

    run, good = _run_with_checkpoint(tmp_path)

    def full_train(ns):
        atomic_write_bytes(run / "checkpoints" / "ckpt_000005.npz", lambda f: _enospc())

    monkeypatch.setattr(cli, "cmd_train", full_train)
    assert cli.main(["train", "--run-dir", str(run)]) == cli.EXIT_DISK_FULL == 4
    err = capsys.readouterr().err
    assert err.count("\n") == 1 and "Traceback" not in err
    assert err.startswith("dads: error: no space left on device writing ") and f"is {good};" in err
    # an ENOSPC raised by a plain write (no DiskFullError) gets the same line
    monkeypatch.setattr(cli, "cmd_train", lambda ns: _enospc())
    assert cli.main(["train", "--run-dir", str(run)]) == 4
    err = capsys.readouterr().err
    assert err.count("\n") == 1 and "no space left on device" in err and "--resume" in err


def test_a_training_run_that_fills_the_disk_stops_with_one_line_and_resumes(tmp_path, monkeypatch, capsys):
    from dads.cli import main
    from dads.runs import list_checkpoints

    run = tmp_path / "run"
    fast = ["--total-env-steps", "2200", "--checkpoint-every", "1", "--eval-every", "0", "--hidden", "16",
            "--num-alt-skills", "4", "--no-progress"]  # fmt: skip
    real, calls = np.savez, []

    def savez(f, **arrays):  # checkpoints 0 and 1 are written, checkpoint 2 finds the disk full
        calls.append(1)
        if len(calls) == 3:
            f.write(b"x" * 4096)
            _enospc()
        real(f, **arrays)

    monkeypatch.setattr(np, "savez", savez)
    assert main(["train", "--run-dir", str(run), *fast]) == 4
    err = [ln for ln in capsys.readouterr().err.splitlines() if ln.startswith("dads:") or "Traceback" in ln]
    last = run / "checkpoints" / "ckpt_000001.npz"
    assert err == [f"dads: error: no space left on device writing {run / 'checkpoints' / 'ckpt_000002.npz'}: "
                   f"the last good checkpoint is {last}; free space and --resume"]  # fmt: skip
    assert _leftovers(run) == [] and [p.name for p in list_checkpoints(run)] == [last.name, "ckpt_000000.npz"]
    monkeypatch.undo()  # space freed
    assert main(["train", "--resume", str(run), "--no-progress"]) == 0
    rows = list(csv.DictReader(open(run / "metrics.csv")))
    assert [r["iteration"] for r in rows] == ["1", "2", "3"] and rows[-1]["env_steps"] == "2200"


# ---- 3. the metrics header -------------------------------------------------------------------

METHOD_COLUMNS = {"dads": COLUMNS, "diayn": DIAYN_COLUMNS, "hierarchical": HIERARCHICAL_COLUMNS,
                  "gcrl": HIERARCHICAL_COLUMNS, "mbrl": MBRL_COLUMNS}  # fmt: skip


@pytest.mark.parametrize("method", list(METHOD_COLUMNS))
def test_the_metrics_header_is_on_disk_as_soon_as_the_file_exists(tmp_path, method):
    columns = METHOD_COLUMNS[method]
    logger = MetricsLogger(tmp_path, tensorboard=False, columns=columns)
    # a kill now (after checkpoint 0, before the first row) leaves the header, not 0 bytes
    assert (tmp_path / "metrics.csv").read_text().splitlines() == [",".join(columns)]
    logger.close()


@pytest.mark.parametrize("method", list(METHOD_COLUMNS))
def test_cutting_back_keeps_the_runs_own_columns(tmp_path, method):
    columns = METHOD_COLUMNS[method]
    logger = MetricsLogger(tmp_path, tensorboard=False, columns=columns)
    for i in range(1, 4):
        logger.log({"iteration": i, "env_steps": 100 * i, columns[-1]: 0.5})
    logger.close()
    truncate_metrics(tmp_path, 2)
    rows = list(csv.DictReader(open(tmp_path / "metrics.csv")))
    assert list(rows[0]) == columns and [r["iteration"] for r in rows] == ["1", "2"]
    assert rows[0][columns[-1]] == "0.5"


@pytest.mark.parametrize("method", list(METHOD_COLUMNS))
def test_an_empty_metrics_file_on_resume_gets_the_runs_columns(tmp_path, method):
    columns = METHOD_COLUMNS[method]
    (tmp_path / "metrics.csv").write_bytes(b"")  # killed before the header reached the disk
    truncate_metrics(tmp_path, 0, columns=columns)
    assert (tmp_path / "metrics.csv").read_text().splitlines() == [",".join(columns)]
    # without columns the file stays empty, and the resumed logger writes its own header
    (tmp_path / "metrics.csv").write_bytes(b"")
    truncate_metrics(tmp_path, 0)
    logger = MetricsLogger(tmp_path, tensorboard=False, columns=columns)
    logger.log({"iteration": 1, "env_steps": 7})
    logger.close()
    rows = list(csv.DictReader(open(tmp_path / "metrics.csv")))
    assert list(rows[0]) == columns and rows[0]["env_steps"] == "7"


# ---- 5. metrics repair on resume --------------------------------------------------------------


def _write_rows(path, iterations, tail=""):
    lines = ["iteration,env_steps,x"] + [f"{i},{100 * i},{i / 10}" for i in iterations]
    path.write_text("\n".join(lines) + "\n" + tail)


def _iterations(path):
    return [int(r["iteration"]) for r in csv.DictReader(open(path))]


def test_repair_keeps_exactly_rows_1_to_n_in_order(tmp_path):
    m = tmp_path / "metrics.csv"
    _write_rows(m, [1, 2, 3, 2, 4, 3, 5, 9, 6])  # a duplicate, a stale 3, rows past the checkpoint
    with pytest.warns(UserWarning, match=r"metrics.csv: dropped 2 rows") as w:
        truncate_metrics(tmp_path, 5)
    assert len(w) == 1 and "\n" not in str(w[0].message)
    assert _iterations(m) == [1, 2, 3, 4, 5]
    steps = [int(r["env_steps"]) for r in csv.DictReader(open(m))]
    assert steps == sorted(steps)


def test_repair_drops_a_torn_last_line_and_says_which_rows_are_missing(tmp_path):
    m = tmp_path / "metrics.csv"
    _write_rows(m, [1, 2, 3], tail="4,400,0.")  # the row of iteration 4 torn by a kill
    with pytest.warns(UserWarning) as w:
        truncate_metrics(tmp_path, 4)
    assert len(w) == 1
    msg = str(w[0].message)
    assert "torn" in msg and "no row for iteration 4" in msg
    assert _iterations(m) == [1, 2, 3] and m.read_text().endswith("3,300,0.3\n")


def test_repair_warns_about_a_gap(tmp_path):
    m = tmp_path / "metrics.csv"
    _write_rows(m, [1, 2, 5, 6])
    with pytest.warns(UserWarning, match=r"no rows for iterations 3-4"):
        truncate_metrics(tmp_path, 6)
    assert _iterations(m) == [1, 2, 5, 6]


def test_repair_of_a_clean_file_is_silent_and_byte_identical(tmp_path, recwarn):
    logger = MetricsLogger(tmp_path, tensorboard=False, columns=HIERARCHICAL_COLUMNS)
    for i in range(1, 4):
        logger.log({"iteration": i, "env_steps": 100 * i, "task_reward": 1.5})
    logger.close()
    before = (tmp_path / "metrics.csv").read_bytes()
    truncate_metrics(tmp_path, 3)
    assert (tmp_path / "metrics.csv").read_bytes() == before and not recwarn.list


def test_sync_flushes_and_fsyncs_the_metrics_file(tmp_path, monkeypatch):
    logger = MetricsLogger(tmp_path, tensorboard=False)
    synced = []
    real = os.fsync
    monkeypatch.setattr(os, "fsync", lambda fd: (synced.append(os.fstat(fd).st_ino), real(fd)))
    logger.log({"iteration": 1, "env_steps": 100})
    logger.sync()
    ino = (tmp_path / "metrics.csv").stat().st_ino
    assert synced == [ino]
    fsync_metrics(tmp_path)
    assert synced == [ino, ino]
    logger.close()


# ---- 8. damaged checkpoint metadata, config.json and env_spec.json ----------------------------


def _with_meta(src, dst, blob):
    with zipfile.ZipFile(src) as zin, zipfile.ZipFile(dst, "w") as zout:
        for name in zin.namelist():
            if name != checkpoint.META_KEY + ".npy":
                zout.writestr(name, zin.read(name))
        buf = io.BytesIO()
        np.save(buf, np.frombuffer(blob, np.uint8))
        zout.writestr(checkpoint.META_KEY + ".npy", buf.getvalue())


def _good_meta(path):
    with np.load(path, allow_pickle=False) as f:
        return json.loads(f[checkpoint.META_KEY].tobytes().decode())


@pytest.mark.parametrize("case", ["bad-utf8", "truncated-json", "list", "string", "deep", "no-iteration",
                                  "bad-iteration", "bad-rng", "bool-episodes"])  # fmt: skip
def test_a_checkpoint_with_damaged_metadata_is_a_checkpoint_error(tmp_path, case):
    run, good = _run_with_checkpoint(tmp_path)
    meta = _good_meta(good)
    text = json.dumps(meta)
    blob = {
        "bad-utf8": b"\xff\xfe" + text.encode(),
        "truncated-json": text.encode()[: len(text) // 2],
        "list": b"[1, 2]",
        "string": b'"meta"',
        "deep": b"[" * 100000 + b"]" * 100000,
        "no-iteration": json.dumps({k: v for k, v in meta.items() if k != "iteration"}).encode(),
        "bad-iteration": json.dumps({**meta, "iteration": "4"}).encode(),
        "bad-rng": json.dumps({**meta, "rng": {"collector": 3, "sample": {}}}).encode(),
        "bool-episodes": json.dumps({**meta, "episodes": True}).encode(),
    }[case]
    bad = run / "checkpoints" / "ckpt_000009.npz"
    _with_meta(good, bad, blob)
    with pytest.raises(CheckpointError, match="metadata") as e:
        checkpoint.load(bad, _tree())
    assert "\n" not in str(e.value)


def test_damaged_metadata_is_skipped_by_load_latest(tmp_path):
    from dads.config import preset_config
    from dads.envs import EnvSpec
    from dads.runs import Models, load_latest

    cfg = preset_config("point-mass", hidden=8)
    models = Models.build(cfg, EnvSpec("point-mass", 3, 2, (0, 1), (0, 1)))
    run = tmp_path / "run"
    (run / "checkpoints").mkdir(parents=True)
    rng = {"collector": np.random.default_rng(0).bit_generator.state,
           "sample": np.random.default_rng(1).bit_generator.state}  # fmt: skip
    good = run / "checkpoints" / "ckpt_000001.npz"
    checkpoint.save(good, models.init_fast(jax.random.PRNGKey(0)),
                    {"iteration": 1, "env_steps": 1, "episodes": 0, "rng": rng})  # fmt: skip
    _with_meta(good, run / "checkpoints" / "ckpt_000002.npz", b'{"format_version": 1')
    with pytest.warns(UserWarning, match="skipping checkpoint"):
        _, meta, _ = load_latest(models, run)
    assert meta["iteration"] == 1


def test_other_checkpoint_files_need_no_training_metadata(tmp_path):
    checkpoint.save(tmp_path / "model.npz", _tree(), {"iteration": 3})  # an exported run's file
    assert checkpoint.load(tmp_path / "model.npz", _tree())[1]["iteration"] == 3


def _config_file(tmp_path, text):
    p = tmp_path / "config.json"
    p.write_bytes(text if isinstance(text, bytes) else text.encode())
    return p


def test_a_good_config_file_loads(tmp_path):
    cfg = TrainConfig(hidden=64, run_dir=str(tmp_path))
    assert load_config_file(_config_file(tmp_path, cfg.to_json())) == cfg
    assert load_config_file(_config_file(tmp_path, '{"arena_size": 12}')).arena_size == 12.0  # int for float


BAD_CONFIGS = {
    "invalid JSON": ('{"hidden": 128,', "not valid JSON"),
    "bad UTF-8": (b'{"env": "\xff"}', "not UTF-8"),
    "top-level list": ("[1, 2, 3]", "not a JSON object"),
    "top-level number": ("5", "not a JSON object"),
    "deep nesting": ('{"hidden": ' + "[" * 100000 + "]" * 100000 + "}", "nested too deeply"),
    "string for int": ('{"hidden": "128"}', "'hidden' must be an integer, got '128'"),
    "bool for int": ('{"hidden": true}', "'hidden' must be an integer, got True"),
    "float for int": ('{"hidden": 128.0}', "'hidden' must be an integer, got 128.0"),
    "int for bool": ('{"on_policy": 1}', "'on_policy' must be true or false, got 1"),
    "list for str": ('{"env": ["point-mass"]}', "'env' must be a string"),
    "dict value": ('{"gamma": {"a": 1}}', "'gamma' must be a number"),
    "null": ('{"hidden": null}', "'hidden' must be an integer, got None"),
    "5000-digit int": ('{"seed": ' + "9" * 5000 + "}", "'seed' is out of range"),
    "huge int": ('{"total_env_steps": 100000000000000000000}', "'total_env_steps' is out of range"),
    "1e308": ('{"arena_size": 1e308}', "'arena_size' is out of range"),
    "1e309": ('{"arena_size": 1e309}', "'arena_size' is out of range"),
    "NaN": ('{"gamma": NaN}', "'gamma' must be a finite number"),
    "unknown field": ('{"hiden": 128}', "unknown config field(s) ['hiden']"),
    "duplicate field": ('{"hidden": 1, "hidden": 2}', "'hidden' appears twice"),
    "out of range": ('{"hidden": -5}', "--hidden must be >= 1, got -5"),
    "bad choice": ('{"algorithm": "ppo"}', "--algorithm must be one of"),
}  # fmt: skip


@pytest.mark.parametrize("case", list(BAD_CONFIGS))
def test_a_damaged_config_file_is_one_config_error(tmp_path, case):
    text, expected = BAD_CONFIGS[case]
    p = _config_file(tmp_path, text)
    with pytest.raises(ConfigError) as e:
        load_config_file(p)
    msg = str(e.value)
    assert msg.startswith(f"{p}: ") and expected in msg, msg
    assert "\n" not in msg and len(msg) < 300


@pytest.mark.parametrize("argv", [["plan", "--goal", "1,1"], ["evaluate", "--protocol", "paper-goals"],
                                  ["analyze"], ["export", "--out", "x"],
                                  ["analyze", "--compare", "{run}", "{run}", "--out", "x"]])  # fmt: skip
@pytest.mark.parametrize("case", ["invalid JSON", "5000-digit int", "unknown field", "bad choice"])
def test_a_command_that_reads_config_json_first_gives_the_loaders_line(tmp_path, capsys, argv, case):
    """plan, evaluate, analyze and export read config.json before the run loads (to refuse what
    it settles at once): a damaged one gets the loader's line, which says what is wrong."""
    run = tmp_path / "run"
    run.mkdir()
    _config_file(run, BAD_CONFIGS[case][0])
    argv = [a.format(run=run) for a in argv]
    argv = argv if "--compare" in argv else [argv[0], "--run", str(run), *argv[1:]]
    assert refused(capsys, f"{run / 'config.json'}: ", *argv)  # the file, then what is wrong in it:
    assert refused(capsys, BAD_CONFIGS[case][1], *argv)  # load_config_file's words


def test_a_missing_or_unreadable_config_file_is_a_config_error(tmp_path):
    with pytest.raises(ConfigError, match="no such file"):
        load_config_file(tmp_path / "config.json")
    (tmp_path / "config.json").mkdir()
    with pytest.raises(ConfigError, match="cannot read"):
        load_config_file(tmp_path / "config.json")


GOOD_SPEC = {"name": "point-mass", "obs_dim": 3, "act_dim": 2, "global_dims": [0, 1], "xy_dims": [0, 1]}


def test_a_good_env_spec_file_loads(tmp_path):
    p = tmp_path / "env_spec.json"
    p.write_text(json.dumps(GOOD_SPEC, indent=2))
    assert load_env_spec_file(p) == GOOD_SPEC


BAD_SPECS = {
    "invalid JSON": ('{"name": "x"', "not valid JSON"),
    "list": ("[]", "not a JSON object"),
    "missing key": (json.dumps({k: v for k, v in GOOD_SPEC.items() if k != "act_dim"}), "no 'act_dim'"),
    "unknown key": (json.dumps({**GOOD_SPEC, "extra": 1}), "unknown field(s) ['extra']"),
    "string dim": (json.dumps({**GOOD_SPEC, "obs_dim": "3"}), "'obs_dim' must be an integer >= 1"),
    "bool dim": (json.dumps({**GOOD_SPEC, "act_dim": True}), "'act_dim' must be an integer >= 1"),
    "zero dim": (json.dumps({**GOOD_SPEC, "act_dim": 0}), "'act_dim' must be an integer >= 1"),
    "huge dim": (json.dumps(GOOD_SPEC).replace('"obs_dim": 3', '"obs_dim": ' + "9" * 5000), "out of range"),
    "dims not a list": (json.dumps({**GOOD_SPEC, "xy_dims": "0,1"}), "'xy_dims' must be a list"),
    "dim out of obs": (json.dumps({**GOOD_SPEC, "xy_dims": [0, 3]}), "'xy_dims' must be a list"),
    "repeated dim": (json.dumps({**GOOD_SPEC, "global_dims": [1, 1]}), "'global_dims' must be a list"),
    "empty name": (json.dumps({**GOOD_SPEC, "name": ""}), "'name' must be a non-empty string"),
}  # fmt: skip


@pytest.mark.parametrize("case", list(BAD_SPECS))
def test_a_damaged_env_spec_file_is_one_config_error(tmp_path, case):
    text, expected = BAD_SPECS[case]
    p = tmp_path / "env_spec.json"
    p.write_text(text)
    with pytest.raises(ConfigError) as e:
        load_env_spec_file(p)
    msg = str(e.value)
    assert msg.startswith(f"{p}: ") and expected in msg, msg
    assert "\n" not in msg
    with pytest.raises(ConfigError, match="no such file"):
        load_env_spec_file(tmp_path / "nope.json")


# ---- 11. planted symlinks ---------------------------------------------------------------------


@pytest.fixture
def outside(tmp_path):
    target = tmp_path / "outside.txt"
    target.write_text("precious\n")
    run = tmp_path / "run"
    run.mkdir()
    return run, target


def test_a_symlinked_temporary_file_is_not_followed(outside):
    run, target = outside
    (run / ".config.json.tmp").symlink_to(target)
    atomic_write_bytes(run / "config.json", lambda f: f.write(b"{}"))
    assert target.read_text() == "precious\n"
    assert not (run / "config.json").is_symlink() and (run / "config.json").read_bytes() == b"{}"
    assert not (run / ".config.json.tmp").exists() and not (run / ".config.json.tmp").is_symlink()


def test_a_symlinked_destination_is_replaced_not_written_through(outside):
    run, target = outside
    (run / "checkpoints").mkdir()
    ckpt = run / "checkpoints" / "ckpt_000001.npz"
    ckpt.symlink_to(target)
    checkpoint.save(ckpt, _tree(), {"iteration": 1})
    assert target.read_text() == "precious\n" and not ckpt.is_symlink()
    assert checkpoint.load(ckpt, _tree(), require=())[1]["iteration"] == 1


def test_a_stale_temporary_file_left_by_a_crash_does_not_block_the_next_write(tmp_path):
    (tmp_path / ".summary.json.tmp").write_bytes(b"half a summ")
    atomic_write_bytes(tmp_path / "summary.json", lambda f: f.write(b"{}"))
    assert (tmp_path / "summary.json").read_bytes() == b"{}" and _leftovers(tmp_path) == []


def test_the_temporary_file_is_created_exclusively_without_following_links(tmp_path, monkeypatch):
    flags = []
    real = os.open

    def spy(path, flag, *a, **k):
        flags.append((Path(path).name, flag))
        return real(path, flag, *a, **k)

    monkeypatch.setattr(os, "open", spy)
    atomic_write_bytes(tmp_path / "x", lambda f: f.write(b"1"))
    (name, flag), *_ = flags
    assert name == ".x.tmp"
    assert flag & os.O_CREAT and flag & os.O_EXCL and flag & os.O_NOFOLLOW


@pytest.mark.parametrize("mode", ["w", "a", "a+", "wb"])
def test_open_nofollow_refuses_a_planted_symlink(outside, mode):
    run, target = outside
    (run / ".lock").symlink_to(target)
    with pytest.raises(OSError) as e:
        open_nofollow(run / ".lock", mode)
    assert e.value.errno == errno.ELOOP
    assert target.read_text() == "precious\n"
    with open_nofollow(run / "summary.json", mode) as f:  # a plain file opens as open() would
        f.write(b"{}" if "b" in mode else "{}")
    assert (run / "summary.json").read_text() == "{}"


def test_the_metrics_logger_does_not_write_through_a_symlink(outside):
    run, target = outside
    (run / "metrics.csv").symlink_to(target)
    with pytest.raises(OSError):
        MetricsLogger(run, tensorboard=False)
    assert target.read_text() == "precious\n"


def test_cutting_back_metrics_replaces_a_symlink_and_leaves_its_target(outside):
    run, target = outside
    target.write_text("iteration,env_steps\n1,100\n2,200\n")
    (run / "metrics.csv").symlink_to(target)
    with pytest.warns(UserWarning, match="symbolic link"):  # one reader policy: a link is never read
        truncate_metrics(run, 1, columns=["iteration", "env_steps"])
    assert target.read_text() == "iteration,env_steps\n1,100\n2,200\n"
    assert not (run / "metrics.csv").is_symlink() and _iterations(run / "metrics.csv") == []


# ---- 12. set-aside corrupt checkpoints ----------------------------------------------------------


def test_set_aside_corrupt_keeps_the_newest_few(tmp_path):
    d = tmp_path / "checkpoints"
    d.mkdir()
    for i in (8, 3, 9, 5, 7):  # set aside in this order (not the order of their names)
        p = d / f"ckpt_{i:06d}.npz"
        p.write_bytes(b"garbage")
        assert set_aside_corrupt(p, keep=3) == d / f"ckpt_{i:06d}.npz.corrupt"
        assert not p.exists()
    assert sorted(p.name for p in d.iterdir()) == [
        "ckpt_000005.npz.corrupt", "ckpt_000007.npz.corrupt", "ckpt_000009.npz.corrupt"]  # fmt: skip
    (d / "ckpt_000001.npz").write_bytes(b"x")
    set_aside_corrupt(d / "ckpt_000001.npz", keep=1)
    assert sorted(p.name for p in d.iterdir()) == ["ckpt_000001.npz.corrupt"]


def test_set_aside_corrupt_leaves_other_files_and_symlink_targets(outside):
    run, target = outside
    (run / "ckpt_000001.npz.corrupt").symlink_to(target)
    (run / "ckpt_000002.npz").write_bytes(b"x")
    (run / "ckpt_000003.npz").write_bytes(b"good")
    set_aside_corrupt(run / "ckpt_000002.npz", keep=1)
    assert sorted(p.name for p in run.iterdir()) == ["ckpt_000002.npz.corrupt", "ckpt_000003.npz"]
    assert target.read_text() == "precious\n"


def test_a_run_from_before_new_columns_gets_them_appended_and_keeps_its_rows(tmp_path):
    from dads.metrics import MetricsLogger, read_metrics

    old = ["iteration", "env_steps", "a"]
    (tmp_path / "metrics.csv").write_text("iteration,env_steps,a\r\n1,10,0.5\r\n")
    logger = MetricsLogger(tmp_path, tensorboard=False, columns=old + ["b"])
    logger.log({"iteration": 2, "env_steps": 20, "a": 0.25, "b": 7.0})
    logger.close()
    rows = read_metrics(tmp_path)
    assert [r["iteration"] for r in rows] == [1, 2] and rows[0]["a"] == 0.5
    assert math.isnan(rows[0]["b"]) and rows[1]["b"] == 7.0


def test_a_file_with_other_columns_is_appended_to_under_its_own_header(tmp_path):
    from dads.metrics import MetricsLogger

    (tmp_path / "metrics.csv").write_text("iteration,env_steps,x\r\n1,10,3\r\n")
    logger = MetricsLogger(tmp_path, tensorboard=False, columns=["iteration", "env_steps", "y"])
    logger.log({"iteration": 2, "env_steps": 20, "x": 4, "y": 5})
    logger.close()
    lines = (tmp_path / "metrics.csv").read_text().splitlines()
    assert lines == ["iteration,env_steps,x", "1,10,3", "2,20,4"]
