"""The shipped Ant skills (``pretrained/ant-xy``): they load from a fresh clone, and zero-shot
planning with them reaches paper goals that random skills do not."""

import json
from pathlib import Path

import numpy as np
import pytest
from cli_helpers import dads

from dads.config import ConfigError
from dads.runs import load_run
from dads.zero_shot import navigate

ANT = Path(__file__).parents[1] / "pretrained" / "ant-xy"
GOALS = [(0.0, -10.0), (10.0, -10.0)]  # two of the six paper goals (spec section 7)


@pytest.fixture(scope="module")
def ant():
    assert (ANT / "model.npz").is_file(), "pretrained/ant-xy is part of the repository"
    return load_run(ANT)


def test_pretrained_ant_is_small_and_documented(ant):
    assert (ANT / "model.npz").stat().st_size < 8 * 2**20  # a few MB: no optimiser, no replay
    cfg = json.loads((ANT / "config.json").read_text())
    assert cfg["env"] == "ant" and cfg["xy_prior"] and not cfg["prior_state_input"]
    assert ant.meta["env_steps"] == 2_002_000 and cfg["num_alt_skills"] == 500 and cfg["hidden"] == 256
    assert len((ANT / "metrics.csv").read_text().splitlines()) > 100
    assert "dads train" in (ANT / "README.md").read_text()


def test_the_fast_preset_is_the_schedule_of_the_shipped_ant_skills():
    """`dads train --preset ant-xy-fast --seed 0` trains with the config of pretrained/ant-xy:
    every field but the run's own (folder, progress, evaluation and checkpoint cadence)."""
    from dads.config import preset_config
    from dads.run_files import load_config_file

    shipped = load_config_file(ANT / "config.json").flat()  # its flat config.json of every method's fields
    fast = preset_config("ant-xy-fast", seed=0).flat()
    own = {"run_dir", "progress", "eval_every", "checkpoint_every", "keep_every"}
    differ = {f for f in fast if f not in own and fast[f] != shipped[f]}
    assert not differ, {f: (fast[f], shipped[f]) for f in differ}


def test_pretrained_ant_plans_to_paper_goals(ant):
    # dense MPPI, 200 steps, 3 seeds (one Ant episode is noisy: a single one can miss); measured
    # 0.40 and 0.39 (single episodes 0.36-0.43) on the machine that trained it (the skills shipped
    # before, pretrained/ant-xy-1.5m: 0.42 and 0.41), random skills 1.1-1.4 on these goals
    deltas = np.array([[m["delta"] for m in navigate(ant, GOALS, steps=200, seed=s).metrics]
                       for s in range(3)])  # fmt: skip
    assert np.all(deltas.mean(0) < 0.46), deltas
    rnd = navigate(ant, GOALS, steps=200, seed=0, random_skills=True)
    assert np.mean([m["delta"] for m in rnd.metrics]) > 0.8  # random skills do not get there


def test_pretrained_ant_cli(tmp_path):
    r = dads("plan", "--run", ANT, "--goal", "10,10", "--steps", "40", "--out", tmp_path)
    assert r.returncode == 0, r.stderr[-2000:]
    report = json.loads(r.stdout)
    assert report["final_distance"] < np.hypot(10, 10)  # it went towards the goal


@pytest.mark.parametrize("diayn_dir,dads_dir", [("ant-xy-diayn", "ant-xy"),
                                                ("ant-xy-diayn-1.5m", "ant-xy-1.5m")])  # fmt: skip
def test_pretrained_diayn_ant_is_the_same_budget_and_refuses_planning(diayn_dir, dads_dir):
    # the fig. 6 / fig. 8 baseline, on equal terms with the DADS skills the docs compare it with
    diayn, dads_skills = load_run(ANT.parent / diayn_dir), load_run(ANT.parent / dads_dir)
    assert diayn.models.cfg.algorithm == "diayn" and diayn.models.skill_key == "discriminator"
    assert diayn.meta["env_steps"] == dads_skills.meta["env_steps"]  # trained for the same env steps
    for field in ("env", "episode_length", "hidden", "collect_steps", "agent_steps", "skill_dim",
                  "buffer_size", "batch_size", "importance_sampling", "reward_scale"):  # fmt: skip
        assert getattr(diayn.models.cfg, field) == getattr(dads_skills.models.cfg, field), field
    with pytest.raises(ConfigError, match="DIAYN"):
        navigate(diayn, GOALS, steps=10)


