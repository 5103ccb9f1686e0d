"""``dads plan``, ``dads evaluate`` and ``dads analyze`` on tiny runs (discrete skills: the shipped
point-mass ones), in a subprocess."""

import csv
import json
import shutil
from pathlib import Path

import imageio.v2 as imageio
import jax
import numpy as np
import pytest
from cli_helpers import TINY, dads, forbid_compiled_init, one_line_error, ran, refused

from dads.protocols import PROTOCOLS

PRETRAINED = Path(__file__).parents[1] / "pretrained"


@pytest.fixture(scope="module")
def runs(tmp_path_factory):
    from dads.cli import main

    root = tmp_path_factory.mktemp("runs")  # trained in-process (the tests below run the CLI in subprocesses)
    for preset in ("point-mass", "ant-xy-offpolicy"):
        assert main(["train", "--preset", preset, "--run-dir", str(root / preset), *TINY]) == 0
    shutil.copytree(PRETRAINED / "point-mass-discrete", root / "discrete")  # plan writes into the run
    return root


def test_discrete_skills_plan_with_the_enumeration_planner(runs):
    r = dads("plan", "--run", runs / "discrete", "--goal", "2,-2", "--steps", "20")
    assert r.returncode == 0, r.stderr[-2000:]
    assert json.loads(r.stdout)["final_distance"] >= 0
    cfg = json.loads((runs / "discrete" / "config.json").read_text())
    assert cfg["skill_type"] == "discrete" and cfg["skill_dim"] == 8


def test_plan_prints_metrics_and_writes_a_figure(runs):
    r = dads("plan", "--run", runs / "point-mass", "--goal", "3,3", "--steps", "30")
    assert r.returncode == 0, r.stderr[-2000:]
    report = json.loads(r.stdout)
    assert set(report) >= {"delta", "steps_to_goal", "final_distance", "reached", "figure"}
    assert (runs / "point-mass" / "plans" / "plan_3_3_dense.png").stat().st_size > 1000
    # the floor the skills' own speed sets: a straight run to the 4.24 m goal at their median speed
    from dads.tasks import speed_floor_delta

    assert report["median_speed"] >= 0 and 0 <= report["delta_floor"] <= 1
    floor = speed_floor_delta(np.hypot(3, 3), report["median_speed"], 30)
    assert report["delta_floor"] == pytest.approx(floor)


@pytest.mark.parametrize("preset", ["point-mass", "ant-xy-offpolicy"])
def test_plan_video(runs, preset, tmp_path):
    r = dads("plan", "--run", runs / preset, "--goal=-3,2", "--sparse", "--video", "--steps", "12",
             "--out", tmp_path)  # fmt: skip
    assert r.returncode == 0, r.stderr[-2000:]
    assert "os.fork()" not in r.stderr  # JAX's fork warning: the encoder is spawned, not forked
    video = tmp_path / "plan_-3_2_sparse.mp4"
    reader = imageio.get_reader(video, format="FFMPEG")
    frames = list(reader.iter_data())
    assert len(frames) == 12 and frames[0].ndim == 3
    assert frames[0].std() > 1  # an image, not a blank frame
    if preset == "ant-xy-offpolicy":
        assert frames[0].shape == (320, 640, 3)  # the follow view and the top view side by side


def test_pretrained_point_mass_video_does_not_fork_jax(tmp_path):
    r = dads("plan", "--run", PRETRAINED / "point-mass-dads", "--goal", "3,3", "--steps", "10", "--video",
             "--out", tmp_path)  # fmt: skip
    assert r.returncode == 0, r.stderr[-2000:]
    assert "os.fork()" not in r.stderr and "deadlock" not in r.stderr, r.stderr[-2000:]
    frames = list(imageio.get_reader(tmp_path / "plan_3_3_dense.mp4", format="FFMPEG").iter_data())
    assert len(frames) == 10 and frames[0].shape == (320, 320, 3)  # the arena's top view


@pytest.mark.parametrize("protocol", PROTOCOLS)
def test_every_protocol(runs, protocol, capsys):
    # the first protocol in a subprocess, the others in this process (the planner compiled once)
    json.loads(ran(capsys, "evaluate", "--run", runs / "point-mass", "--protocol", protocol, "--seeds", "1",
                   "--steps", "15", "--num-random", "3", "--random-baseline", "--scale", "0.3",
                   "--sparse-reward", "both", in_subprocess=protocol == PROTOCOLS[0]))  # fmt: skip
    out = runs / "point-mass" / "eval" / protocol
    summary = json.loads((out / "summary.json").read_text())
    assert set(summary["results"]) == {f"{w}/{m}" for w in ("dense", "sparse", "sparse-unit")
                                       for m in ("planner", "random-skills")}  # fmt: skip
    with open(out / "episodes.csv") as f:
        rows = list(csv.DictReader(f))
    assert len(rows) == 6 * len(summary["goals"])
    from dads.tasks import speed_floor_delta  # the speed floor of each episode and result

    speed = summary["median_speed"]
    for r in rows:
        floor = speed_floor_delta(float(r["goal_distance"]), speed, 15)
        assert float(r["delta_floor"]) == pytest.approx(floor)
    for result in summary["results"].values():
        assert 0 <= result["delta_floor"] <= 1
    for png in ("delta_vs_distance.png", "trajectories_dense_planner.png",
                "trajectories_sparse_planner.png"):  # fmt: skip
        assert (out / png).stat().st_size > 1000
    assert (out / "delta_vs_distance.csv").exists()


