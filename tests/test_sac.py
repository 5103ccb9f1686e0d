import gymnasium as gym
import jax
import jax.numpy as jnp
import numpy as np
import pytest
from cli_helpers import refused

from dads.networks import Actor, tanh_gaussian_log_prob, tanh_gaussian_log_prob_of_action
from dads.sac import SAC, SACBatch


def test_tanh_gaussian_log_prob_matches_change_of_variables():
    mean, log_std = jnp.array([0.3, -1.0]), jnp.array([-0.5, 0.2])
    u = jnp.array([0.7, -2.5])
    a = np.tanh(np.asarray(u))
    std = np.exp(np.asarray(log_std))
    gauss = -0.5 * ((np.asarray(u) - np.asarray(mean)) / std) ** 2 - np.log(std * np.sqrt(2 * np.pi))
    expected = np.sum(gauss - np.log(1 - a**2))
    np.testing.assert_allclose(tanh_gaussian_log_prob(u, mean, log_std), expected, rtol=1e-5)


def test_tanh_gaussian_density_integrates_to_one():
    # numeric check: the 1-D density exp(log pi(a)) over a in (-1, 1) integrates to 1
    a = np.linspace(-1 + 1e-7, 1 - 1e-7, 400001)
    for mean, log_std in [(0.0, 0.0), (1.5, -1.0), (-0.5, 0.7)]:
        lp = tanh_gaussian_log_prob_of_action(jnp.asarray(a)[:, None], jnp.full((1, 1), mean),
                                              jnp.full((1, 1), log_std))  # fmt: skip
        assert abs(np.trapezoid(np.exp(np.asarray(lp, np.float64)), a) - 1.0) < 2e-3


def test_tanh_log_prob_stable_for_saturated_actions():
    lp = tanh_gaussian_log_prob(jnp.array([30.0, -30.0]), jnp.zeros(2), jnp.zeros(2))
    assert np.isfinite(lp)


def test_actor_log_std_clipped():
    actor = Actor(act_dim=2, hidden=8)
    params = actor.init(jax.random.PRNGKey(0), jnp.zeros((1, 3)), jnp.zeros((1, 2)))
    _, log_std = actor.apply(params, jnp.full((1, 3), 1e6), jnp.zeros((1, 2)))
    assert np.all(log_std >= -20) and np.all(log_std <= 2)


def test_target_entropy_and_initial_alpha():
    sac = SAC(obs_dim=3, skill_dim=2, act_dim=8)
    assert sac.target_entropy == -4.0
    assert float(jax.jit(sac.init)(jax.random.PRNGKey(0)).log_alpha) == 0.0


@pytest.mark.parametrize("alpha_lr", [0.0, 1e-2])
def test_alpha_lr_zero_keeps_alpha_fixed_at_one(alpha_lr):
    sac = SAC(obs_dim=2, skill_dim=1, act_dim=1, hidden=8, alpha_lr=alpha_lr)
    st, update = jax.jit(sac.init)(jax.random.PRNGKey(0)), jax.jit(sac.update)
    rng = np.random.default_rng(0)
    shapes = [(16, 2), (16, 1), (16, 1), 16, (16, 2)]  # obs, skill, action, reward, next obs
    for i in range(5):
        b = SACBatch(*(jnp.asarray(rng.normal(size=s), jnp.float32) for s in shapes), jnp.ones(16))
        st, _ = update(st, b, jax.random.PRNGKey(i))
    assert (float(st.log_alpha) == 0.0) == (alpha_lr == 0.0)  # learned otherwise (the entropy is off target)


def test_alpha_lr_zero_is_accepted_and_a_negative_rate_refused(capsys):
    from dads.config import preset_config

    assert preset_config("point-mass", alpha_lr=0.0).validate().alpha_lr == 0.0
    assert refused(capsys, "--alpha-lr must be >= 0", "train", "--alpha-lr=-1", "--run-dir", "/nonexistent/x")


def test_truncation_bootstraps_and_termination_cuts():
    sac = SAC(obs_dim=2, skill_dim=1, act_dim=1, hidden=8, gamma=0.9, tau=1.0)
    st = jax.jit(sac.init)(jax.random.PRNGKey(0))  # jitted: op by op, ~100 small programs compile
    b = dict(obs=jnp.zeros((4, 2)), skill=jnp.zeros((4, 1)), action=jnp.zeros((4, 1)),
             reward=jnp.ones(4), next_obs=jnp.ones((4, 2)))  # fmt: skip
    # with discount 0 the TD target is exactly the reward, whatever the critics say
    update = jax.jit(sac.update)
    _, info_term = update(st, SACBatch(**b, discount=jnp.zeros(4)), jax.random.PRNGKey(1))
    _, info_boot = update(st, SACBatch(**b, discount=jnp.ones(4)), jax.random.PRNGKey(1))
    q = jax.jit(sac.critic_net.apply)({"params": st.critic}, b["obs"], b["skill"], b["action"])
    expected = np.sum(0.5 * np.mean((np.asarray(q) - 1.0) ** 2, -1))
    np.testing.assert_allclose(info_term["critic_loss"], expected, rtol=1e-5)
    assert not np.isclose(info_boot["critic_loss"], info_term["critic_loss"])


