import jax
import jax.numpy as jnp
import numpy as np
import pytest

import dads
from dads.intrinsic_reward import intrinsic_reward, skill_rewards
from dads.skill_dynamics import SkillDynamics
from dads.skills import SkillPrior


def test_public_api_is_exported():
    assert dads.intrinsic_reward is intrinsic_reward


def test_code_form_hand_computed():
    # log q true = 0, alternatives -1 and 1 (L = 2):
    # r = log 3 - log(1 + e^-1 + e^1)
    r = intrinsic_reward(jnp.array([0.0]), jnp.array([[-1.0, 1.0]]))
    expected = np.log(3.0) - np.log(1.0 + np.exp(-1.0) + np.exp(1.0))
    np.testing.assert_allclose(r, [expected], rtol=1e-6)


def test_paper_form_hand_computed():
    # eq. 6: log q - log sum_j q_j + log L
    r = intrinsic_reward(jnp.array([2.0]), jnp.array([[1.0, 0.0, -3.0]]), form="paper")
    expected = 2.0 - np.log(np.exp(1.0) + 1.0 + np.exp(-3.0)) + np.log(3.0)
    np.testing.assert_allclose(r, [expected], rtol=1e-6)


@pytest.mark.parametrize("form", ["code", "paper"])
def test_zero_when_every_skill_predicts_the_same(form):
    lq = jnp.array([-3.0, 0.5, 7.0])
    r = intrinsic_reward(lq, jnp.repeat(lq[:, None], 10, 1), form)
    np.testing.assert_allclose(r, 0.0, atol=1e-6)


def test_code_form_bounded_by_log_l_plus_one():
    L = 7
    rng = np.random.default_rng(0)
    lq = jnp.asarray(rng.normal(size=100) * 30)
    alt = jnp.asarray(rng.normal(size=(100, L)) * 30)
    r = intrinsic_reward(lq, alt)
    assert np.all(r <= np.log(L + 1) + 1e-6)
    # and it reaches the bound when the alternatives are hopeless
    r_max = intrinsic_reward(jnp.zeros(1), jnp.full((1, L), -1e4))
    np.testing.assert_allclose(r_max, np.log(L + 1), rtol=1e-6)


@pytest.mark.parametrize("form", ["code", "paper"])
@pytest.mark.parametrize("gap", [1e4, -1e4, 1e30])
def test_no_overflow_with_huge_gaps(form, gap):
    r = intrinsic_reward(jnp.zeros(3), jnp.full((3, 5), gap), form)
    assert np.all(np.isfinite(r))


def test_code_form_clips_at_fifty():
    # a gap of +1e4 is clipped to +50: r = log 2 - log(1 + e^50)
    r = intrinsic_reward(jnp.zeros(1), jnp.full((1, 1), 1e4))
    np.testing.assert_allclose(r, np.log(2.0) - np.logaddexp(0.0, 50.0), rtol=1e-6)


def test_paper_vs_code_form():
    # code form = log(L+1) - log(1 + sum e^d); paper form = log L - log(sum e^d)
    # they differ in both the count (L+1 vs L) and the inclusion of the true skill.
    lq = jnp.array([0.0])
    alt = jnp.array([[0.0, -100.0, -100.0, -100.0]])  # one alternative as good as the truth
    np.testing.assert_allclose(intrinsic_reward(lq, alt, "code"), np.log(5 / 2), rtol=1e-5)
    np.testing.assert_allclose(intrinsic_reward(lq, alt, "paper"), np.log(4), rtol=1e-5)


def test_bad_shapes_and_form():
    with pytest.raises(ValueError, match="shape"):
        intrinsic_reward(jnp.zeros(3), jnp.zeros((4, 2)))
    with pytest.raises(ValueError, match="form"):
        intrinsic_reward(jnp.zeros(3), jnp.zeros((3, 2)), form="kl")


def _dynamics(skill_dim=2, hidden=16):
    # jitted, here and below: op by op, an initialisation or a reward computation compiles one
    # small XLA program per operation (~100-200 of them, seconds); these tests are about values
    dyn = SkillDynamics(input_dims=(2,), target_dims=(0, 1), skill_dim=skill_dim, hidden=hidden)
    return dyn, jax.jit(dyn.init)(jax.random.PRNGKey(0))


def _jit_rewards(dyn, prior, num_alt, **kw):
    """``skill_rewards`` with ``dyn``'s log-probabilities, one program of (state, obs, z, next_obs, key)."""

    def rewards(st, obs, z, nxt, key):
        lp = lambda o, s, n: dyn.log_prob(st, o, s, n)  # noqa: E731
        return skill_rewards(lp, obs, z, nxt, key, prior, num_alt, **kw)

    return jax.jit(rewards)


