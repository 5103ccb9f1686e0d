"""The PETS-style probabilistic ensemble of the model-based baselines (issue 11, part 1): its NLL
against a hand computation, and on a toy linear system with known noise it learns the mean and
the noise level; trajectory sampling draws from the member each particle names."""

from dataclasses import replace

import jax
import jax.numpy as jnp
import numpy as np
import pytest

from dads.methods.ensemble import BOUND_PENALTY, Ensemble, action_returns

SIGMA = 0.05
A = np.array([[0.0, 0.3, -0.2], [0.0, -0.1, 0.2], [0.0, 0.2, 0.1]])  # column 0 (global) unused
B = np.array([[0.5, 0.0], [0.0, 0.4], [0.2, -0.3]])


def _data(n, seed=0):
    rng = np.random.default_rng(seed)
    obs = rng.uniform(-1, 1, (n, 3)).astype(np.float32)
    act = rng.uniform(-1, 1, (n, 2)).astype(np.float32)
    mean = obs + obs @ A.T + act @ B.T
    return obs, act, (mean + SIGMA * rng.standard_normal((n, 3))).astype(np.float32), mean


def _init(ens, seed):
    # jitted, here and below: op by op, an initialisation or a rollout compiles one small XLA
    # program per operation (~50-150 of them, seconds); these tests are about values
    return jax.jit(ens.init)(jax.random.PRNGKey(seed))


def test_paper_configuration():
    ens = Ensemble(obs_dim=29, act_dim=8, input_dims=tuple(range(2, 29)))
    assert (ens.members, ens.hidden) == (3, 400)  # paper appendix: ensemble of 3, 2 x 400
    state = jax.eval_shape(ens.init, jax.random.PRNGKey(0))  # shapes only
    leaves = jax.tree_util.tree_leaves(state.params)
    assert all(leaf.shape[0] == 3 for leaf in leaves)  # one set of weights per member
    assert any(leaf.shape == (3, 27 + 8, 400) for leaf in leaves)  # local state + action in


def test_nll_matches_a_hand_computation():
    ens = Ensemble(obs_dim=3, act_dim=2, input_dims=(1, 2), members=2, hidden=8)
    state = _init(ens, 1)
    obs, act, nxt, _ = _data(16)
    b = lambda x: jnp.broadcast_to(x, (2, *x.shape))  # noqa: E731
    args = (state.params, state.log_std_min, state.log_std_max, state.norm, b(obs), b(act), b(nxt))
    got = jax.jit(ens.nll)(*args)
    mean, std = jax.jit(ens.distribution)(state, obs, act)  # identity normaliser: delta units
    y = nxt - obs
    want = np.mean(0.5 * ((y - (np.asarray(mean) - obs)) / np.asarray(std)) ** 2 + np.log(std)
                   + 0.5 * np.log(2 * np.pi)) + BOUND_PENALTY * 3 * (0.5 - (-10.0))  # fmt: skip
    assert float(got) == pytest.approx(want, rel=1e-4)


