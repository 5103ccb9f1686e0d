"""Hierarchical control (``dads hierarchical``): the meta-controller's environment, its runs in the
shared trainer loop (checkpoints, resume, metrics), the fig. 8-left figure, and a learning test:
on frozen point-mass DADS skills a meta-controller reaches a goal that random skills do not."""

import csv
import json
from pathlib import Path

import gymnasium as gym
import numpy as np
import pytest
from cli_helpers import dads, one_line_error, refused
from gymnasium.vector import AutoresetMode, SyncVectorEnv

from dads.config import ConfigError
from dads.envs import PointMass
from dads.methods.hierarchical import MetaControllerEnv, hierarchical_config, step_positions
from dads.runs import load_run
from dads.trainer import train
from dads.zero_shot import navigate

SKILLS = Path(__file__).parents[1] / "pretrained" / "point-mass-dads"
DISCRETE_SKILLS = SKILLS.parent / "point-mass-discrete"
GOAL = (6.0, 6.0)


class Recorder:
    """A fake low-level policy: a fixed action, and a record of every (z, seed, count) call."""

    def __init__(self, action=(1.0, 0.0)):
        self.action, self.calls = np.asarray(action, np.float32), []

    def __call__(self, obs, z, seed, count):
        self.calls.append((np.array(z), seed, count))
        return self.action


class StopsAt(gym.Wrapper):
    """Terminates the wrapped env's episode at step ``n``."""

    def __init__(self, env, n):
        super().__init__(env)
        self.n, self.t = n, 0

    def reset(self, **kw):
        self.t = 0
        return self.env.reset(**kw)

    def step(self, a):
        obs, r, _, trunc, info = self.env.step(a)
        self.t += 1
        return obs, r, self.t >= self.n, trunc, info


def _meta(low=None, policy=None, goal=(5.0, 0.0), hold=10, discrete=False, skill_dim=2):
    low = low or gym.wrappers.TimeLimit(PointMass(10.0), 100)
    return MetaControllerEnv(low, policy or Recorder(), (2,), (0, 1), goal, hold, skill_dim, discrete)


def test_skill_is_held_for_h_z_steps_and_the_reward_is_summed():
    policy = Recorder()
    env = _meta(policy=policy)
    obs, _ = env.reset(seed=0)
    np.testing.assert_allclose(obs, [0.0, 5.0, 0.0])  # theta, then g - u
    obs, reward, term, trunc, info = env.step(np.array([0.3, -0.7]))
    assert len(policy.calls) == 10  # H_Z low-level steps, one policy call each
    for z, _, _ in policy.calls:
        np.testing.assert_allclose(z, [0.3, -0.7])  # the same skill throughout
    assert [c for _, _, c in policy.calls] == list(range(10))  # a fresh sampling key each step
    # forward at 0.2 m/step along x: u_t = (0.2 t, 0), reward = -sum_t |5 - 0.2 t| = -(50 - 11)
    assert reward == pytest.approx(-39.0, abs=1e-4)
    np.testing.assert_allclose(obs, [0.0, 3.0, 0.0], atol=1e-5)  # goal delta after 2 m
    np.testing.assert_allclose(info["positions"][:, 0], 0.2 * np.arange(1, 11), atol=1e-5)
    assert not term and not trunc


def test_discrete_skills_are_the_argmax_one_hot():
    policy = Recorder()
    env = _meta(policy=policy, discrete=True, skill_dim=4)
    env.reset(seed=0)
    env.step(np.array([-0.2, 0.9, 0.1, 0.5]))
    np.testing.assert_array_equal(policy.calls[0][0], [0, 1, 0, 0])


def test_an_episode_ending_inside_the_hold_stops_the_hold():
    policy = Recorder()
    env = _meta(low=StopsAt(gym.wrappers.TimeLimit(PointMass(10.0), 100), 3), policy=policy)
    env.reset(seed=0)
    _, reward, term, _, info = env.step(np.zeros(2))
    assert term and len(policy.calls) == 3
    assert reward == pytest.approx(-(4.8 + 4.6 + 4.4), abs=1e-4)  # three steps summed
    np.testing.assert_allclose(info["positions"][3:, 0], 0.6, atol=1e-5)  # the last one repeated


