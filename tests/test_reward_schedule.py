"""The two reward-computation paths of issue "Ant skills that navigate": shared alternatives for
state-free skill dynamics (``--alt-sharing batch``) and the released on-policy schedule (rewards
once per iteration over all its transitions)."""

import dataclasses

import jax
import jax.numpy as jnp
import numpy as np
import pytest

from dads.config import ConfigError, preset_config
from dads.envs import EnvSpec
from dads.intrinsic_reward import alternatives_log_prob, skill_rewards
from dads.runs import Models
from dads.skill_dynamics import SkillDynamics
from dads.skills import SkillPrior
from dads.trainer import make_phases, train


def _state_free_model(n=24, hidden=32, seed=0):
    """A trained-looking state-free q(dxy | z) (moving stats away from 0/1) and a batch for it."""
    dyn = SkillDynamics(input_dims=(), target_dims=(0, 1), skill_dim=2, hidden=hidden)
    st = jax.jit(dyn.init)(jax.random.PRNGKey(seed))  # jitted: op by op it compiles ~50 programs
    rng = np.random.default_rng(seed)
    stats = {"target_bn": {"mean": jnp.asarray([0.1, -0.2]), "var": jnp.asarray([0.5, 2.0])}}
    st = st.replace(batch_stats=stats)
    obs = jnp.asarray(rng.normal(size=(n, 3)), jnp.float32)
    z = jnp.asarray(rng.uniform(-1, 1, (n, 2)), jnp.float32)
    nxt = obs.at[:, :2].add(jnp.asarray(0.3 * z + 0.1 * rng.normal(size=(n, 2)), jnp.float32))
    return dyn, st, obs, z, nxt


def test_shared_log_probs_equal_the_per_row_network():
    dyn, st, obs, _, nxt = _state_free_model()
    pool = SkillPrior("continuous", 2).sample(jax.random.PRNGKey(5), (7,))
    shared = jax.jit(dyn.log_prob_shared)(st, obs, pool, nxt)
    lp = lambda o, s, x: dyn.log_prob(st, o, s, x)  # noqa: E731
    alt = jnp.broadcast_to(pool, (len(obs), 7, 2))
    per_row = jax.jit(lambda o, a, x: alternatives_log_prob(lp, o, a, x, 0))(obs, alt, nxt)
    assert shared.shape == (len(obs), 7)
    np.testing.assert_allclose(shared, per_row, rtol=1e-5, atol=1e-5)


def test_shared_log_probs_refuse_a_state_input():
    dyn = SkillDynamics(input_dims=(2,), target_dims=(0, 1), skill_dim=2, hidden=8)
    st = jax.jit(dyn.init)(jax.random.PRNGKey(0))
    with pytest.raises(ValueError, match="state-free"):
        dyn.log_prob_shared(st, jnp.zeros((3, 3)), jnp.zeros((4, 2)), jnp.zeros((3, 3)))


def test_shared_pool_is_one_draw_for_the_whole_batch():
    # every transition is scored against the same L skills: identical transitions get identical
    # rewards under sharing, but (almost surely) not with per-transition draws
    dyn, st, obs, z, nxt = _state_free_model(n=2)
    obs, z, nxt = (jnp.repeat(x[:1], 6, 0) for x in (obs, z, nxt))
    prior = SkillPrior("continuous", 2)
    lp = lambda o, s, x: dyn.log_prob(st, o, s, x)  # noqa: E731
    slp = lambda o, p, x: dyn.log_prob_shared(st, o, p, x)  # noqa: E731
    key = jax.random.PRNGKey(1)
    r_shared, _ = jax.jit(lambda k: skill_rewards(lp, obs, z, nxt, k, prior, 10, shared_log_prob=slp))(key)
    r_own, _ = jax.jit(lambda k: skill_rewards(lp, obs, z, nxt, k, prior, 10, block_rows=0))(key)
    assert np.ptp(np.asarray(r_shared)) < 1e-6
    assert np.ptp(np.asarray(r_own)) > 1e-3


