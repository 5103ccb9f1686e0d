import jax
import jax.numpy as jnp
import numpy as np
import pytest
from scipy.stats import multivariate_normal

from dads.config import preset_config
from dads.envs import EnvSpec
from dads.skill_dynamics import (
    BN_EPS,
    SkillDynamics,
    dynamics_for,
    importance_weights,
    mixture_log_prob,
)


def test_mixture_log_prob_matches_scipy():
    rng = np.random.default_rng(0)
    K, D = 4, 3
    x = rng.normal(size=D)
    logits = rng.normal(size=K)
    means = rng.normal(size=(K, D))
    std = rng.uniform(0.3, 2.0, (K, D))
    w = np.exp(logits) / np.exp(logits).sum()
    dens = sum(w[k] * multivariate_normal(means[k], np.diag(std[k] ** 2)).pdf(x) for k in range(K))
    got = mixture_log_prob(jnp.asarray(x), jnp.asarray(logits), jnp.asarray(means), jnp.asarray(std))
    np.testing.assert_allclose(got, np.log(dens), rtol=1e-5)


def _dyn(**kw):
    base = dict(input_dims=(2, 3), target_dims=(0, 1), skill_dim=2, hidden=32)
    base.update(kw)
    d = SkillDynamics(**base)
    return d, jax.jit(d.init)(jax.random.PRNGKey(0))  # jitted: op by op it compiles ~50 programs


def test_bn_training_uses_batch_stats_and_moves_moving_stats():
    dyn, st = _dyn()
    rng = np.random.default_rng(0)
    obs = jnp.asarray(rng.normal(3.0, 2.0, (64, 4)))
    nxt = obs + jnp.asarray(rng.normal(1.0, 0.5, (64, 4)))
    z = jnp.asarray(rng.uniform(-1, 1, (64, 2)))
    new, _ = jax.jit(dyn.update)(st, obs, z, nxt, jnp.ones(64))
    delta = np.asarray(nxt - obs)[:, :2]
    # TF momentum semantics: moving = 0.99 * moving + 0.01 * batch
    np.testing.assert_allclose(new.batch_stats["target_bn"]["mean"], 0.01 * delta.mean(0), rtol=1e-4)
    np.testing.assert_allclose(
        new.batch_stats["target_bn"]["var"], 0.99 + 0.01 * delta.var(0), rtol=1e-4
    )
    np.testing.assert_allclose(
        new.batch_stats["input_bn"]["mean"], 0.01 * np.asarray(obs)[:, 2:].mean(0), rtol=1e-4
    )
    # inference uses the moving statistics: log q changes with them, not with the batch
    log_prob = jax.jit(dyn.log_prob)
    lq_a = log_prob(new, obs[:5], z[:5], nxt[:5])
    lq_b = log_prob(new, obs[:1], z[:1], nxt[:1])
    np.testing.assert_allclose(lq_a[:1], lq_b, rtol=1e-5)


def test_predict_undoes_the_normalisation():
    dyn, st = _dyn()
    mean, var = jnp.array([0.5, -2.0]), jnp.array([4.0, 0.25])
    stats = {**st.batch_stats, "target_bn": {"mean": mean, "var": var}}
    # zero every weight of the means head: the mixture mean is its bias
    params = jax.tree_util.tree_map(lambda x: x, st.params)
    bias = jnp.arange(4 * 2, dtype=jnp.float32).reshape(4, 2) / 10.0
    params["means_head"] = {"kernel": jnp.zeros_like(params["means_head"]["kernel"]),
                            "bias": bias.reshape(-1)}  # fmt: skip
    params["logits_head"] = {"kernel": jnp.zeros_like(params["logits_head"]["kernel"]),
                             "bias": jnp.zeros(4)}  # fmt: skip
    st = st.replace(params=params, batch_stats=stats)
    obs = jnp.array([[1.0, 2.0, 0.3, 0.4]])
    pred = dyn.predict(st, obs, jnp.zeros((1, 2)))
    mixture_mean = bias.mean(0)  # equal gating weights
    expected = obs[0, :2] + mixture_mean * jnp.sqrt(var + BN_EPS) + mean
    np.testing.assert_allclose(pred[0], expected, rtol=1e-5)


