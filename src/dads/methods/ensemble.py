"""A probabilistic ensemble p(s' | s, a) in the style of PETS (Chua et al. 2018), the model of the
paper's model-based RL baselines (appendix: an ensemble of 3, two hidden layers of 400).

- each member is an MLP (ReLU, ``hidden`` x 2) on the normalised input [s_local, a] that outputs
  a diagonal Gaussian over the normalised state delta (s' - s); ``s_local`` is the state without
  its global coordinates (the dynamics do not depend on where the agent is), the delta covers
  every dimension, global ones included, so a rollout moves the agent;
- the log-std is bounded softly between learned limits, as PETS does:
  ``log_std = max - softplus(max - raw)``, then ``min + softplus(log_std - min)``, with the
  limits initialised at -10 and 0.5 and a 0.01 * (sum max - sum min) penalty in the loss;
- trained by Adam on the Gaussian negative log-likelihood of the normalised delta (each member on
  its own bootstrap batch); the normaliser (mean and std of inputs and targets) is fitted on the
  data once per ``fit_normaliser`` call and kept in the state;
- trajectory sampling: ``sample_next(state, obs, action, member, key)`` draws s' from one member
  (TS-infinity: a particle keeps its member for the whole rollout; TS-1: a fresh member each
  step). ``mean_next`` is a member's mean prediction.
- the planner's rollouts (``action_returns``) run each member on its own candidates only
  (``sample_own``): a third of the arithmetic of evaluating every member on every candidate and
  keeping one, the same draws; ``plan_dtype`` (opt-in ``bfloat16``) sets their matmul dtype.
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import Any

import flax.linen as nn
import jax
import jax.numpy as jnp
import optax
from flax import struct

from dads.networks import MLP

LOG_STD_MIN_INIT, LOG_STD_MAX_INIT = -10.0, 0.5
BOUND_PENALTY = 0.01


class EnsembleNet(nn.Module):
    """``members`` independent MLPs, vmapped: input (members, B, in) -> mean, raw log-std
    (members, B, out) each."""

    members: int
    hidden: int
    out_dim: int
    dtype: Any = None
    """Matmul dtype of the hidden layers (None: float32; the output heads stay float32)."""

    @nn.compact
    def __call__(self, x: jax.Array) -> tuple[jax.Array, jax.Array]:
        member = nn.vmap(_Member, variable_axes={"params": 0}, split_rngs={"params": True},
                         in_axes=0, out_axes=0, axis_size=self.members)  # fmt: skip
        return member(self.hidden, self.out_dim, self.dtype)(x)


class _Member(nn.Module):
    hidden: int
    out_dim: int
    dtype: Any = None

    @nn.compact
    def __call__(self, x: jax.Array) -> tuple[jax.Array, jax.Array]:
        h = MLP((self.hidden, self.hidden), self.dtype)(x)
        return nn.Dense(self.out_dim)(h), nn.Dense(self.out_dim)(h)


@struct.dataclass
class Normaliser:
    in_mean: jax.Array
    in_std: jax.Array
    out_mean: jax.Array
    out_std: jax.Array


@struct.dataclass
class EnsembleState:
    params: dict
    log_std_min: jax.Array
    log_std_max: jax.Array
    opt_state: optax.OptState
    norm: Normaliser


@dataclass(frozen=True)
class Ensemble:
    """Pure functions of the ensemble; ``input_dims`` index the state fed to the network."""

    obs_dim: int
    act_dim: int
    input_dims: tuple[int, ...]
    members: int = 3
    hidden: int = 400
    lr: float = 1e-3
    plan_dtype: str = "float32"
    """Matmul dtype of the planner's rollouts (``sample_own``): 'float32' (exact) or 'bfloat16'
    (opt-in: bf16 inputs, float32 accumulation; parameters, training and the NLL stay float32)."""

    @property
    def net(self) -> EnsembleNet:
        return EnsembleNet(self.members, self.hidden, self.obs_dim)

    @property
    def optimizer(self) -> optax.GradientTransformation:
        return optax.adam(self.lr)

    def init(self, key: jax.Array) -> EnsembleState:
        n_in = len(self.input_dims) + self.act_dim
        params = self.net.init(key, jnp.zeros((self.members, 1, n_in)))["params"]
        lo = jnp.full((self.obs_dim,), LOG_STD_MIN_INIT)
        hi = jnp.full((self.obs_dim,), LOG_STD_MAX_INIT)
        norm = Normaliser(jnp.zeros(n_in), jnp.ones(n_in), jnp.zeros(self.obs_dim), jnp.ones(self.obs_dim))
        return EnsembleState(params, lo, hi, self.optimizer.init((params, lo, hi)), norm)

    def fit_normaliser(self, state: EnsembleState, obs, action, next_obs) -> EnsembleState:
        """Mean and std (floored at 1e-6) of the inputs and of the deltas of a data set."""
        x = self._inputs(obs, action)
        d = next_obs - obs
        floor = lambda s: jnp.maximum(s, 1e-6)  # noqa: E731
        norm = Normaliser(x.mean(0), floor(x.std(0)), d.mean(0), floor(d.std(0)))
        return state.replace(norm=norm)

    def _inputs(self, obs, action):
        return jnp.concatenate([obs[..., jnp.asarray(self.input_dims, int)], action], -1)

    def _forward(self, params, lo, hi, x, dtype: Any = None):
        """Normalised-delta mean and bounded log-std for normalised inputs x (members, B, in);
        ``dtype``: the hidden layers' matmul dtype (None: float32)."""
        net = self.net if dtype is None else EnsembleNet(self.members, self.hidden, self.obs_dim, dtype)
        mean, raw = net.apply({"params": params}, x)
        log_std = hi - jax.nn.softplus(hi - raw)
        return mean, lo + jax.nn.softplus(log_std - lo)

    def nll(self, params, lo, hi, norm: Normaliser, obs, action, next_obs) -> jax.Array:
        """Mean Gaussian NLL per dimension of the normalised delta, for member-major batches
        (members, B, ...), plus the log-std bound penalty."""
        x = (self._inputs(obs, action) - norm.in_mean) / norm.in_std
        y = (next_obs - obs - norm.out_mean) / norm.out_std
        mean, log_std = self._forward(params, lo, hi, x)
        nll = 0.5 * ((y - mean) / jnp.exp(log_std)) ** 2 + log_std + 0.5 * jnp.log(2 * jnp.pi)
        return jnp.mean(nll) + BOUND_PENALTY * (jnp.sum(hi) - jnp.sum(lo))

    def update(self, state: EnsembleState, obs, action, next_obs) -> tuple[EnsembleState, dict]:
        """One Adam step; every argument has a leading members axis (one bootstrap batch each)."""

        def loss_fn(p):
            params, lo, hi = p
            return self.nll(params, lo, hi, state.norm, obs, action, next_obs)

        p = (state.params, state.log_std_min, state.log_std_max)
        loss, grads = jax.value_and_grad(loss_fn)(p)
        updates, opt_state = self.optimizer.update(grads, state.opt_state, p)
        params, lo, hi = optax.apply_updates(p, updates)
        new = state.replace(params=params, log_std_min=lo, log_std_max=hi, opt_state=opt_state)
        return new, {"model_nll": loss}

    def distribution(self, state: EnsembleState, obs, action) -> tuple[jax.Array, jax.Array]:
        """Every member's mean and std of s' (members, B, obs_dim) in environment units."""
        n = state.norm
        x = (self._inputs(obs, action) - n.in_mean) / n.in_std
        x = jnp.broadcast_to(x, (self.members, *x.shape[-2:])) if x.ndim == 2 else x
        mean, log_std = self._forward(state.params, state.log_std_min, state.log_std_max, x)
        return obs + n.out_mean + n.out_std * mean, n.out_std * jnp.exp(log_std)

    def mean_next(self, state: EnsembleState, obs, action, member) -> jax.Array:
        """Each row's mean s' under its own member (``member`` (B,) ints)."""
        mean, _ = self.distribution(state, obs, action)
        return jnp.take_along_axis(mean, member[None, :, None], 0)[0]

    def sample_next(self, state: EnsembleState, obs, action, member, key) -> jax.Array:
        """Each row's s' drawn from its own member's Gaussian (trajectory sampling)."""
        mean, std = self.distribution(state, obs, action)
        pick = lambda a: jnp.take_along_axis(a, member[None, :, None], 0)[0]  # noqa: E731
        return pick(mean) + pick(std) * jax.random.normal(key, obs.shape)

    def sample_own(self, state: EnsembleState, obs, action, noise) -> jax.Array:
        """Member-major rows (members, J, ...): row [m, j]'s s' from member m alone, its mean plus
        its std times ``noise`` (standard normal, (members, J, obs_dim)); matmuls in
        ``plan_dtype``. The draw ``sample_next`` makes for a row of member m, at a third of the
        arithmetic (no member runs on another's rows)."""
        n = state.norm
        x = (self._inputs(obs, action) - n.in_mean) / n.in_std
        dtype = None if self.plan_dtype == "float32" else jnp.dtype(self.plan_dtype)
        mean, log_std = self._forward(state.params, state.log_std_min, state.log_std_max, x, dtype)
        return obs + n.out_mean + n.out_std * (mean + jnp.exp(log_std) * noise)


