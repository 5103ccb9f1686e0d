"""Learning tests on the point-mass: after a short budget the skills must be distinct and
predictable; a (nearly) untrained agent must fail the same thresholds."""

import numpy as np
import pytest

from dads.config import preset_config
from dads.metrics import read_metrics
from dads.trainer import train

MIN_REWARD = 0.6  # mean intrinsic reward of the eval skills; max is log(101) = 4.6
MIN_DISTINCT = 6.0  # mean pairwise distance of final x-y positions (arena half-width 10)


def _run(tmp_path, name, steps):
    cfg = preset_config("point-mass", run_dir=str(tmp_path / name), total_env_steps=steps,
                        progress=False, eval_every=0)  # fmt: skip
    return train(cfg), read_metrics(tmp_path / name)


@pytest.mark.slow
def test_point_mass_learns_distinct_predictable_skills(tmp_path):
    summary, rows = _run(tmp_path, "trained", 26_000)
    assert summary["eval_reward"] > MIN_REWARD, summary
    assert summary["eval_distinctness"] > MIN_DISTINCT, summary
    rewards = [r["intrinsic_reward"] for r in rows]
    assert np.mean(rewards[-5:]) > np.mean(rewards[:5]) + 0.5  # the reward rose
    assert rows[-1]["dynamics_nll"] < rows[0]["dynamics_nll"]


@pytest.mark.slow
def test_untrained_agent_fails_the_thresholds(tmp_path):
    summary, _ = _run(tmp_path, "untrained", 1)
    assert summary["iterations"] == 1
    assert summary["eval_reward"] < MIN_REWARD / 2
    assert summary["eval_distinctness"] < MIN_DISTINCT
