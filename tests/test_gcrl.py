"""Goal-conditioned RL (``dads gcrl``): the observation and rewards of its environment, its runs in
the shared trainer loop, a learning test on the point-mass, evaluation by the shared protocols,
and one-line refusals."""

import json

import gymnasium as gym
import numpy as np
import pytest
from cli_helpers import refused

from dads.config import ConfigError
from dads.envs import PointMass
from dads.methods.gcrl import GoalConditionedEnv, gcrl_config, make_gcrl_env
from dads.protocols import evaluate_protocol
from dads.runs import load_run
from dads.trainer import train


def _env(sparse=False, goal=None, goal_range=3.0):
    low = gym.wrappers.TimeLimit(PointMass(10.0), 20)
    return GoalConditionedEnv(low, (2,), (0, 1), goal_range, sparse, goal)


def test_observation_is_local_state_and_position_minus_goal():
    env = _env(goal=(2.0, -1.0))
    obs, info = env.reset(seed=0)
    np.testing.assert_allclose(obs, [0.0, -2.0, 1.0])  # theta, then u - g with u = 0
    obs, r, *_ , info = env.step(np.array([1.0, 0.0], np.float32))  # 0.2 m along x
    np.testing.assert_allclose(obs, [0.0, 0.2 - 2.0, 1.0], atol=1e-6)
    np.testing.assert_allclose(info["xy"], [0.2, 0.0], atol=1e-6)
    assert r == pytest.approx(-np.hypot(1.8, 1.0), rel=1e-5)  # dense: -||g - u'||


def test_sparse_reward_is_one_within_1_5():
    env = _env(sparse=True, goal=(1.6, 0.0))
    env.reset(seed=0)
    _, r0, *_ = env.step(np.array([0.0, 0.0], np.float32))  # d = 1.6
    _, r1, *_ = env.step(np.array([1.0, 0.0], np.float32))  # d = 1.4
    assert (r0, r1) == (0.0, 1.0)


def test_goal_drawn_per_episode_from_the_box_and_reproducible():
    env = _env(goal_range=3.0)
    goals = [env.reset(seed=5 if i == 0 else None)[1]["goal"] for i in range(50)]
    g = np.stack(goals)
    assert np.all(np.abs(g) <= 3.0) and len(np.unique(g[:, 0])) == 50
    assert g[:, 0].min() < -2 and g[:, 0].max() > 2  # spread over the box, not a fixed point
    again = _env(goal_range=3.0)
    np.testing.assert_allclose(again.reset(seed=5)[1]["goal"], goals[0])


def test_vector_env_fixed_goals_and_spec():
    cfg = gcrl_config("point-mass", "dense", episode_length=10)
    venv, spec = make_gcrl_env(cfg, goals=np.array([[1.0, 2.0], [-3.0, 0.0]], np.float32))
    obs, info = venv.reset(seed=0)
    np.testing.assert_allclose(obs[:, 1:], [[-1.0, -2.0], [3.0, 0.0]])
    assert spec.obs_dim == 3 and spec.global_dims == () and venv.num_envs == 2
    venv.close()


@pytest.fixture(scope="module")
def trained(tmp_path_factory):
    """A dense GCRL run on the point-mass, goals in [-3, 3]^2 (20k steps, ~30 s)."""
    run_dir = tmp_path_factory.mktemp("gcrl") / "dense"
    cfg = gcrl_config("point-mass", "dense", goal_range=3.0, total_env_steps=20_000, eval_every=25,
                      keep_every=10_000, run_dir=str(run_dir), progress=False, seed=0)  # fmt: skip
    summary = train(cfg.validate())
    return run_dir, summary


def test_gcrl_learns_to_reach_goals_in_its_training_box(trained):
    run_dir, summary = trained
    assert summary["eval_success"] >= 5 / 6, summary  # measured 1.0 (6 goals x 0.3 of the paper's)
    assert summary["eval_delta"] < 0.45, summary  # measured 0.27; random actions stay near 1
    header = (run_dir / "metrics.csv").read_text().splitlines()[0].split(",")
    assert "task_reward" in header and "eval_delta" in header and "intrinsic_reward" not in header
    kept = sorted(p.name for p in (run_dir / "checkpoints" / "kept").glob("ckpt_*.npz"))
    assert len(kept) == 2, kept  # --keep-every 10000: at 10k and 20k env steps


def test_gcrl_is_measured_by_the_shared_protocols(trained, tmp_path):
    run_dir, _ = trained
    run = load_run(run_dir)
    s = evaluate_protocol(run, "distance-sweep", tmp_path, rewards=("dense", "sparse"), seeds=(0,),
                          steps=60, scale=0.2)  # fmt: skip
    assert list(s["results"]) == ["dense/policy"]  # its own reward only
    rows = list((tmp_path / "episodes.csv").read_text().splitlines())
    assert len(rows) == 1 + 6 * 8  # six distances x eight directions
    assert s["results"]["dense/policy"]["delta"]["mean"] < 0.8


def test_gcrl_resumes(trained, tmp_path):
    import shutil

    run_dir, _ = trained
    copy = tmp_path / "run"
    shutil.copytree(run_dir, copy)
    cfg = json.loads((copy / "config.json").read_text())
    cfg.update(total_env_steps=20_800, run_dir=str(copy))
    from dads.config import TrainConfig

    summary = train(TrainConfig.from_dict(cfg), resume=True)
    iters = [int(r.split(",")[0]) for r in (copy / "metrics.csv").read_text().splitlines()[1:]]
    assert iters == list(range(1, len(iters) + 1)) and summary["env_steps"] == 20_800


@pytest.mark.parametrize("argv,needle", [
    (["gcrl", "--env", "humanoid"], "point-mass or ant"),
    (["gcrl", "--env", "point-mass", "--goal-range", "0"], "--goal-range"),
    (["gcrl", "--env", "point-mass", "--keep-every", "-1"], "--keep-every"),
    (["train", "--algorithm", "gcrl"], "dads gcrl"),
    (["gcrl", "--resume", "{tmp}", "--reward", "sparse"], "--reward"),
    (["gcrl", "--resume", "{tmp}"], "not a dads run directory"),
])  # fmt: skip
def test_gcrl_refusals(argv, needle, capsys, tmp_path):
    argv = [a.replace("{tmp}", str(tmp_path)) for a in argv]
    assert refused(capsys, needle, *argv)


def test_gcrl_config_is_validated():
    with pytest.raises(ConfigError, match="goal-reward"):
        gcrl_config("point-mass", "shaped").validate()