def test_meta_episodes_truncate_with_the_low_level_episode_and_positions_survive_autoreset():
    venv = SyncVectorEnv([lambda: _meta(low=gym.wrappers.TimeLimit(PointMass(10.0), 20))] * 2,
                         autoreset_mode=AutoresetMode.SAME_STEP)  # fmt: skip
    venv.reset(seed=0)
    _, _, _, trunc, info = venv.step(np.zeros((2, 2)))
    assert not trunc.any()
    _, _, term, trunc, info = venv.step(np.zeros((2, 2)))
    assert trunc.all() and not term.any()  # 20 low-level steps = 2 decisions of 10
    pos = step_positions(info, trunc, 10)  # the finished episodes' positions, not the reset's
    np.testing.assert_allclose(pos[:, -1, 0], 4.0, atol=1e-5)


def test_hierarchical_config_is_the_papers_and_refuses_bad_input(tmp_path):
    cfg = hierarchical_config(SKILLS, "6,6").validate()
    assert (cfg.algorithm, cfg.hidden, cfg.actor_lr, cfg.critic_lr, cfg.method.hold_steps) == (
        "hierarchical", 128, 3e-4, 3e-4, 10)  # fmt: skip
    assert (cfg.env, cfg.skill_dim, cfg.episode_length) == ("point-mass", 2, 100)
    with pytest.raises(ConfigError, match="multiple of --hold-steps"):
        hierarchical_config(SKILLS, "6,6", hold_steps=7).validate()
    with pytest.raises(ConfigError, match="two finite numbers"):
        hierarchical_config(SKILLS, "6").validate()
    with pytest.raises(ConfigError, match="no config.json"):
        hierarchical_config(tmp_path, "6,6")


@pytest.fixture(scope="module")
def meta_run(tmp_path_factory):
    root = tmp_path_factory.mktemp("meta")
    cfg = hierarchical_config(SKILLS, f"{GOAL[0]},{GOAL[1]}", run_dir=str(root / "meta"),
                              total_env_steps=12_000, progress=False)  # fmt: skip
    return train(cfg), root / "meta"


def _evals(run_dir):
    with open(run_dir / "metrics.csv", newline="") as f:
        return [r for r in csv.DictReader(f) if r["eval_delta"]]


def test_meta_controller_on_dads_skills_reaches_a_goal_random_skills_do_not(meta_run):
    summary, run_dir = meta_run
    skills = load_run(SKILLS)
    random = [navigate(skills, [GOAL], steps=100, seed=s, random_skills=True).metrics[0] for s in range(3)]
    assert all(m["reached"] == 0 for m in random), random  # random skills never get there
    assert np.mean([m["delta"] for m in random]) > 0.7
    evals = _evals(run_dir)
    first, last = float(evals[0]["eval_delta"]), float(evals[-1]["eval_delta"])
    # measured: 0.72 after the 1,000 initial steps, 0.32 at 12,000 (3 evaluation episodes)
    assert summary["eval_success"] >= 2 / 3, summary
    assert summary["eval_delta"] < 0.45 and last < first - 0.15, (first, last)


def test_meta_run_directory_counts_env_steps_and_resumes(meta_run, tmp_path):
    summary, run_dir = meta_run
    cfg = json.loads((run_dir / "config.json").read_text())
    assert cfg["algorithm"] == "hierarchical" and cfg["method"]["goal"] == "6.0,6.0"
    assert summary["env_steps"] == 12_000  # low-level steps: 10 per stored transition
    rows = list(csv.DictReader(open(run_dir / "metrics.csv")))
    assert {"task_reward", "eval_delta", "q_mean"} <= set(rows[0]) and "dynamics_nll" not in rows[0]
    assert all(float(r["task_reward"]) < 0 for r in rows)  # sums of -||g - u||
    run = load_run(run_dir)
    assert run.models.skill_model is None and run.skill_state is None
    # resume through the CLI: continues from the last checkpoint, same metrics file
    r = dads("hierarchical", "--resume", run_dir, "--total-env-steps", "13000", "--no-progress")
    assert r.returncode == 0, r.stderr[-2000:]
    assert json.loads(r.stdout)["env_steps"] == 13_000
    its = [int(r["iteration"]) for r in csv.DictReader(open(run_dir / "metrics.csv"))]
    assert its == sorted(its) and len(its) == len(set(its))


