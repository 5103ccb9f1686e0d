"""Soft actor-critic (spec section 3) as pure functions.

Tanh-Gaussian actor, twin critics with Polyak-averaged targets, learned temperature
(log alpha starts at 0) with target entropy -scale * dim(A), TD loss 0.5 * MSE summed over the twin
critics, Adam everywhere, no gradient clipping. ``discount`` in a batch is 0 only on true
terminations, so time-limit truncations bootstrap.
"""

from __future__ import annotations

from dataclasses import dataclass
from functools import partial
from typing import Any

import jax
import jax.numpy as jnp
import optax
from flax import struct

from dads.networks import Actor, TwinCritic, sample_tanh_gaussian


@struct.dataclass
class SACState:
    actor: Any
    critic: Any
    target_critic: Any
    log_alpha: jax.Array
    actor_opt: Any
    critic_opt: Any
    alpha_opt: Any


@struct.dataclass
class SACBatch:
    """A batch for the SAC update; ``obs``/``next_obs`` are what the policy sees (no global
    coordinates), ``action`` is in [-1, 1], ``discount`` is 0 at true terminations, else 1."""

    obs: jax.Array
    skill: jax.Array
    action: jax.Array
    reward: jax.Array
    next_obs: jax.Array
    discount: jax.Array


@dataclass(frozen=True)
class SAC:
    """Hyper-parameters and pure functions of SAC."""

    obs_dim: int
    skill_dim: int
    act_dim: int
    hidden: int = 256
    actor_lr: float = 3e-4
    critic_lr: float = 3e-4
    alpha_lr: float = 3e-4
    gamma: float = 0.99
    tau: float = 0.005
    reward_scale: float = 1.0
    target_entropy_scale: float = 0.5
    compute_dtype: str = "float32"
    """Matmul dtype of the hidden layers of actor and critics: 'float32', or 'bfloat16' (opt-in:
    bf16 inputs, float32 accumulation; parameters, optimiser state and losses stay float32)."""

    @property
    def _dtype(self) -> Any:
        return None if self.compute_dtype == "float32" else jnp.dtype(self.compute_dtype)

    @property
    def actor_net(self) -> Actor:
        return Actor(self.act_dim, self.hidden, self._dtype)

    @property
    def critic_net(self) -> TwinCritic:
        return TwinCritic(self.hidden, self._dtype)

    @property
    def target_entropy(self) -> float:
        return -self.target_entropy_scale * self.act_dim

    def init(self, key: jax.Array) -> SACState:
        k1, k2 = jax.random.split(key)
        obs, z = jnp.zeros((1, self.obs_dim)), jnp.zeros((1, self.skill_dim))
        a = jnp.zeros((1, self.act_dim))
        actor = self.actor_net.init(k1, obs, z)["params"]
        critic = self.critic_net.init(k2, obs, z, a)["params"]
        log_alpha = jnp.zeros(())
        return SACState(
            actor, critic, critic, log_alpha,
            optax.adam(self.actor_lr).init(actor),
            optax.adam(self.critic_lr).init(critic),
            optax.adam(self.alpha_lr).init(log_alpha),
        )  # fmt: skip

    def act(
        self, actor: Any, obs: jax.Array, skill: jax.Array, key: jax.Array, deterministic=False
    ) -> tuple[jax.Array, jax.Array]:
        """Action in [-1, 1] and its log-probability (stochastic, or the tanh of the mean)."""
        mean, log_std = self.actor_net.apply({"params": actor}, obs, skill)
        action, logp = sample_tanh_gaussian(key, mean, log_std)
        if deterministic:
            action = jnp.tanh(mean)
        return action, logp

    def update(
        self, state: SACState, batch: SACBatch, key: jax.Array
    ) -> tuple[SACState, dict[str, jax.Array]]:
        """One step of critic, actor and temperature updates, then the Polyak target update."""
        k_next, k_pi = jax.random.split(key)
        alpha = jnp.exp(state.log_alpha)

        next_a, next_logp = self.act(state.actor, batch.next_obs, batch.skill, k_next)
        q_next = self.critic_net.apply(
            {"params": state.target_critic}, batch.next_obs, batch.skill, next_a
        )
        v_next = jnp.min(q_next, 0) - alpha * next_logp
        target = self.reward_scale * batch.reward + self.gamma * batch.discount * v_next
        target = jax.lax.stop_gradient(target)

        def critic_loss_fn(params):
            q = self.critic_net.apply({"params": params}, batch.obs, batch.skill, batch.action)
            return jnp.sum(0.5 * jnp.mean((q - target[None]) ** 2, -1)), jnp.mean(q)

        (critic_loss, q_mean), g = jax.value_and_grad(critic_loss_fn, has_aux=True)(state.critic)
        upd, critic_opt = optax.adam(self.critic_lr).update(g, state.critic_opt)
        critic = optax.apply_updates(state.critic, upd)

        def actor_loss_fn(params):
            a, logp = self.act(params, batch.obs, batch.skill, k_pi)
            q = jnp.min(self.critic_net.apply({"params": critic}, batch.obs, batch.skill, a), 0)
            return jnp.mean(alpha * logp - q), logp

        (actor_loss, logp), g = jax.value_and_grad(actor_loss_fn, has_aux=True)(state.actor)
        upd, actor_opt = optax.adam(self.actor_lr).update(g, state.actor_opt)
        actor = optax.apply_updates(state.actor, upd)

        entropy_gap = jax.lax.stop_gradient(-logp - self.target_entropy)

        def alpha_loss_fn(log_alpha):
            return jnp.mean(log_alpha * entropy_gap)

        alpha_loss, g = jax.value_and_grad(alpha_loss_fn)(state.log_alpha)
        upd, alpha_opt = optax.adam(self.alpha_lr).update(g, state.alpha_opt)
        log_alpha = optax.apply_updates(state.log_alpha, upd)

        target_critic = optax.incremental_update(critic, state.target_critic, self.tau)
        new = SACState(actor, critic, target_critic, log_alpha, actor_opt, critic_opt, alpha_opt)
        info = {
            "critic_loss": critic_loss,
            "actor_loss": actor_loss,
            "alpha_loss": alpha_loss,
            "alpha": alpha,
            "entropy": -jnp.mean(logp),
            "q_mean": q_mean,
        }
        return new, info


def sac_for(cfg, spec) -> SAC:
    """The SAC a config asks for, on the policy's view of the observation."""
    return SAC(
        obs_dim=len(spec.local_dims),
        skill_dim=cfg.skill_dim,
        act_dim=spec.act_dim,
        hidden=cfg.hidden,
        actor_lr=cfg.actor_lr,
        critic_lr=cfg.critic_lr,
        alpha_lr=cfg.alpha_lr,
        gamma=cfg.gamma,
        tau=cfg.tau,
        reward_scale=cfg.reward_scale,
        target_entropy_scale=cfg.target_entropy_scale,
        compute_dtype=cfg.sac_dtype,
    )


@partial(jax.jit, static_argnames=("sac", "deterministic"))
def act(sac: SAC, actor: Any, obs: jax.Array, skill: jax.Array, key: jax.Array, deterministic: bool = False
        ) -> tuple[jax.Array, jax.Array]:  # fmt: skip
    """``sac.act`` jitted once per process and SAC configuration (SAC is a frozen, hashable
    dataclass): evaluation, planning and the baselines' policies share its compiled programs."""
    return sac.act(actor, obs, skill, key, deterministic)