def test_shared_and_per_transition_rewards_have_the_same_distribution():
    # for a fixed model and batch, each transition's reward over many draws of the alternatives:
    # same mean and variance with one shared pool as with per-transition draws
    dyn, st, obs, z, nxt = _state_free_model(n=16)
    prior = SkillPrior("continuous", 2)
    lp = lambda o, s, x: dyn.log_prob(st, o, s, x)  # noqa: E731
    slp = lambda o, p, x: dyn.log_prob_shared(st, o, p, x)  # noqa: E731
    L, draws = 5, 3000  # small L: large per-draw variance, so a wrong distribution shows
    keys = jax.random.split(jax.random.PRNGKey(0), 2 * draws)
    shared = jax.jit(jax.vmap(lambda k: skill_rewards(lp, obs, z, nxt, k, prior, L, shared_log_prob=slp)[0]))
    own = jax.jit(jax.vmap(lambda k: skill_rewards(lp, obs, z, nxt, k, prior, L, block_rows=0)[0]))
    a, b = np.asarray(shared(keys[:draws])), np.asarray(own(keys[draws:]))  # (draws, N)
    sd = np.sqrt((a.var(0) + b.var(0)) / draws)  # standard error of the difference of means
    assert np.all(b.std(0) > 1e-2)  # the draws really vary
    assert np.all(np.abs(a.mean(0) - b.mean(0)) < 5 * sd), (a.mean(0) - b.mean(0)) / sd
    # variance: ratio within Monte-Carlo error (relative sd of a variance ~ sqrt(2/draws) ~ 2.6%,
    # more for skewed rewards)
    np.testing.assert_allclose(a.var(0) / b.var(0), 1.0, atol=0.2)
    # and they are not the same thing: within a draw, sharing correlates the transitions
    corr = lambda x: np.corrcoef(x.T)[np.triu_indices(x.shape[1], 1)].mean()  # noqa: E731
    assert corr(a) > corr(b) + 0.1, (corr(a), corr(b))


def test_shared_discrete_marginal_is_exact():
    dyn = SkillDynamics(input_dims=(), target_dims=(0, 1), skill_dim=4, hidden=16)
    st = jax.jit(dyn.init)(jax.random.PRNGKey(0))
    prior = SkillPrior("discrete", 4)
    rng = np.random.default_rng(0)
    obs = jnp.asarray(rng.normal(size=(9, 3)), jnp.float32)
    nxt = obs + jnp.asarray(rng.normal(size=(9, 3)), jnp.float32)
    z = prior.sample(jax.random.PRNGKey(1), (9,))
    lp = lambda o, s, x: dyn.log_prob(st, o, s, x)  # noqa: E731
    slp = lambda o, p, x: dyn.log_prob_shared(st, o, p, x)  # noqa: E731
    r0, _ = jax.jit(lambda k: skill_rewards(lp, obs, z, nxt, k, prior, 100))(jax.random.PRNGKey(2))
    r1, _ = jax.jit(lambda k: skill_rewards(lp, obs, z, nxt, k, prior, 100, shared_log_prob=slp))(
        jax.random.PRNGKey(3))
    np.testing.assert_allclose(r1, r0, rtol=1e-5, atol=1e-6)


@pytest.mark.parametrize("flags", [{"xy_prior": False}, {"prior_state_input": True}])
def test_alt_sharing_batch_is_refused_with_a_state_input(flags):
    cfg = preset_config("point-mass", alt_sharing="batch", **flags)
    with pytest.raises(ConfigError, match="state-free") as e:
        cfg.validate()
    assert "\n" not in str(e.value)


def test_alt_sharing_batch_is_refused_when_the_xy_dims_are_seen():
    # a custom env whose x-y dims are not global coordinates: the network would see them
    cfg = preset_config("point-mass", alt_sharing="batch").validate()
    spec = EnvSpec("custom", 3, 2, (), (0, 1))
    with pytest.raises(ConfigError, match="state-free"):
        Models.build(cfg, spec)


def test_alt_sharing_value_is_checked():
    with pytest.raises(ConfigError, match="--alt-sharing"):
        preset_config("point-mass", alt_sharing="some").validate()


