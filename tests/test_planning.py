import jax
import jax.numpy as jnp
import numpy as np
import pytest

from dads.planning import DENSE, SPARSE, MPPIConfig, enumerate_plan, mppi, plan_returns, smooth
from dads.tasks import GoalNavigation, goal_task, navigation_metrics, parse_goal


def linear_dynamics(obs, z):
    """Hand-made skill dynamics: the skill is the velocity, 0.1 per step."""
    return obs + 0.1 * z


def test_paper_defaults():
    assert (DENSE.horizon_slots, DENSE.skill_steps, DENSE.candidates, DENSE.refinements) == (1, 10, 50, 10)
    assert (DENSE.temperature, DENSE.sigma, DENSE.smoothing) == (10.0, 1.5, 0.0)
    sparse = (SPARSE.horizon_slots, SPARSE.skill_steps, SPARSE.candidates, SPARSE.smoothing)
    assert sparse == (4, 25, 200, 0.9)


@pytest.mark.parametrize("goal,best", [((10.0, 0.0), (1.0, 0.0)), ((-10.0, -10.0), (-1.0, -1.0)),
                                       ((0.0, -10.0), (0.0, -1.0))])  # fmt: skip
def test_mppi_finds_the_analytically_best_skill(goal, best):
    task = GoalNavigation(jnp.asarray(goal))
    mean, info = mppi(jax.random.PRNGKey(0), jnp.zeros((1, 2)), jnp.zeros(2), linear_dynamics, task,
                      DENSE)  # fmt: skip
    np.testing.assert_allclose(mean[0], best, atol=0.15)
    assert info["best_return"] <= 0


def test_temperature_zero_averages_and_large_picks_the_best():
    # with gamma = 0 every candidate weighs the same: the mean of clipped samples (~0 here)
    cfg0 = MPPIConfig(candidates=4000, refinements=1, temperature=0.0)
    mean, _ = mppi(jax.random.PRNGKey(0), jnp.zeros((1, 2)), jnp.zeros(2), linear_dynamics,
                   GoalNavigation(jnp.array([10.0, 0.0])), cfg0)  # fmt: skip
    np.testing.assert_allclose(mean[0], 0.0, atol=0.05)
    # with a huge gamma the update is the single best candidate
    cfg = MPPIConfig(candidates=64, refinements=1, temperature=1e6)
    key = jax.random.PRNGKey(1)
    task = GoalNavigation(jnp.array([10.0, 0.0]))
    mean, _ = mppi(key, jnp.zeros((1, 2)), jnp.zeros(2), linear_dynamics, task, cfg)
    k = jax.random.split(key, 1)[0]
    plans = jnp.clip(jnp.sqrt(1.5) * jax.random.normal(k, (64, 1, 2)), -1, 1)
    r = plan_returns(plans, jnp.zeros(2), linear_dynamics, task, cfg.skill_steps)
    np.testing.assert_allclose(mean, plans[jnp.argmax(r)], atol=1e-5)


def test_samples_are_clipped_to_the_prior_box():
    cfg = MPPIConfig(candidates=500, refinements=3, sigma=100.0)
    mean, _ = mppi(jax.random.PRNGKey(0), jnp.full((2, 2), 5.0), jnp.zeros(2), linear_dynamics,
                   GoalNavigation(jnp.array([100.0, 100.0])), cfg)  # fmt: skip
    assert np.all(np.abs(mean) <= 1.0 + 1e-6)


def test_smoothing_formula():
    plans = jnp.array([[[1.0], [0.0], [0.0]]])
    out = smooth(plans, 0.9)
    np.testing.assert_allclose(out[0, :, 0], [1.0, 0.9, 0.81], rtol=1e-6)
    np.testing.assert_array_equal(smooth(plans, 0.0), plans)


def test_enumeration_planner_for_discrete_skills():
    dirs = jnp.array([[1.0, 0.0], [0.0, 1.0], [-1.0, 0.0], [0.0, -1.0]])
    predict = lambda obs, z: obs + 0.1 * z @ dirs  # noqa: E731
    plan = enumerate_plan(jnp.eye(4), jnp.zeros(2), predict,
                          GoalNavigation(jnp.array([0.0, -5.0])), MPPIConfig(horizon_slots=2))  # fmt: skip
    np.testing.assert_array_equal(plan.argmax(-1), [3, 3])
    # goal (1, 1): one slot along +x (reaching (1, 0)), the other along +y
    plan = enumerate_plan(jnp.eye(4), jnp.zeros(2), predict,
                          GoalNavigation(jnp.array([1.0, 1.0])), MPPIConfig(horizon_slots=2))  # fmt: skip
    assert sorted(plan.argmax(-1).tolist()) == [0, 1]


