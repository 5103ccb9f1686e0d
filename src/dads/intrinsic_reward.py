"""The DADS intrinsic reward (spec section 2; paper eq. 6).

For a transition (s, z, s') and alternatives z_1..z_L ~ p(z):

- ``form="code"`` (released code, default):
  r = log(L+1) - log(1 + sum_j exp(clip(log q_j - log q, -50, 50)))
  i.e. log q(true) minus the log of the mean of q over the L+1 skills {z, z_1..z_L}.
- ``form="paper"`` (eq. 6): r = log q - log sum_j q_j + log L, over the L alternatives only.
  With the alternatives being *all* D discrete skills this is the exact marginal.

Both are computed with logsumexp and never overflow for finite inputs.
"""

from __future__ import annotations

from collections.abc import Callable

import jax
import jax.numpy as jnp

from dads.skills import SkillPrior

CLIP = 50.0


def intrinsic_reward(log_q_true: jax.Array, log_q_alt: jax.Array, form: str = "code") -> jax.Array:
    """Reward per transition from log q(s'|s,z) of shape (N,) and log q(s'|s,z_j) of shape (N, L)."""
    log_q_true = jnp.asarray(log_q_true)
    log_q_alt = jnp.asarray(log_q_alt)
    if log_q_alt.ndim != log_q_true.ndim + 1 or log_q_alt.shape[:-1] != log_q_true.shape:
        raise ValueError(
            f"log_q_alt must have shape {log_q_true.shape} + (L,), got {log_q_alt.shape}"
        )
    L = log_q_alt.shape[-1]
    diff = log_q_alt - log_q_true[..., None]
    if form == "code":
        diff = jnp.clip(diff, -CLIP, CLIP)
        zeros = jnp.zeros_like(log_q_true)[..., None]
        return jnp.log(L + 1.0) - jax.nn.logsumexp(jnp.concatenate([zeros, diff], -1), -1)
    if form == "paper":
        return jnp.log(float(L)) - jax.nn.logsumexp(diff, -1)
    raise ValueError(f"form must be 'code' or 'paper', got {form!r}")


LogProbFn = Callable[[jax.Array, jax.Array, jax.Array], jax.Array]

CPU_BLOCK_ROWS = 1024
"""Rows (transition x alternative pairs) per block of the alternatives' forward passes on a CPU.
Blocks keep a layer's activations in cache instead of streaming the whole (N * L, hidden) matrix
through memory: the same numbers, 1.2-1.4x faster on 2-core CPUs (docs/benchmarks.md, section 2)."""


def _default_block_rows() -> int:
    return CPU_BLOCK_ROWS if jax.default_backend() == "cpu" else 0


def alternatives_log_prob(
    log_prob: LogProbFn, obs: jax.Array, alt: jax.Array, next_obs: jax.Array, block_rows: int
) -> jax.Array:
    """log q(s'_i | s_i, z_ij) of shape (N, K) for alternatives ``alt`` of shape (N, K, dim z),
    in blocks of about ``block_rows`` pairs (whole transitions per block; 0: one block)."""
    n, k = alt.shape[:2]
    if block_rows <= 0 or block_rows >= n * k:
        rep = lambda x: jnp.repeat(x, k, axis=0)  # noqa: E731
        return log_prob(rep(obs), alt.reshape(n * k, -1), rep(next_obs)).reshape(n, k)

    def one(xs):  # one transition against its K alternatives; lax.map vmaps these in blocks
        o, a, nx = xs
        return log_prob(jnp.broadcast_to(o, (k, o.shape[-1])), a, jnp.broadcast_to(nx, (k, nx.shape[-1])))

    return jax.lax.map(one, (obs, alt, next_obs), batch_size=max(1, block_rows // k))


SharedLogProbFn = Callable[[jax.Array, jax.Array, jax.Array], jax.Array]
"""``shared_log_prob(obs (N, .), pool (M, dim z), next_obs (N, .)) -> (N, M)``: every transition
scored against one pool of skills (``SkillDynamics.log_prob_shared``)."""

ALT_SHARING = ("per-transition", "batch")


def skill_rewards(
    log_prob: LogProbFn,
    obs: jax.Array,
    skill: jax.Array,
    next_obs: jax.Array,
    key: jax.Array,
    prior: SkillPrior,
    num_alt: int,
    form: str = "code",
    block_rows: int | None = None,
    shared_log_prob: SharedLogProbFn | None = None,
) -> tuple[jax.Array, dict[str, jax.Array]]:
    """Rewards for a batch, with ``log_prob(obs, skill, next_obs)`` the current skill dynamics in
    inference mode. Continuous skills: L fresh alternatives per transition (a new draw on every
    call). Discrete skills: the exact marginal over all D skills (paper form). ``block_rows``:
    see ``alternatives_log_prob`` (None: ``CPU_BLOCK_ROWS`` on a CPU, one block elsewhere).

    ``shared_log_prob`` (state-free dynamics only; ``--alt-sharing batch``): one pool of L fresh
    prior draws for the whole batch, scored against every transition with L forward passes
    instead of N x L. Each transition's reward has the same distribution as with its own L draws
    (its alternatives are still L i.i.d. prior samples, independent of it); only transitions of
    one batch now share them. Discrete skills: the same exact marginal, computed this way."""
    n = obs.shape[0]
    log_q_true = log_prob(obs, skill, next_obs)
    if prior.discrete:
        form = "paper"
    if shared_log_prob is not None:
        pool = prior.all_skills() if prior.discrete else prior.sample(key, (num_alt,))
        log_q_alt = shared_log_prob(obs, pool, next_obs)
    else:
        if prior.discrete:
            alt = jnp.broadcast_to(prior.all_skills(), (n, prior.dim, prior.dim))
        else:
            alt = prior.sample(key, (n, num_alt))
        block = _default_block_rows() if block_rows is None else block_rows
        log_q_alt = alternatives_log_prob(log_prob, obs, alt, next_obs, block)
    reward = intrinsic_reward(log_q_true, log_q_alt, form)
    info = {
        "intrinsic_reward": jnp.mean(reward),
        "log_q_true": jnp.mean(log_q_true),
        "log_q_alt": jnp.mean(log_q_alt),
    }
    return reward, info