# ---- the on-policy schedule ------------------------------------------------------------------


class _RecordingSAC:
    """Wraps a SAC and records (obs, reward) of every update's minibatch, from inside jit."""

    def __init__(self, sac, log):
        self._sac, self._log = sac, log

    def __getattr__(self, name):
        return getattr(self._sac, name)

    def update(self, state, batch, key):
        jax.debug.callback(lambda o, r: self._log.append((np.asarray(o), np.asarray(r))),
                           batch.obs, batch.reward)  # fmt: skip
        return self._sac.update(state, batch, key)


def _count_reward_calls(monkeypatch):
    calls = []
    real = skill_rewards

    def counting(log_prob, obs, *args, **kwargs):
        jax.debug.callback(lambda o: calls.append(o.shape[0]), obs)
        return real(log_prob, obs, *args, **kwargs)

    monkeypatch.setattr("dads.methods.dads.skill_rewards", counting)
    return calls


@pytest.mark.parametrize("on_policy", [True, False])
def test_reward_computations_per_iteration(tmp_path, monkeypatch, on_policy):
    # on-policy: one reward computation per iteration, over all its transitions (the released
    # schedule); off-policy: one per SAC batch (rewards recomputed for every batch)
    calls = _count_reward_calls(monkeypatch)
    cfg = preset_config("point-mass", on_policy=on_policy, initial_collect_steps=0,
                        collect_steps=200, num_envs=4, agent_steps=5, total_env_steps=400,
                        run_dir=str(tmp_path / "r"), progress=False, eval_every=0)  # fmt: skip
    summary = train(cfg)
    assert summary["iterations"] == 2
    # evaluation computes rewards outside the trainer module: not counted here
    assert calls == ([200, 200] if on_policy else [cfg.batch_size] * 10)


def test_on_policy_minibatches_see_one_fixed_reward_per_transition():
    cfg = preset_config("point-mass", on_policy=True, agent_steps=12, batch_size=64).validate()
    spec = EnvSpec("point-mass", 3, 2, (0, 1), (0, 1))
    models = Models.build(cfg, spec)
    log: list = []
    models = dataclasses.replace(models, sac=_RecordingSAC(models.sac, log))
    phases = make_phases(models)
    state = models.init_fast(jax.random.PRNGKey(0))
    rng = np.random.default_rng(0)
    n = 50  # fewer transitions than minibatch rows: every transition recurs many times
    data = {"obs": rng.normal(size=(n, 3)), "skill": rng.uniform(-1, 1, (n, 2)),
            "action": rng.uniform(-1, 1, (n, 2)), "logp": np.zeros(n),
            "next_obs": rng.normal(size=(n, 3)), "terminated": np.zeros(n)}  # fmt: skip
    data = {k: jnp.asarray(v, jnp.float32) for k, v in data.items()}
    reward, _ = phases.rewards(state["dynamics"], data, jax.random.PRNGKey(1))
    idx = rng.integers(0, n, (cfg.agent_steps, cfg.batch_size))
    phases.agent_fixed(state["sac"], data, reward, idx, jax.random.PRNGKey(2))
    assert len(log) == cfg.agent_steps
    # each minibatch row carries the once-computed reward of its transition (theta identifies it)
    theta = np.asarray(data["obs"][:, 2])
    for obs, r in log:
        i = np.argmin(np.abs(obs[:, None, 0] - theta[None]), 1)
        np.testing.assert_array_equal(r, np.asarray(reward)[i])
    # the off-policy phase on the same transitions gives the same transition different rewards
    log.clear()
    batches = {k: v[idx] for k, v in data.items()}
    phases.agent(state["sac"], state["dynamics"], batches, jax.random.PRNGKey(3))
    seen: dict[int, set] = {}
    for obs, r in log:
        for o, x in zip(obs[:, 0], r, strict=True):
            seen.setdefault(int(np.argmin(np.abs(o - theta))), set()).add(float(x))
    assert max(len(v) for v in seen.values()) > 1