def ant_pixels(frames: np.ndarray) -> np.ndarray:
    """Per frame, the pixels of the Ant's colour (the tan 0.8, 0.6, 0.4 of gymnasium's ant.xml): red
    well above blue. The floor is grey/black/white, the goal green: none of them passes."""
    rgb = frames.astype(int)
    return ((rgb[..., 0] - rgb[..., 2] > 60) & (rgb[..., 0] > 120)).sum((1, 2))


def test_ant_video_follows_the_ant_to_a_goal_10_m_away(tmp_path):
    import imageio.v2 as imageio

    # One episode's outcome hangs on the last bits of the arithmetic (the Ant may tip over): `dads plan
    # --goal 10,10 --steps 200` ended 0.36 / 0.55 / 7.29 m from the goal with seeds 0 / 1 / 2, and
    # 12.99 / 0.43 / 0.53 m with XLA's other CPU code generator (--xla_cpu_use_fusion_emitters=false,
    # whose numbers differ in the 6th digit, as another CPU's may). Seed 1 reached it with both.
    r = dads("plan", "--run", ANT, "--goal", "10,10", "--steps", "200", "--seed", "1", "--video",
             "--out", tmp_path)  # fmt: skip
    assert r.returncode == 0, r.stderr[-2000:]
    assert "os.fork()" not in r.stderr  # the encoder is not forked from the JAX process
    report = json.loads(r.stdout)
    assert np.hypot(10, 10) - report["final_distance"] >= 10  # it travelled 10+ m from the origin
    video = Path(report["video"])
    assert video.stat().st_size < 2 * 2**20
    frames = np.stack(list(imageio.get_reader(video, format="FFMPEG").iter_data()))
    assert frames.shape == (200, 320, 640, 3)  # follow view | top view, one frame per step
    follow, top = frames[:, :, :320], frames[:, :, 320:]
    assert ant_pixels(follow).min() > 200  # the Ant is in every frame of the follow view
    green = (top[..., 1].astype(int) - top[..., 0] > 60).sum((1, 2))
    assert green.min() > 50  # the goal marker is in every top view
    # the last frame shows the Ant at the goal (its green disc in view), not back at the origin
    # after the vector env's autoreset (the goal 14 m away, out of view)
    assert report["final_distance"] < 3
    assert (follow[-1, ..., 1].astype(int) - follow[-1, ..., 0] > 60).sum() > 100
    assert (follow[0, ..., 1].astype(int) - follow[0, ..., 0] > 60).sum() == 0


CHEETAH = Path(__file__).parents[1] / "pretrained" / "halfcheetah"


def test_pretrained_halfcheetah_runs_backward_and_flips_forward():
    """The shipped HalfCheetah skills (README "HalfCheetah"), 200-step episodes (10 s): skills with
    z0 < -0.3 run backward upright (measured -2.97 and -2.73 m/s for these two), the forward ones
    flip onto their backs and shuffle at ~0.2 m/s (measured +0.19 and +0.22, upside down 94% of the
    time). Thresholds with margin for the stochastic policy."""
    from dads.zero_shot import rollout_run

    run = load_run(CHEETAH)
    assert (CHEETAH / "model.npz").stat().st_size < 2**20 and run.models.cfg.xy_prior
    skills = np.array([[-0.9, 0.5], [-0.6, -0.6], [0.5, 0.0], [0.9, -0.5]], np.float32)
    traj, _ = rollout_run(run, skills, 200, seed=1)
    velocity = (traj[-1][:, 0] - traj[0][:, 0]) / (200 * 0.05)  # x is obs 0; dt 0.05 s
    upside_down = (np.abs(traj[1:, :, 2]) > np.pi / 2).mean(0)  # obs 2: the torso's pitch
    assert np.all(velocity[:2] < -1.5), velocity  # running backward
    assert np.all(upside_down[:2] < 0.1), upside_down  # on its feet
    assert np.all((velocity[2:] > 0) & (velocity[2:] < 1.0)), velocity  # forward, but not running
    assert np.all(upside_down[2:] > 0.5), upside_down