def test_alternatives_are_fresh_on_every_call():
    dyn, st = _dynamics()
    obs = jnp.ones((4, 3))
    z = jnp.zeros((4, 2))
    rewards = _jit_rewards(dyn, SkillPrior("continuous", 2), 5)
    r1, _ = rewards(st, obs, z, obs * 1.1, jax.random.PRNGKey(1))
    r2, _ = rewards(st, obs, z, obs * 1.1, jax.random.PRNGKey(2))
    assert not np.allclose(r1, r2)
    # and per transition: identical transitions get different alternative draws
    assert len(np.unique(np.round(np.asarray(r1), 6))) == 4


def test_rewards_use_inference_statistics():
    # the reward of a transition must not depend on the other transitions of its batch
    # (training-mode BN would make it depend on the batch statistics)
    dyn, st = _dynamics()
    rng = np.random.default_rng(0)
    obs = jnp.asarray(rng.normal(size=(8, 3)))
    nxt = obs + jnp.asarray(rng.normal(size=(8, 3)))
    z = jnp.asarray(rng.uniform(-1, 1, (8, 2)))
    log_prob = jax.jit(dyn.log_prob)
    full = log_prob(st, obs, z, nxt)
    half = log_prob(st, obs[:4] * 1.0, z[:4], nxt[:4])
    np.testing.assert_allclose(full[:4], half, rtol=1e-5)


def test_discrete_skills_use_the_exact_marginal():
    dyn, st = _dynamics(skill_dim=3)
    obs = jnp.ones((2, 3))
    nxt = obs + 0.5
    z = jax.nn.one_hot(jnp.array([0, 2]), 3)
    rewards = _jit_rewards(dyn, SkillPrior("discrete", 3), num_alt=100)
    r, _ = rewards(st, obs, z, nxt, jax.random.PRNGKey(0))
    lp = jax.jit(lambda o, s, n: dyn.log_prob(st, o, s, n))
    all_lq = jnp.stack([lp(obs, jnp.broadcast_to(jnp.eye(3)[i], (2, 3)), nxt) for i in range(3)], 1)
    expected = lp(obs, z, nxt) - jax.nn.logsumexp(all_lq, 1) + np.log(3)
    np.testing.assert_allclose(r, expected, rtol=1e-5)
    # deterministic: no sampling involved
    r2, _ = rewards(st, obs, z, nxt, jax.random.PRNGKey(9))
    np.testing.assert_allclose(r, r2)


def test_bfloat16_rewards_are_close_to_float32():
    # the opt-in bf16 path shares the parameters and stays within a small error of float32
    from dataclasses import replace

    dyn, st = _dynamics(hidden=64)
    fast = replace(dyn, compute_dtype="bfloat16")
    rng = np.random.default_rng(0)
    obs = jnp.asarray(rng.normal(size=(64, 3)))
    nxt = obs + jnp.asarray(rng.normal(size=(64, 3)))
    z = jnp.asarray(rng.uniform(-1, 1, (64, 2)))
    prior = SkillPrior("continuous", 2)
    key = jax.random.PRNGKey(3)
    r32, _ = _jit_rewards(dyn, prior, 50)(st, obs, z, nxt, key)
    r16, _ = _jit_rewards(fast, prior, 50)(st, obs, z, nxt, key)
    assert r16.dtype == jnp.float32
    err = float(jnp.max(jnp.abs(r16 - r32)))
    assert 0 < err < 0.05, err  # not identical (bf16 really used), but close


@pytest.mark.parametrize("skill_type", ["continuous", "discrete"])
@pytest.mark.parametrize("block_rows", [1, 7 * 5, 64, 10**6])
def test_blocked_alternatives_give_the_same_rewards(skill_type, block_rows):
    # blocking the alternatives' forward passes (for cache locality on CPUs) is exact, for any
    # block size, including blocks that do not divide the batch (13 transitions) and one block
    dyn, st = _dynamics(skill_dim=5, hidden=32)
    prior = SkillPrior(skill_type, 5)
    rng = np.random.default_rng(1)
    obs = jnp.asarray(rng.normal(size=(13, 3)))
    nxt = obs + jnp.asarray(rng.normal(size=(13, 3)))
    z = prior.sample(jax.random.PRNGKey(2), (13,))
    key = jax.random.PRNGKey(3)
    blocked = _jit_rewards(dyn, prior, 7, block_rows=block_rows)
    r0, i0 = _jit_rewards(dyn, prior, 7, block_rows=0)(st, obs, z, nxt, key)
    r1, i1 = blocked(st, obs, z, nxt, key)
    np.testing.assert_allclose(r1, r0, rtol=1e-5, atol=1e-6)
    np.testing.assert_allclose(i1["log_q_alt"], i0["log_q_alt"], rtol=1e-5)
    # and the alternatives really are per transition: a different key changes every reward
    r2, _ = blocked(st, obs, z, nxt, jax.random.PRNGKey(4))
    if skill_type == "continuous":
        assert np.all(np.asarray(r2) != np.asarray(r0))
