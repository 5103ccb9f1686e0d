"""`dads sweep --address` on a two-node Ray cluster on one machine (``ray.cluster_utils.Cluster``):
a sweep spread over both nodes, the worker node lost mid-trial, its trial resumed on the head node
from its checkpoint, the report the same as a single-node run's. Minutes, not seconds: marked
``cluster``, deselected by default (pyproject's addopts); ``make cluster-test`` runs it. Beside it,
in the default suite, the sweep's stdout kept free of what Ray prints there (a lost raylet's error)."""

import contextlib
import dataclasses
import json
import os
import shutil
import signal
import subprocess
import sys
import tempfile
import time
from pathlib import Path

import pytest

from dads.metrics import read_metrics

# a tiny point-mass trial whose iterations end on episode boundaries (4 envs x 25 steps = one
# 25-step episode each per iteration), a checkpoint and an evaluation after every iteration
SETS = ["num_envs=4", "collect_steps=100", "initial_collect_steps=100", "episode_length=25",
        "dynamics_steps=2", "agent_steps=2", "batch_size=32", "eval_skills=4",
        "checkpoint_every=1", "eval_every=1"]  # fmt: skip
BUDGET = 1200  # 11 iterations after the initial collection
GRID = ["hidden=32"]
NAMES = ["hidden=32_seed=0", "hidden=32_seed=1"]


def _parents() -> dict[int, int]:
    out = {}
    for name in os.listdir("/proc"):
        if name.isdigit():
            with contextlib.suppress(OSError, ValueError, IndexError):
                out[int(name)] = int(Path(f"/proc/{name}/stat").read_text().rsplit(")", 1)[1].split()[1])
    return out


def _descends(pid: int, ancestor: int) -> bool:
    parent, hops = _parents(), 0
    while pid in parent and pid != ancestor and hops < 64:
        pid, hops = parent[pid], hops + 1
    return pid == ancestor


def _descendants(root: int) -> set[int]:
    return {p for p in _parents() if p != root and _descends(p, root)}


def _alive(pid: int) -> bool:
    try:
        return Path(f"/proc/{pid}/stat").read_text().rsplit(")", 1)[1].split()[0] != "Z"
    except OSError:
        return False


def _holder(run: Path) -> int | None:
    """The pid in RUN/.lock when that process is alive (the trainer of the run, a Ray worker)."""
    try:
        pid = int((run / ".lock").read_text())
    except (OSError, ValueError):
        return None
    return pid if _alive(pid) else None


def _poll(what, timeout: float, proc: subprocess.Popen, why: str):
    deadline = time.time() + timeout
    while time.time() < deadline:
        got = what()
        if got:
            return got
        assert proc.poll() is None, f"the sweep ended, waiting for {why}: {proc.communicate()[1][-3000:]}"
        time.sleep(0.02)
    raise AssertionError(f"timed out waiting for {why}")


def _raylet(node) -> int:
    return node.all_processes["raylet"][0].process.pid


def _without_timing(run: Path) -> list[dict]:
    return [{k: v for k, v in r.items() if k != "env_steps_per_s"} for r in read_metrics(run)]


def test_what_ray_prints_while_the_sweep_is_connected_goes_to_stderr(tmp_path, monkeypatch, capsys):
    """Ray's driver prints on sys.stdout, from a thread and at any moment while it is connected
    (also after Tune's fit has returned), the errors published to every driver: a lost node's
    "(raylet) Raylet is terminated ...". The sweep's stdout is its JSON result, so everything Ray
    prints goes to stderr from ``ray.init`` until ``ray.shutdown`` has joined that thread (a
    stand-in for Ray that prints at both ends; found by the two-node test below, whose stdout
    began with that line)."""
    import types

    from dads.sweep import Sweep, run_sweep

    said = "(raylet) Raylet is terminated. Termination is unexpected."

    class Tuner:
        def __init__(self, *args, **kwargs):
            pass

        def fit(self):
            return []

    tune = types.SimpleNamespace(Stopper=object, Callback=object, Tuner=Tuner, grid_search=lambda v: v,
                                 with_resources=lambda f, r: f, TuneConfig=dict, RunConfig=dict,
                                 FailureConfig=dict)  # fmt: skip
    ray = types.SimpleNamespace(tune=tune, init=lambda **kw: print(said), shutdown=lambda: print(said),
                                cluster_resources=lambda: {"CPU": 2.0})  # fmt: skip
    monkeypatch.setitem(sys.modules, "ray", ray)
    monkeypatch.setitem(sys.modules, "ray.tune", tune)
    sweep = Sweep.from_args("point-mass", "0", [], ["total_env_steps=300"], str(tmp_path / "sw"))
    assert run_sweep(sweep, log=lambda m: None)["failed"] == {}
    out, err = capsys.readouterr()
    assert out == "" and err.count(said) == 2, (out, err)


