"""Skill dynamics q(delta s | s, z) (spec section 1): a mixture of Gaussian experts over the
batch-normalised state delta.

- input: BatchNorm(s without global coordinates) concatenated with z (no BN on z), two ReLU layers;
- output: gating logits and expert means as linear heads; identity covariance in the normalised
  delta space (or a learned std clipped to [0.3, 10]);
- target: delta s of the *dynamics observation* (x-y only under the x-y prior, else the whole
  state), batch-normalised without scale or shift: batch statistics while training, moving
  statistics (momentum 0.99, eps 1e-3) for rewards and predictions;
- faithful x-y prior: the input dims are the x-y dims minus the global ones, i.e. none, so the
  model is q(delta xy | z).
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import Any

import flax.linen as nn
import jax
import jax.numpy as jnp
import optax
from flax import struct

from dads.networks import MLP, dense

BN_MOMENTUM, BN_EPS = 0.99, 1e-3
STD_MIN, STD_MAX = 0.3, 10.0


def mixture_log_prob(
    x: jax.Array, logits: jax.Array, means: jax.Array, std: jax.Array
) -> jax.Array:
    """log sum_k softmax(logits)_k N(x; means_k, diag(std_k^2)).

    Shapes: x (..., D), logits (..., K), means and std (..., K, D). Returns (...).
    """
    z = (x[..., None, :] - means) / std
    comp = -0.5 * jnp.sum(z**2, -1) - jnp.sum(jnp.log(std), -1) - 0.5 * x.shape[-1] * jnp.log(
        2 * jnp.pi
    )
    return jax.nn.logsumexp(jax.nn.log_softmax(logits, -1) + comp, -1)


class SkillDynamicsNet(nn.Module):
    """The network: mixture parameters from (BN(s), z); the target normaliser lives here too."""

    out_dim: int
    hidden: int
    num_experts: int = 4
    use_state: bool = True
    learn_variance: bool = False
    dtype: Any = None
    """Computation dtype of the dense layers (None: float32; jnp.bfloat16 for fast rewards)."""

    def setup(self):
        if self.use_state:
            self.input_bn = nn.BatchNorm(momentum=BN_MOMENTUM, epsilon=BN_EPS)
        self.target_bn = nn.BatchNorm(
            momentum=BN_MOMENTUM, epsilon=BN_EPS, use_bias=False, use_scale=False
        )
        self.trunk = MLP((self.hidden, self.hidden), dtype=self.dtype)
        self.logits_head = dense(self.num_experts, self.dtype)
        self.means_head = dense(self.num_experts * self.out_dim, self.dtype)
        if self.learn_variance:
            self.std_head = dense(self.num_experts * self.out_dim, self.dtype)

    def mixture(self, s_in: jax.Array, z: jax.Array, train: bool):
        """Gating logits (..., K), means (..., K, D) and std (..., K, D), normalised space."""
        x = jnp.concatenate([self.input_bn(s_in, use_running_average=not train), z], -1) if (
            self.use_state
        ) else z
        h = self.trunk(x)
        shape = h.shape[:-1] + (self.num_experts, self.out_dim)
        f32 = lambda y: y.astype(jnp.float32)  # noqa: E731 - the mixture itself is float32
        means = f32(self.means_head(h)).reshape(shape)
        if self.learn_variance:
            std = jnp.clip(jax.nn.softplus(f32(self.std_head(h))).reshape(shape), STD_MIN, STD_MAX)
        else:
            std = jnp.ones(shape)
        return f32(self.logits_head(h)), means, std

    def __call__(self, s_in: jax.Array, z: jax.Array, delta: jax.Array, train: bool) -> jax.Array:
        """log q(delta | s, z) in the normalised delta space."""
        delta_n = self.target_bn(delta, use_running_average=not train)
        return mixture_log_prob(delta_n, *self.mixture(s_in, z, train))

    def log_prob_cross(self, delta: jax.Array, z: jax.Array) -> jax.Array:
        """State-free networks only: log q(delta_i | z_j) for every delta (N, D) and every skill
        z (M, dim z), shape (N, M), from M forward passes (not N x M); inference mode."""
        delta_n = self.target_bn(delta, use_running_average=True)
        logits, means, std = self.mixture(jnp.zeros((z.shape[0], 0)), z, train=False)
        return mixture_log_prob(delta_n[:, None, :], logits[None], means[None], std[None])

    def predict_delta(self, s_in: jax.Array, z: jax.Array) -> jax.Array:
        """Deterministic prediction of delta: mixture mean, un-normalised with moving stats."""
        logits, means, _ = self.mixture(s_in, z, train=False)
        mean_n = jnp.sum(jax.nn.softmax(logits, -1)[..., None] * means, -2)
        stats = self.target_bn.variables["batch_stats"]
        return mean_n * jnp.sqrt(stats["var"] + BN_EPS) + stats["mean"]


@struct.dataclass
class DynamicsState:
    """Everything that changes while training the skill dynamics."""

    params: Any
    batch_stats: Any
    opt_state: Any


@dataclass(frozen=True)
class SkillDynamics:
    """Pure functions around SkillDynamicsNet. ``input_dims`` index the observation fed to the
    network (empty for the faithful x-y prior), ``target_dims`` the observation it predicts."""

    input_dims: tuple[int, ...]
    target_dims: tuple[int, ...]
    skill_dim: int
    hidden: int
    num_experts: int = 4
    learn_variance: bool = False
    lr: float = 3e-4
    compute_dtype: str = "float32"
    """'float32', or 'bfloat16' for bf16 matmuls (opt-in, for the reward's forward passes)."""

    @property
    def net(self) -> SkillDynamicsNet:
        return SkillDynamicsNet(
            out_dim=len(self.target_dims),
            hidden=self.hidden,
            num_experts=self.num_experts,
            use_state=len(self.input_dims) > 0,
            learn_variance=self.learn_variance,
            dtype=None if self.compute_dtype == "float32" else jnp.dtype(self.compute_dtype),
        )

    @property
    def optimizer(self) -> optax.GradientTransformation:
        return optax.adam(self.lr)

    def split(self, obs: jax.Array, next_obs: jax.Array) -> tuple[jax.Array, jax.Array]:
        """(network input, target delta) from observations."""
        idx_in, idx_t = jnp.asarray(self.input_dims, int), jnp.asarray(self.target_dims, int)
        return obs[..., idx_in], next_obs[..., idx_t] - obs[..., idx_t]

    def init(self, key: jax.Array) -> DynamicsState:
        s_in = jnp.zeros((2, len(self.input_dims)))
        z = jnp.zeros((2, self.skill_dim))
        delta = jnp.zeros((2, len(self.target_dims)))
        variables = self.net.init(key, s_in, z, delta, train=False)
        params = variables["params"]
        return DynamicsState(params, variables["batch_stats"], self.optimizer.init(params))

    def log_prob(
        self, state: DynamicsState, obs: jax.Array, skill: jax.Array, next_obs: jax.Array
    ) -> jax.Array:
        """log q(s' | s, z) with moving statistics (inference mode: for rewards)."""
        s_in, delta = self.split(obs, next_obs)
        variables = {"params": state.params, "batch_stats": state.batch_stats}
        return self.net.apply(variables, s_in, skill, delta, train=False)

    @property
    def state_free(self) -> bool:
        """True when the network takes no state input (the faithful x-y prior, q(dxy | z))."""
        return len(self.input_dims) == 0

    def log_prob_shared(
        self, state: DynamicsState, obs: jax.Array, skills: jax.Array, next_obs: jax.Array
    ) -> jax.Array:
        """log q(s'_i | s_i, z_j) of shape (N, M) for N transitions and one pool of M skills shared
        by all of them (moving statistics). State-free dynamics only: then the network runs once
        per pool member and the result equals ``log_prob`` on every (transition, skill) pair."""
        if not self.state_free:
            raise ValueError("log_prob_shared needs state-free skill dynamics (no state input)")
        _, delta = self.split(obs, next_obs)
        variables = {"params": state.params, "batch_stats": state.batch_stats}
        return self.net.apply(variables, delta, skills, method=SkillDynamicsNet.log_prob_cross)

    def predict(self, state: DynamicsState, obs: jax.Array, skill: jax.Array) -> jax.Array:
        """Predicted next value of the target dims: s[target] + predicted delta."""
        s_in, _ = self.split(obs, obs)
        variables = {"params": state.params, "batch_stats": state.batch_stats}
        delta = self.net.apply(variables, s_in, skill, method=SkillDynamicsNet.predict_delta)
        return obs[..., jnp.asarray(self.target_dims, int)] + delta

    def update(
        self,
        state: DynamicsState,
        obs: jax.Array,
        skill: jax.Array,
        next_obs: jax.Array,
        weights: jax.Array,
    ) -> tuple[DynamicsState, dict[str, jax.Array]]:
        """One Adam step on -mean(w * log q) with batch statistics (training mode)."""
        s_in, delta = self.split(obs, next_obs)

        def loss_fn(params):
            logq, mutated = self.net.apply(
                {"params": params, "batch_stats": state.batch_stats},
                s_in, skill, delta, train=True, mutable=["batch_stats"],
            )  # fmt: skip
            return -jnp.mean(weights * logq), (mutated["batch_stats"], logq)

        (loss, (stats, logq)), grads = jax.value_and_grad(loss_fn, has_aux=True)(state.params)
        updates, opt_state = self.optimizer.update(grads, state.opt_state, state.params)
        params = optax.apply_updates(state.params, updates)
        info = {"dynamics_loss": loss, "dynamics_nll": -jnp.mean(logq)}
        return DynamicsState(params, stats, opt_state), info


def dynamics_for(cfg, spec) -> SkillDynamics:
    """The skill dynamics a config asks for (faithful x-y prior, x-y + state, or full obs); its
    network fields are the DADS run's own (``cfg.method``, ``dads.methods.configs.DADSConfig``)."""
    local = spec.local_dims
    if cfg.xy_prior:
        target = spec.xy_dims
        inputs = local if cfg.method.prior_state_input else tuple(d for d in target if d in local)
    else:
        target = tuple(range(spec.obs_dim))
        inputs = local
    return SkillDynamics(
        input_dims=tuple(inputs),
        target_dims=tuple(target),
        skill_dim=cfg.skill_dim,
        hidden=cfg.hidden,
        num_experts=cfg.method.num_experts,
        learn_variance=cfg.method.learn_variance,
        lr=cfg.dynamics_lr,
    )


def importance_weights(logp_now: jax.Array, logp_old: jax.Array, eps: float) -> jax.Array:
    """w = clip(pi_now / pi_old, 1/eps, eps), computed in log space so it never overflows."""
    log_eps = jnp.log(eps)
    return jnp.exp(jnp.clip(logp_now - logp_old, -log_eps, log_eps))
