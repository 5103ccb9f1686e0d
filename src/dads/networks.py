"""Small Flax modules: the MLP trunk, the tanh-Gaussian actor and the twin critic."""

from __future__ import annotations

from collections.abc import Sequence
from functools import partial
from typing import Any

import flax.linen as nn
import jax
import jax.numpy as jnp

LOG_STD_MIN, LOG_STD_MAX = -20.0, 2.0


_F32_ACCUMULATE = partial(jax.lax.dot_general, preferred_element_type=jnp.float32)


def dense(features: int, dtype: Any = None) -> nn.Dense:
    """nn.Dense; with a low-precision ``dtype`` its matmul accumulates (and returns) float32,
    the fast path of AMX/bf16 units (bf16 in, bf16 out runs slower than float32 on XLA:CPU)."""
    if dtype is None:
        return nn.Dense(features)
    return nn.Dense(features, dtype=dtype, dot_general=_F32_ACCUMULATE)


class MLP(nn.Module):
    """ReLU layers of the given widths (no activation after the last hidden layer is added)."""

    widths: Sequence[int]
    dtype: Any = None
    """Computation dtype of the matmuls (None: float32); parameters stay float32."""

    @nn.compact
    def __call__(self, x: jax.Array) -> jax.Array:
        for w in self.widths:
            x = nn.relu(dense(w, self.dtype)(x))
        return x


class Actor(nn.Module):
    """pi(a | s, z): diagonal Gaussian over pre-tanh actions, state-dependent log-std in [-20, 2]."""

    act_dim: int
    hidden: int
    dtype: Any = None
    """Matmul dtype of the hidden layers (None: float32); the output heads stay float32."""

    @nn.compact
    def __call__(self, obs: jax.Array, skill: jax.Array) -> tuple[jax.Array, jax.Array]:
        h = MLP((self.hidden, self.hidden), self.dtype)(jnp.concatenate([obs, skill], -1))
        mean = nn.Dense(self.act_dim)(h)
        log_std = jnp.clip(nn.Dense(self.act_dim)(h), LOG_STD_MIN, LOG_STD_MAX)
        return mean, log_std


class TwinCritic(nn.Module):
    """Q1(s, z, a), Q2(s, z, a) on concat(s, z, a); returns shape (2, batch)."""

    hidden: int
    dtype: Any = None
    """Matmul dtype of the hidden layers (None: float32); the output heads stay float32."""

    @nn.compact
    def __call__(self, obs: jax.Array, skill: jax.Array, action: jax.Array) -> jax.Array:
        x = jnp.concatenate([obs, skill, action], -1)
        qs = [nn.Dense(1)(MLP((self.hidden, self.hidden), self.dtype)(x))[..., 0] for _ in range(2)]
        return jnp.stack(qs)


def tanh_gaussian_log_prob(u: jax.Array, mean: jax.Array, log_std: jax.Array) -> jax.Array:
    """log pi(tanh(u)) for pre-tanh sample u, summed over the action dims.

    Uses log(1 - tanh(u)^2) = 2 (log 2 - u - softplus(-2u)), exact and stable for any u.
    """
    gauss = -0.5 * ((u - mean) / jnp.exp(log_std)) ** 2 - log_std - 0.5 * jnp.log(2 * jnp.pi)
    log_det = 2.0 * (jnp.log(2.0) - u - jax.nn.softplus(-2.0 * u))
    return jnp.sum(gauss - log_det, -1)


def sample_tanh_gaussian(
    key: jax.Array, mean: jax.Array, log_std: jax.Array
) -> tuple[jax.Array, jax.Array]:
    """A reparameterised action in (-1, 1)^A and its log-probability."""
    u = mean + jnp.exp(log_std) * jax.random.normal(key, mean.shape)
    return jnp.tanh(u), tanh_gaussian_log_prob(u, mean, log_std)


def tanh_gaussian_log_prob_of_action(
    action: jax.Array, mean: jax.Array, log_std: jax.Array
) -> jax.Array:
    """log pi(a) of a stored action a in (-1, 1) (for importance weights)."""
    a = jnp.clip(action, -1.0 + 1e-6, 1.0 - 1e-6)
    return tanh_gaussian_log_prob(jnp.arctanh(a), mean, log_std)