def test_hierarchical_figure_and_refusals(meta_run, tmp_path):
    _, run_dir = meta_run
    out = tmp_path / "fig"
    r = dads("analyze", "--figure", "hierarchical", "--compare", run_dir, "--out", out, "--seeds", "1")
    assert r.returncode == 0, r.stderr[-2000:]
    result = json.loads(r.stdout)
    assert set(result["references"]) == {"zero-shot MPPI on DADS skills", "random DADS skills"}
    assert result["references"]["zero-shot MPPI on DADS skills"] < result["references"]["random DADS skills"]
    assert (out / "hierarchical.png").stat().st_size > 1000
    rows = list(csv.DictReader(open(out / "hierarchical.csv")))
    assert rows[0]["label"] == "hierarchical DADS" and len(rows) == len(_evals(run_dir))
    # a subprocess for one refusal; the others in-process (the same main(), no JAX start-up each)
    assert one_line_error(dads("plan", "--run", run_dir, "--goal", "1,1"), "hierarchical run")


@pytest.mark.parametrize("argv,needle", [
    (["evaluate", "--run", "{run}", "--protocol", "paper-goals"], "hierarchical run"),
    (["analyze", "--run", "{run}"], "meta-controller run"),
    (["analyze", "--figure", "hierarchical", "--compare", str(SKILLS), "--out", "{tmp}"], "not one"),
    (["analyze", "--figure", "hierarchical", "--run", "{run}"], "needs --compare"),
    (["hierarchical", "--run", "{run}", "--goal", "1,1", "--run-dir", "{tmp}/x"], "meta-controller run"),
    (["hierarchical", "--goal", "1,1"], "needs --run"),
    (["hierarchical", "--run", str(SKILLS), "--goal", "1,y"], "two finite numbers"),
    (["hierarchical", "--run", str(SKILLS), "--goal", "1,1", "--hold-steps", "7"], "multiple of"),
    (["hierarchical", "--resume", "{run}", "--goal", "1,1"], "drop --goal"),
    (["hierarchical", "--resume", str(SKILLS)], "not a meta-controller run"),
    (["train", "--algorithm", "hierarchical"], "dads hierarchical"),
    (["train", "--goal", "1,1"], "--goal is a meta-controller and MBRL field; a DADS run has none"),
])  # fmt: skip
def test_meta_controller_refusals_are_one_line(meta_run, tmp_path, capsys, argv, needle):
    _, run_dir = meta_run
    assert refused(capsys, needle, *[a.format(run=run_dir, tmp=tmp_path) for a in argv])


def test_meta_controller_on_discrete_skills_trains_and_picks_one_hots(tmp_path):
    # the shipped discrete point-mass skills (8 of them; training discrete skills is test_training's)
    cfg = hierarchical_config(DISCRETE_SKILLS, "2,2", run_dir=str(tmp_path / "meta"),
                              total_env_steps=1200, initial_collect_steps=400, progress=False)  # fmt: skip
    summary = train(cfg)
    assert summary["env_steps"] == 1200 and np.isfinite(summary["eval_delta"])
    assert cfg.skill_type == "discrete" and cfg.skill_dim == 8
    from dads.methods.hierarchical import make_meta_env as make_env  # the method's env (Method.make_env)

    venv, spec = make_env(cfg, num_envs=1)
    assert spec.act_dim == 8 and venv.envs[0].unwrapped.discrete  # an 8-vector meta-action, argmax skill
    venv.close()