def test_analyze_writes_every_figure_with_its_data(runs):
    r = dads("analyze", "--run", runs / "point-mass", "--steps", "15")
    assert r.returncode == 0, r.stderr[-2000:]
    out = runs / "point-mass" / "analysis"
    for name in ("traces", "orientation", "skill_variance", "interpolation", "prediction_error",
                 "coverage", "skill_ends_polar"):  # fmt: skip
        assert (out / f"{name}.png").stat().st_size > 1000, name
        assert len((out / f"{name}.csv").read_text().splitlines()) > 1, name
    result = json.loads(r.stdout)
    assert result["coverage_cells"] >= 1
    # the polar plot's 20 x 20 z grid: each skill's end, its sector, and their coverage and speed
    with open(out / "skill_ends_polar.csv") as f:
        ends = list(csv.DictReader(f))
    assert len(ends) == 400 == result["polar_skills"]
    from dads.evaluation import COVERAGE_RADIUS

    far = {int(e["sector"]) for e in ends if float(e["distance"]) >= COVERAGE_RADIUS}
    assert result["coverage_16_sectors"] == len(far) / 16
    assert result["median_speed"] == pytest.approx(np.median([float(e["speed"]) for e in ends]), abs=1e-5)
    for e in ends:
        assert int(e["sector"]) == int((float(e["angle_deg"]) % 360) // 22.5) % 16
        assert float(e["speed"]) == pytest.approx(float(e["distance"]) / 15, abs=1e-4)


def test_clear_errors(runs, tmp_path, capsys):
    empty = tmp_path / "empty"
    empty.mkdir()
    # one in a subprocess (what a user sees: the status and stderr of the process), the rest
    # in-process (``refused``: the same status and one line, without a JAX start-up per case)
    assert one_line_error(dads("plan", "--run", empty, "--goal", "1,1"), "not a dads run directory")
    no_ckpt = tmp_path / "no_ckpt"
    no_ckpt.mkdir()
    for name in ("config.json", "env_spec.json"):
        (no_ckpt / name).write_text((runs / "point-mass" / name).read_text())
    assert refused(capsys, "no checkpoints", "plan", "--run", no_ckpt, "--goal", "1,1")
    assert refused(capsys, "--goal", "plan", "--run", runs / "point-mass", "--goal", "1;1")
    assert refused(capsys, "no such run", "plan", "--run", tmp_path / "nope", "--goal", "1,1")
    assert refused(capsys, "--seeds", "evaluate", "--run", runs / "point-mass", "--protocol", "paper-goals",
                   "--seeds", "0")  # fmt: skip
    assert refused(capsys, "--steps", "analyze", "--run", runs / "point-mass", "--steps", "-1")


def test_export_writes_a_small_plan_only_run(runs, tmp_path, capsys, monkeypatch):
    out = tmp_path / "exported"
    r = dads("export", "--run", runs / "ant-xy-offpolicy", "--out", out)
    assert r.returncode == 0, r.stderr[-2000:]
    assert {p.name for p in out.iterdir()} >= {"config.json", "env_spec.json", "metrics.csv", "model.npz"}
    full = max((runs / "ant-xy-offpolicy" / "checkpoints").glob("ckpt_*.npz"))
    assert (out / "model.npz").stat().st_size < full.stat().st_size / 3  # no critics, Adam, replay
    # the exported run plans and analyses like the original, with the same parameters
    from dads.runs import load_run

    forbid_compiled_init(monkeypatch)
    a, b = load_run(runs / "ant-xy-offpolicy"), load_run(out)
    # what an exported run does not store is zeros: critics, the temperature's log, Adam states
    unstored = (b.sac_state.critic, b.sac_state.target_critic, b.sac_state.log_alpha, b.sac_state.critic_opt,
                b.sac_state.actor_opt, b.skill_state.opt_state)  # fmt: skip
    assert not any(np.any(np.asarray(x)) for x in jax.tree_util.tree_leaves(unstored))
    assert any(np.any(np.asarray(x)) for x in jax.tree_util.tree_leaves(a.sac_state.critic))
    for x, y in ((a.sac_state.actor, b.sac_state.actor), (a.skill_state.params, b.skill_state.params),
                 (a.skill_state.batch_stats, b.skill_state.batch_stats)):  # fmt: skip
        for u, v in zip(jax.tree_util.tree_leaves(x), jax.tree_util.tree_leaves(y), strict=True):
            np.testing.assert_array_equal(u, v)
    r = dads("plan", "--run", out, "--goal", "3,3", "--steps", "10", "--out", tmp_path / "p")
    assert r.returncode == 0, r.stderr[-2000:]
    # but it cannot be resumed: one clear line
    assert refused(capsys, "no checkpoints", "train", "--resume", out, "--no-progress")
    assert refused(capsys, "--out", "export", "--run", out, "--out", out)