def test_learns_a_linear_system_and_its_noise():
    ens = Ensemble(obs_dim=3, act_dim=2, input_dims=(1, 2), members=3, hidden=64, lr=3e-3)
    state = _init(ens, 0)
    obs, act, nxt, _ = _data(4000)
    state = jax.jit(ens.fit_normaliser)(state, jnp.asarray(obs), jnp.asarray(act), jnp.asarray(nxt))
    rng = np.random.default_rng(0)
    idx = rng.integers(0, len(obs), (1500, 3, 256))  # a bootstrap batch per member per step
    update = jax.jit(ens.update)
    first = None
    for i in idx:
        state, info = update(state, obs[i], act[i], nxt[i])
        first = first if first is not None else float(info["model_nll"])
    assert float(info["model_nll"]) < first - 1.0
    t_obs, t_act, _, t_mean = _data(500, seed=1)
    mean, std = jax.jit(ens.distribution)(state, jnp.asarray(t_obs), jnp.asarray(t_act))
    err = np.abs(np.asarray(mean) - t_mean[None])
    # every member has the mean, well inside the noise (ignoring the action would be off by ~0.25)
    assert err.mean() < 0.3 * SIGMA, err.mean()
    assert 0.7 * SIGMA < float(np.median(std)) < 1.3 * SIGMA, np.median(std)  # and the noise level
    # the global dim is not an input: moving it moves the prediction by exactly as much
    shifted = t_obs.copy()
    shifted[:, 0] += 5.0
    m2, _ = jax.jit(ens.distribution)(state, jnp.asarray(shifted), jnp.asarray(t_act))
    np.testing.assert_allclose(np.asarray(m2)[..., 0] - np.asarray(mean)[..., 0], 5.0, atol=1e-4)
    np.testing.assert_allclose(np.asarray(m2)[..., 1:], np.asarray(mean)[..., 1:], atol=1e-5)


def test_trajectory_sampling_draws_from_each_rows_member():
    ens = Ensemble(obs_dim=3, act_dim=2, input_dims=(1, 2), members=3, hidden=16)
    state = _init(ens, 2)
    obs = jnp.zeros((3000, 3)) + 0.3
    act = jnp.zeros((3000, 2)) - 0.2
    member = jnp.arange(3000) % 3
    means, stds = jax.jit(ens.distribution)(state, obs[:1], act[:1])  # (members, 1, 3)
    np.testing.assert_allclose(jax.jit(ens.mean_next)(state, obs, act, member)[:3], means[:, 0], rtol=1e-6)
    draws = np.asarray(jax.jit(ens.sample_next)(state, obs, act, member, jax.random.PRNGKey(3)))
    for k in range(3):
        d = draws[k::3]
        np.testing.assert_allclose(d.mean(0), means[k, 0], atol=4 * float(stds[k].max()) / np.sqrt(1000))
        np.testing.assert_allclose(d.std(0), stds[k, 0], rtol=0.1)
    assert np.abs(np.asarray(means[0] - means[1])).max() > 1e-3  # members differ (own initialisation)


def test_action_mppi_on_the_ensemble_improves_on_its_initial_sample():
    from dads.methods.ensemble import action_returns
    from dads.planning import MPPIConfig, mppi_refine

    # a member that moves x-y by 0.2 a per step, nearly noiseless: hand-set parameters are not
    # needed, a fit on 2,000 transitions of s' = s + 0.2 a is enough
    ens = Ensemble(obs_dim=2, act_dim=2, input_dims=(), members=3, hidden=32, lr=3e-3)
    state = _init(ens, 0)
    rng = np.random.default_rng(0)
    obs = rng.uniform(-3, 3, (2000, 2)).astype(np.float32)
    act = rng.uniform(-1, 1, (2000, 2)).astype(np.float32)
    nxt = obs + 0.2 * act + 0.01 * rng.standard_normal((2000, 2)).astype(np.float32)
    state = jax.jit(ens.fit_normaliser)(state, obs, act, nxt)
    update = jax.jit(ens.update)
    for i in rng.integers(0, 2000, (600, 3, 128)):
        state, _ = update(state, obs[i], act[i], nxt[i])
    goal = jnp.array([2.0, -1.0])
    reward = lambda s: -jnp.linalg.norm(s - goal, axis=-1)  # noqa: E731
    cfg = MPPIConfig(candidates=64, refinements=8, sigma=0.5)
    obs0 = jnp.zeros(2)
    score = lambda plans, k: action_returns(ens, state, plans, obs0, reward, k)  # noqa: E731
    mean0 = jnp.zeros((10, 2))  # H = 10 actions
    mean, info = jax.jit(lambda k: mppi_refine(k, mean0, score, cfg))(jax.random.PRNGKey(1))
    score_one = jax.jit(lambda plan: score(plan[None], jax.random.PRNGKey(2))[0])
    before, after = float(score_one(mean0)), float(score_one(mean))
    assert after > before + 3.0, (before, after)  # standing still: -22.4; heading to the goal: ~-13
    direction = np.asarray(mean[:3].mean(0))
    assert direction @ np.array([2.0, -1.0]) / np.linalg.norm(direction) / np.sqrt(5) > 0.9  # towards g