def ensemble_for(cfg, spec) -> Ensemble:
    """The ensemble a config asks for (MBRL: ``ensemble_size`` members of ``hidden`` x 2, Adam at
    ``dynamics_lr``), on the state without its global coordinates plus the action."""
    return Ensemble(spec.obs_dim, spec.act_dim, tuple(spec.local_dims), cfg.method.ensemble_size, cfg.hidden,
                    cfg.dynamics_lr, cfg.method.plan_dtype)  # fmt: skip


def action_returns(ens: Ensemble, state: EnsembleState, plans: jax.Array, obs0: jax.Array, reward,
                   key: jax.Array) -> jax.Array:  # fmt: skip
    """Return of each action sequence (K, H, A) from obs0 under trajectory sampling (TS-infinity:
    candidate k keeps member k mod members and samples s' from it at every step); ``reward`` maps
    states (..., obs_dim) to (...). Scores candidates for ``planning.mppi_refine``.

    The candidates are grouped by member (K padded to a multiple of the members with copies of
    candidate 0, whose returns are dropped) so that each member runs on its own candidates only
    (``Ensemble.sample_own``); step t's noise is ``normal(split(key, H)[t], (K, obs_dim))``, all H
    drawn before the rollout: the returns of evaluating every member on every candidate and
    keeping candidate k's (``sample_next``), at a third of the matmuls."""
    k, horizon = plans.shape[:2]
    m = ens.members
    j = -(-k // m)

    def group(x):  # (K, ...) -> (M, J, ...): row [m, j] is candidate j * M + m, a row of member m
        x = jnp.concatenate([x, jnp.repeat(x[:1], j * m - k, 0)], 0)
        return jnp.swapaxes(x.reshape(j, m, *x.shape[1:]), 0, 1)

    keys = jax.random.split(key, horizon)
    noise = jax.vmap(lambda kk: group(jax.random.normal(kk, (k, obs0.shape[-1]))))(keys)  # (H, M, J, D)
    actions = jnp.moveaxis(group(plans), 2, 0)  # (H, M, J, A)
    start = jnp.broadcast_to(obs0, (m, j) + obs0.shape)

    def step(obs, xs):
        a, e = xs
        nxt = ens.sample_own(state, obs, a, e)
        return nxt, reward(nxt)

    _, rewards = jax.lax.scan(step, start, (actions, noise))
    return jnp.swapaxes(jnp.sum(rewards, 0), 0, 1).reshape(-1)[:k]