def _ant_spec():
    return EnvSpec("ant", 29, 8, (0, 1), (0, 1))


def test_faithful_xy_prior_has_no_state_input():
    cfg = preset_config("ant-xy-offpolicy")
    dyn = dynamics_for(cfg, _ant_spec())
    assert dyn.input_dims == () and dyn.target_dims == (0, 1)
    st = jax.jit(dyn.init)(jax.random.PRNGKey(0))
    assert "input_bn" not in st.params  # no BN on a missing input
    rng = np.random.default_rng(0)
    obs = jnp.asarray(rng.normal(size=(5, 29)))
    nxt = obs + 0.1
    z = jnp.asarray(rng.uniform(-1, 1, (5, 2)))
    other = obs.at[:, 2:].set(jnp.asarray(rng.normal(size=(5, 27))) * 100)
    nxt_other = nxt.at[:, 2:].set(0.0)
    log_prob = jax.jit(dyn.log_prob)
    np.testing.assert_allclose(log_prob(st, obs, z, nxt), log_prob(st, other, z, nxt_other), rtol=1e-6)
    # the first layer sees only the skill
    assert st.params["trunk"]["Dense_0"]["kernel"].shape[0] == 2


def test_xy_target_with_state_input_option_and_full_observation_mode():
    spec = _ant_spec()
    opt = dynamics_for(preset_config("ant-xy-offpolicy", prior_state_input=True), spec)
    assert opt.target_dims == (0, 1) and opt.input_dims == tuple(range(2, 29))
    full = dynamics_for(preset_config("ant-xy-offpolicy", xy_prior=False), spec)
    assert full.target_dims == tuple(range(29)) and full.input_dims == tuple(range(2, 29))


def test_learned_variance_is_clipped():
    dyn, st = _dyn(learn_variance=True)
    net = dyn.net
    s_in, z = jnp.zeros((3, 2)), jnp.zeros((3, 2))
    params = jax.tree_util.tree_map(lambda x: x, st.params)
    params["std_head"]["bias"] = jnp.full_like(params["std_head"]["bias"], -50.0)
    _, _, std = net.apply({"params": params, "batch_stats": st.batch_stats}, s_in, z, False,
                          method=net.mixture)  # fmt: skip
    np.testing.assert_allclose(std, 0.3)
    params["std_head"]["bias"] = jnp.full_like(params["std_head"]["bias"], 50.0)
    _, _, std = net.apply({"params": params, "batch_stats": st.batch_stats}, s_in, z, False,
                          method=net.mixture)  # fmt: skip
    np.testing.assert_allclose(std, 10.0)


def test_importance_weights_are_clipped():
    now = jnp.array([0.0, 10.0, -10.0, np.log(2.0), 1e6])
    old = jnp.zeros(5)
    w = importance_weights(now, old, eps=10.0)
    np.testing.assert_allclose(w, [1.0, 10.0, 0.1, 2.0, 10.0], rtol=1e-6)


def test_weighted_loss_and_learning():
    # delta depends on z: the NLL must fall, and zero weights must leave params untouched
    dyn, st = _dyn(input_dims=(), target_dims=(0, 1))
    rng = np.random.default_rng(0)
    z = jnp.asarray(rng.uniform(-1, 1, (256, 2)))
    obs = jnp.asarray(rng.normal(size=(256, 4)))
    nxt = obs.at[:, :2].add(3 * z)
    update = jax.jit(dyn.update)
    frozen, _ = update(st, obs, z, nxt, jnp.zeros(256))
    jax.tree_util.tree_map(np.testing.assert_array_equal, frozen.params, st.params)
    first = None
    for _ in range(300):
        st, info = update(st, obs, z, nxt, jnp.ones(256))
        first = float(info["dynamics_nll"]) if first is None else first
    # perfect predictions in unit-variance normalised space give NLL = log(2 pi) = 1.84
    assert float(info["dynamics_nll"]) < first - 0.8
    assert float(info["dynamics_nll"]) < np.log(2 * np.pi) + 0.1


@pytest.mark.parametrize("bad", ["x", "1,,2", "-1"])
def test_parse_dims_rejects(bad):
    from dads.config import ConfigError, parse_dims

    with pytest.raises(ConfigError):
        parse_dims(bad, "xy_dims")