def test_bfloat16_sac_shares_parameters_and_stays_close():
    # the opt-in bf16 matmuls use the same float32 parameters (checkpoints are interchangeable),
    # give values close to float32 but not identical (bf16 really used), and keep the state float32
    f32 = SAC(obs_dim=5, skill_dim=2, act_dim=3, hidden=64)
    bf16 = SAC(obs_dim=5, skill_dim=2, act_dim=3, hidden=64, compute_dtype="bfloat16")
    st = jax.jit(f32.init)(jax.random.PRNGKey(0))
    assert jax.tree_util.tree_structure(st) == jax.tree_util.tree_structure(
        jax.eval_shape(bf16.init, jax.random.PRNGKey(0)))
    rng = np.random.default_rng(0)
    obs, z = jnp.asarray(rng.normal(size=(256, 5))), jnp.asarray(rng.uniform(-1, 1, (256, 2)))
    a = jnp.asarray(rng.uniform(-1, 1, (256, 3)))
    q32, q16 = (jax.jit(s.critic_net.apply)({"params": st.critic}, obs, z, a) for s in (f32, bf16))
    assert q16.dtype == jnp.float32
    assert 0 < float(jnp.max(jnp.abs(q16 - q32))) < 0.02
    (m32, _), (m16, _) = (jax.jit(s.actor_net.apply)({"params": st.actor}, obs, z) for s in (f32, bf16))
    assert 0 < float(jnp.max(jnp.abs(m16 - m32))) < 0.02
    batch = SACBatch(obs, z, a, jnp.ones(256), obs + 0.1, jnp.ones(256))
    (n32, i32), (n16, i16) = (jax.jit(s.update)(st, batch, jax.random.PRNGKey(1)) for s in (f32, bf16))
    assert all(x.dtype == jnp.float32 for x in jax.tree_util.tree_leaves(n16.critic))
    np.testing.assert_allclose(i16["critic_loss"], i32["critic_loss"], rtol=0.02)


@pytest.mark.slow
def test_sac_learns_pendulum():
    """SAC alone on Pendulum-v1: published SAC reaches about -150 to -200; an untrained policy
    scores about -1200. 64-wide networks: at 9,000 steps they scored -146 to -161 on seeds 0-3 in
    float32 and in bf16 (128 wide: -156, ~1.8x the time). The opt-in bf16 matmuls are tested here
    for what they compute (``test_bfloat16_sac_shares_parameters_and_stays_close``); what they do
    to learning is `make bench`'s (bench/bf16_effect.py, guarded at 0.8 of float32 by
    bench/check.py), not the suite's: a second Pendulum run cost ~50 s of the suite's time
    (``pendulum_returns("bfloat16")`` runs it by hand)."""
    returns = pendulum_returns("float32")
    assert np.mean(returns) > -250, returns


def pendulum_returns(dtype: str) -> list[float]:
    """The returns of 5 deterministic Pendulum-v1 episodes after 9,000 steps of SAC (1,000 random,
    one update per step) with 64-wide networks computing in ``dtype``."""
    env = gym.make("Pendulum-v1")
    sac = SAC(obs_dim=3, skill_dim=1, act_dim=1, hidden=64, gamma=0.99, reward_scale=1.0,
              target_entropy_scale=1.0, actor_lr=1e-3, critic_lr=1e-3, alpha_lr=1e-3,
              compute_dtype=dtype)  # fmt: skip
    key = jax.random.PRNGKey(0)
    st = jax.jit(sac.init)(key)

    @jax.jit
    def update(st, rows, k):  # one row per transition: obs (3), action, reward, next_obs (3), discount
        batch = SACBatch(rows[:, 0:3], jnp.zeros((rows.shape[0], 1)), rows[:, 3:4], rows[:, 4],
                         rows[:, 5:8], rows[:, 8])  # fmt: skip
        return sac.update(st, batch, k)

    act = jax.jit(sac.act, static_argnames="deterministic")
    N = 9000
    buf = np.zeros((N, 9), np.float32)
    z = jnp.zeros((1, 1))
    rng = np.random.default_rng(0)
    obs, _ = env.reset(seed=0)
    for t in range(N):
        key, k = jax.random.split(key)
        if t < 1000:
            a = rng.uniform(-1, 1, 1)
        else:
            a = np.asarray(act(st.actor, obs[None], z, k)[0])[0]
        nxt, r, term, trunc, _ = env.step(2.0 * a)
        buf[t] = np.concatenate([obs, a, [r], nxt, [1.0 - term]])
        obs = nxt if not (term or trunc) else env.reset()[0]
        if t >= 1000:
            st, _ = update(st, buf[rng.integers(0, t + 1, 256)], k)
    returns = []
    for ep in range(5):
        obs, _ = env.reset(seed=100 + ep)
        total, done = 0.0, False
        while not done:
            a = np.asarray(act(st.actor, obs[None], z, key, deterministic=True)[0])[0]
            obs, r, term, trunc, _ = env.step(2.0 * a)
            total += r
            done = term or trunc
        returns.append(total)
    return returns