@pytest.mark.cluster
def test_a_two_node_sweep_survives_losing_a_node_and_reports_as_one_node(tmp_path, monkeypatch):
    """Head and worker node of 1 CPU each (``--cpus-per-trial 1``: one trial on each). Once the
    worker node's trial has written its checkpoint of iteration 2, the node is killed (its raylet,
    object store, agents and the trial's worker: a lost machine). Tune retries the trial
    (``--max-failures``) on the head node once that node's own trial is done; it continues from
    its newest checkpoint in its run directory (rows before it untouched, consecutive, the budget
    reached once). The sweep's report equals, file for file, that of the same sweep run without
    ``--address`` on this machine where the same trial is resumed from the same checkpoint."""
    from ray.cluster_utils import Cluster

    from dads.sweep import Sweep
    from dads.trainer import train_to_budget

    # Ray's files (and its ray_current_cluster, which a plain `ray.init()` on this machine would
    # join) in a directory of this test; the trials' workers inherit this environment from the
    # raylets: not the suite's JAX cache (a killed worker could leave a torn entry) but the CLI's
    # own in this test, whose torn entries the next process drops
    ray_tmp = tempfile.mkdtemp(prefix="dads-ray-")  # short: Ray's socket paths must fit 107 bytes
    monkeypatch.setenv("RAY_TMPDIR", ray_tmp)
    monkeypatch.setenv("RAY_USAGE_STATS_ENABLED", "0")
    monkeypatch.delenv("JAX_COMPILATION_CACHE_DIR", raising=False)
    monkeypatch.setenv("DADS_JAX_CACHE", str(tmp_path / "jax-cache"))
    sets = [a for s in [*SETS, f"total_env_steps={BUDGET}"] for a in ("--set", s)]
    argv = ["sweep", "--preset", "point-mass", "--seeds", "0-1", "--grid", *GRID, *sets,
            "--cpus-per-trial", "1"]  # fmt: skip
    out = tmp_path / "cluster" / "sw"
    # a dead node is noticed after 5 failed health checks 0.5 s apart (default 5 x 3 s)
    fast = {"health_check_initial_delay_ms": 0, "health_check_period_ms": 500}
    cluster = Cluster(initialize_head=True, head_node_args={"num_cpus": 1, "include_dashboard": False,
                                                            "_system_config": fast})  # fmt: skip
    proc = None
    try:
        worker = cluster.add_node(num_cpus=1)
        head_raylet, worker_raylet = _raylet(cluster.head_node), _raylet(worker)
        proc = subprocess.Popen([sys.executable, "-m", "dads.cli", *argv, "--address", cluster.address,
                                 "--run-dir", str(out)], stdout=subprocess.PIPE, stderr=subprocess.PIPE,
                                text=True, start_new_session=True)  # fmt: skip
        runs = [out / n for n in NAMES]
        # (1) spread over the two nodes: each trial's trainer is a worker of another raylet
        holders = _poll(lambda: all(_holder(r) for r in runs) and [_holder(r) for r in runs], 300, proc,
                        "both trials to start")  # fmt: skip
        on_worker = [i for i, pid in enumerate(holders) if _descends(pid, worker_raylet)]
        on_head = [i for i, pid in enumerate(holders) if _descends(pid, head_raylet)]
        assert len(on_worker) == len(on_head) == 1, (holders, head_raylet, worker_raylet)
        lost, kept = runs[on_worker[0]], runs[on_head[0]]
        # (2) the worker node lost mid-trial, once its trial has a checkpoint after two rows
        _poll(lambda: (lost / "checkpoints" / "ckpt_000002.npz").is_file(), 300, proc, "a checkpoint")
        doomed = _descendants(worker_raylet)  # the trial's worker and whatever it started
        cluster.remove_node(worker, allow_graceful=False)  # raylet, object store, agents: SIGKILL
        for pid in doomed:
            with contextlib.suppress(OSError):
                os.kill(pid, signal.SIGKILL)
        old = holders[on_worker[0]]
        _poll(lambda: not _alive(old), 10, proc, "the lost trial's worker to end")
        before = read_metrics(lost)
        # (3) retried on the head node (the only one left), from its checkpoint in its run directory
        new = _poll(lambda: (pid := _holder(lost)) not in (None, old) and pid, 300, proc, "the retry")
        assert _descends(new, head_raylet), (new, head_raylet)  # caught at its start: it trains for seconds
        stdout, stderr = proc.communicate(timeout=600)
        assert proc.returncode == 0, stderr[-3000:]
    finally:
        if proc is not None and proc.poll() is None:
            os.killpg(proc.pid, signal.SIGKILL)
        cluster.shutdown()  # every node's processes; the worker node's are gone already
        shutil.rmtree(ray_tmp, ignore_errors=True)
    result = json.loads(stdout)
    assert sorted(result["trained"]) == NAMES and not result["failed"], stderr[-3000:]
    assert result["retries"] == {lost.name: 1}, stderr[-3000:]
    (resume,) = [json.loads(ln) for ln in (lost / "resumes.jsonl").read_text().splitlines()]
    assert resume["from_iteration"] >= 2 and not (kept / "resumes.jsonl").exists()
    rows = read_metrics(lost)
    assert [r["iteration"] for r in rows] == list(range(1, len(rows) + 1))  # none lost, none twice
    assert [r["env_steps"] for r in rows].count(BUDGET) == 1 and rows[-1]["env_steps"] == BUDGET
    k = resume["from_iteration"]  # the rows up to the checkpoint are the ones written before the kill
    assert [r["env_steps_per_s"] for r in rows[:k]] == [r["env_steps_per_s"] for r in before[:k]]
    # Tune's storage path (DIR/.tune/<trial>/) holds the failure and both attempts' rows: the retry
    # is a new process whose rows go on from the checkpoint (Tune's own count starts again at 1)
    tune_trial = out / ".tune" / lost.name
    assert "Failure # 1" in (tune_trial / "error.txt").read_text()
    tuned = [json.loads(ln) for ln in (tune_trial / "result.json").read_text().splitlines()]
    pids = list(dict.fromkeys(r["pid"] for r in tuned))
    assert len(pids) == 2, pids
    first, second = ([int(r["iteration"]) for r in tuned if r["pid"] == p] for p in pids)
    assert first == list(range(1, len(first) + 1)) and len(first) >= k  # a row past the checkpoint: again
    assert second == list(range(k + 1, len(rows) + 1))

    # (4) the same sweep on one node (a local Ray, no --address): the lost trial brought to the
    # checkpoint it resumed from (what a kill there leaves: a resume from that checkpoint), then
    # the same command; each trial trains the same numbers, so the reports are the same files
    ref = tmp_path / "single" / "sw"
    sweep = Sweep.from_args("point-mass", "0-1", GRID, [*SETS, f"total_env_steps={BUDGET}"], str(ref))
    (t,) = [t for t in sweep.trials() if t.name == lost.name]
    train_to_budget(dataclasses.replace(t.cfg, total_env_steps=resume["env_steps"]))
    env = {name: v for name, v in os.environ.items() if name != "RAY_TMPDIR"}
    env["RAY_ADDRESS"] = "local"  # a local Ray of its own, whatever `ray start` ran on this machine
    r = subprocess.run([sys.executable, "-m", "dads.cli", *argv, "--run-dir", str(ref)], capture_output=True,
                       text=True, env=env, timeout=600)  # fmt: skip
    assert r.returncode == 0, r.stderr[-3000:]
    assert sorted(json.loads(r.stdout)["trained"]) == NAMES
    for n in NAMES:  # every column but the throughput (wall-clock time) is the same
        assert _without_timing(ref / n) == _without_timing(out / n), n
    from dads.cli import main

    for d in (ref, out):  # `dads sweep --report DIR` (the sweep wrote the same at its end)
        assert main(["sweep", "--report", str(d)]) == 0
    for f in ("report.json", "report.csv", "curves.png"):
        assert (ref / "report" / f).read_bytes() == (out / "report" / f).read_bytes(), f
    md = [(d / "report" / "report.md").read_text().splitlines() for d in (ref, out)]
    assert md[0][1:] == md[1][1:] and md[1][0] == f"# Sweep report: {out}"  # the title names DIR
