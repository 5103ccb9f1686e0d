"""Learning tests on the point-mass: after a short budget the skills must be distinct and
predictable, and zero-shot planning with them must reach goals; a (nearly) untrained agent and
random skills must fail the same thresholds."""

import numpy as np
import pytest

from dads.config import preset_config
from dads.demo import QUADRANT_GOALS
from dads.metrics import read_metrics
from dads.runs import load_run
from dads.trainer import train
from dads.zero_shot import navigate

pytestmark = pytest.mark.slow

MIN_REWARD = 0.6  # mean intrinsic reward of the eval skills; max is log(101) = 4.6
MIN_DISTINCT = 6.0  # mean pairwise distance of final x-y positions (arena half-width 10)
MAX_DELTA = {"dense": 0.45, "sparse": 0.6}  # mean Delta over the four quadrant goals, 100 steps
MIN_RANDOM_DELTA = 0.8  # random skills stay far from the goals


def _run(root, name, steps):
    cfg = preset_config("point-mass", run_dir=str(root / name), total_env_steps=steps,
                        progress=False, eval_every=0)  # fmt: skip
    return train(cfg), read_metrics(root / name), root / name


@pytest.fixture(scope="module")
def trained(tmp_path_factory):
    return _run(tmp_path_factory.mktemp("pm"), "trained", 26_000)


def test_point_mass_learns_distinct_predictable_skills(trained):
    summary, rows, _ = trained
    assert summary["eval_reward"] > MIN_REWARD, summary
    assert summary["eval_distinctness"] > MIN_DISTINCT, summary
    rewards = [r["intrinsic_reward"] for r in rows]
    assert np.mean(rewards[-5:]) > np.mean(rewards[:5]) + 0.5  # the reward rose
    assert rows[-1]["dynamics_nll"] < rows[0]["dynamics_nll"]


def test_untrained_agent_fails_the_thresholds(tmp_path):
    summary, _, _ = _run(tmp_path, "untrained", 1)
    assert summary["iterations"] == 1
    assert summary["eval_reward"] < MIN_REWARD / 2
    assert summary["eval_distinctness"] < MIN_DISTINCT


@pytest.mark.parametrize("reward", ["dense", "sparse"])
def test_zero_shot_planning_reaches_goals(trained, reward):
    run = load_run(trained[2])
    sparse = reward == "sparse"
    res = navigate(run, QUADRANT_GOALS, sparse=sparse, steps=100, seed=0)
    delta = np.mean([m["delta"] for m in res.metrics])
    rnd = navigate(run, QUADRANT_GOALS, sparse=sparse, steps=100, seed=0, random_skills=True)
    random_delta = np.mean([m["delta"] for m in rnd.metrics])
    assert delta < MAX_DELTA[reward], (delta, res.metrics)
    assert random_delta > MIN_RANDOM_DELTA, random_delta
    assert sum(m["reached"] for m in res.metrics) >= 3


def test_discrete_skills_learn_too(tmp_path):
    cfg = preset_config("point-mass", run_dir=str(tmp_path / "d"), skill_type="discrete", skill_dim=6,
                        total_env_steps=30_000, progress=False, eval_every=0)  # fmt: skip
    summary = train(cfg)
    assert summary["max_intrinsic_reward"] == pytest.approx(np.log(6))  # exact marginal over 6
    assert summary["eval_reward"] > MIN_REWARD, summary
    assert summary["eval_distinctness"] > MIN_DISTINCT, summary