def test_goal_rewards_dense_and_sparse():
    obs = jnp.array([[0.0, 0.0, 7.0], [3.0, 4.0, 7.0]])
    dense = GoalNavigation(jnp.array([3.0, 4.0]))
    np.testing.assert_allclose(dense(obs), [-5.0, 0.0])
    sparse = GoalNavigation(jnp.array([3.0, 4.0]), sparse=True, eps=1.0)
    np.testing.assert_allclose(sparse(obs), [0.0, 1.0])


def test_sparse_planning_rewards_released_and_unit():
    # released planner: 5 * 1[d < 2] (strict); unit: 1[d <= 1.5]
    goal = jnp.array([0.0, 0.0])
    obs = jnp.array([[1.5, 0.0], [1.6, 0.0], [1.99, 0.0], [2.0, 0.0], [2.5, 0.0]])
    released = goal_task(goal, (0, 1), sparse=True)
    np.testing.assert_allclose(released(obs), [5.0, 5.0, 5.0, 0.0, 0.0])
    unit = goal_task(goal, (0, 1), sparse=True, sparse_reward="unit")
    np.testing.assert_allclose(unit(obs), [1.0, 0.0, 0.0, 0.0, 0.0])
    np.testing.assert_allclose(goal_task(goal, (0, 1))(obs), [-1.5, -1.6, -1.99, -2.0, -2.5])
    with pytest.raises(ValueError, match="sparse reward"):
        goal_task(goal, (0, 1), sparse=True, sparse_reward="huge")


def test_navigation_metrics_on_a_hand_made_trajectory():
    goal = np.array([3.0, 4.0])  # ||g|| = 5
    pos = np.array([[0.0, 0.0], [3.0, 0.0], [3.0, 3.0], [3.0, 4.0]])
    m = navigation_metrics(pos, goal)
    np.testing.assert_allclose(m["delta"], (5 + 4 + 1 + 0) / 4 / 5)
    assert m["steps_to_goal"] == 3 and m["final_distance"] == 0.0 and m["reached"] == 1.0
    m = navigation_metrics(pos[:2], goal)
    assert np.isnan(m["steps_to_goal"]) and m["reached"] == 0.0


@pytest.mark.parametrize("bad", ["10", "a,b", "1,2,3", "nan,1", ""])
def test_malformed_goals(bad):
    with pytest.raises(ValueError, match="--goal"):
        parse_goal(bad)
    assert parse_goal("10,-5.5") == (10.0, -5.5)


def test_state_free_rollout_equals_step_by_step():
    # linear_dynamics moves by 0.1 z whatever the state: both paths must agree
    plans = jax.random.uniform(jax.random.PRNGKey(0), (7, 3, 2), minval=-1, maxval=1)
    task = GoalNavigation(jnp.array([2.0, -1.0]))
    slow = plan_returns(plans, jnp.zeros(2), linear_dynamics, task, 5)
    fast = plan_returns(plans, jnp.zeros(2), linear_dynamics, task, 5, state_free=True)
    np.testing.assert_allclose(fast, slow, rtol=1e-5)
    sparse = GoalNavigation(jnp.array([0.3, 0.3]), sparse=True, eps=0.5)
    np.testing.assert_allclose(plan_returns(plans, jnp.zeros(2), linear_dynamics, sparse, 5, True),
                               plan_returns(plans, jnp.zeros(2), linear_dynamics, sparse, 5))  # fmt: skip


def test_receding_horizon_shift():
    from dads.planning import shift_plan

    plan = jnp.array([[0.1, 0.2], [0.3, 0.4], [0.5, 0.6]])
    new = shift_plan(plan, jax.random.PRNGKey(0))
    np.testing.assert_array_equal(new[:2], plan[1:])  # the executed first slot is dropped
    assert new.shape == plan.shape and np.all(np.abs(new[2]) <= 1.0)
    assert not np.allclose(new[2], shift_plan(plan, jax.random.PRNGKey(1))[2])  # a fresh random slot