def _all_members_returns(ens, state, plans, obs0, reward, key):
    """The reference: every member on every candidate, candidate k keeping member k mod M's draw
    (``sample_next``) with step t's noise normal(split(key, H)[t], (K, D))."""
    k = plans.shape[0]
    member = jnp.arange(k) % ens.members
    obs = jnp.broadcast_to(obs0, (k,) + obs0.shape)
    total = jnp.zeros(k)
    for t, kk in enumerate(jax.random.split(key, plans.shape[1])):
        obs = ens.sample_next(state, obs, plans[:, t], member, kk)
        total = total + reward(obs)
    return total


@pytest.mark.parametrize("candidates", [64, 7, 1])
def test_action_returns_run_each_member_on_its_own_candidates_only(candidates):
    ens = Ensemble(obs_dim=5, act_dim=2, input_dims=(2, 3, 4), members=3, hidden=16)
    state = _init(ens, 4)
    rng = np.random.default_rng(4)
    obs, act = rng.normal(size=(200, 5)).astype(np.float32), rng.uniform(-1, 1, (200, 2)).astype(np.float32)
    nxt = obs + 0.1 * rng.normal(size=(200, 5)).astype(np.float32)
    state = jax.jit(ens.fit_normaliser)(state, obs, act, nxt)
    plans = jnp.asarray(rng.uniform(-1, 1, (candidates, 6, 2)), jnp.float32)
    obs0 = jnp.asarray(obs[0])
    reward = lambda s: -jnp.linalg.norm(s[..., :2] - jnp.array([1.0, -2.0]), axis=-1)  # noqa: E731
    reference = jax.jit(lambda p, k: _all_members_returns(ens, state, p, obs0, reward, k))
    want = np.asarray(reference(plans, jax.random.PRNGKey(5)))
    returns = jax.jit(lambda e, p, k: action_returns(e, state, p, obs0, reward, k), static_argnums=0)
    got = np.asarray(returns(ens, plans, jax.random.PRNGKey(5)))
    assert got.shape == (candidates,)
    np.testing.assert_allclose(got, want, rtol=1e-5, atol=1e-5)  # the same draws, member by member
    other = np.asarray(returns(ens, plans, jax.random.PRNGKey(6)))
    assert np.abs(other - want).max() > 1e-3  # the noise matters: the comparison above can fail
    # bf16 rollouts (opt-in): close to the float32 returns, not equal to them
    bf16 = replace(ens, plan_dtype="bfloat16")
    approx = np.asarray(returns(bf16, plans, jax.random.PRNGKey(5)))
    np.testing.assert_allclose(approx, want, rtol=0.05, atol=0.05)
    assert np.abs(approx - want).max() > 0


def test_bf16_planning_keeps_float32_parameters_and_training():
    ens = Ensemble(obs_dim=3, act_dim=2, input_dims=(1, 2), members=3, hidden=8, plan_dtype="bfloat16")
    state = _init(ens, 0)
    assert all(leaf.dtype == jnp.float32 for leaf in jax.tree_util.tree_leaves(state.params))
    obs, act, nxt, _ = _data(16)
    f32 = replace(ens, plan_dtype="float32")
    b = lambda x: jnp.broadcast_to(x, (3, *x.shape))  # noqa: E731
    args = (state.params, state.log_std_min, state.log_std_max, state.norm, b(obs), b(act), b(nxt))
    # the loss (training) ignores plan_dtype
    assert float(jax.jit(ens.nll)(*args)) == float(jax.jit(f32.nll)(*args))
