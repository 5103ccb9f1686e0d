"""Zero-shot planning in skill space (spec section 6; paper "Planning using Skill Dynamics").

A plan is H_P skills, each held for H_Z steps (horizon H = H_P * H_Z). MPPI keeps a Gaussian
N(mu_i, Sigma) per slot with a FIXED Sigma = sigma * I; each of R refinements samples K candidate
plans, clips them to the prior box [-1, 1], optionally smooths them
(z_i <- beta z_{i-1} + (1 - beta) z_i), rolls every candidate out with the skill dynamics'
deterministic prediction (all K at once), scores r_k = sum of the task reward over the predicted
states and sets mu_i = sum_k softmax(gamma r)_k z_k,i. The first slot's mean is executed for H_Z
real steps with the learned policy, then the plan shifts (receding horizon) and a fresh random
mean starts the new last slot. Discrete skills use the enumeration planner.
"""

from __future__ import annotations

from collections.abc import Callable
from dataclasses import dataclass

import jax
import jax.numpy as jnp

from dads.errors import ConfigError

PredictFn = Callable[[jax.Array, jax.Array], jax.Array]
"""predict(obs (K, obs_dim), skill (K, D)) -> next obs (K, obs_dim): one deterministic step."""
RewardFn = Callable[[jax.Array], jax.Array]
"""reward(obs (..., obs_dim)) -> (...): the task reward of (predicted) states."""


@dataclass(frozen=True)
class MPPIConfig:
    """Planner hyper-parameters (paper defaults in DENSE and SPARSE)."""

    horizon_slots: int = 1
    """H_P: skills in a plan."""
    skill_steps: int = 10
    """H_Z: environment steps each planned skill is held."""
    candidates: int = 50
    """K: candidate plans sampled per refinement."""
    refinements: int = 10
    """R: refinement steps per decision."""
    temperature: float = 10.0
    """gamma: softmax temperature on the candidates' returns."""
    sigma: float = 1.5
    """Fixed sampling covariance Sigma = sigma * I (std sqrt(sigma))."""
    smoothing: float = 0.0
    """beta: plan smoothing z_i <- beta z_{i-1} + (1 - beta) z_i (0: none)."""

    def validate(self) -> MPPIConfig:
        for name in ("horizon_slots", "skill_steps", "candidates", "refinements"):
            if getattr(self, name) < 1:
                raise ConfigError(f"planner {name} must be >= 1, got {getattr(self, name)}")
        if self.sigma <= 0 or self.temperature < 0 or not 0 <= self.smoothing < 1:
            raise ConfigError("planner needs sigma > 0, temperature >= 0 and 0 <= smoothing < 1")
        return self


DENSE = MPPIConfig(horizon_slots=1, skill_steps=10, candidates=50, refinements=10)
SPARSE = MPPIConfig(horizon_slots=4, skill_steps=25, candidates=200, refinements=10, smoothing=0.9)


def smooth(plans: jax.Array, beta: float) -> jax.Array:
    """z_0 kept; z_i <- beta * z_{i-1} (already smoothed) + (1 - beta) * z_i. plans (..., H_P, D)."""
    if beta == 0.0:
        return plans

    def step(prev, z):
        new = beta * prev + (1.0 - beta) * z
        return new, new

    slots = jnp.moveaxis(plans, -2, 0)
    _, rest = jax.lax.scan(step, slots[0], slots[1:])
    return jnp.moveaxis(jnp.concatenate([slots[:1], rest], 0), 0, -2)


def plan_returns(plans: jax.Array, obs0: jax.Array, predict: PredictFn, reward: RewardFn,
                 skill_steps: int, state_free: bool = False) -> jax.Array:  # fmt: skip
    """Sum of rewards of predicted states for each plan. plans (K, H_P, D), obs0 (obs_dim,).

    ``state_free``: the prediction's step does not depend on the state (the faithful x-y prior,
    q(delta | z)), so a held skill moves by the same delta every step: one network call per slot
    instead of one per step, the same predicted states."""
    k, slots = plans.shape[:2]
    start = jnp.broadcast_to(obs0, (k,) + obs0.shape)
    if state_free:
        steps = jnp.arange(1, skill_steps + 1, dtype=obs0.dtype)[:, None, None]  # (H_Z, 1, 1)

        def slot(obs, z):
            delta = predict(obs, z) - obs  # (K, obs_dim), the same at every step of the slot
            states = obs[None] + steps * delta[None]  # (H_Z, K, obs_dim)
            return states[-1], jnp.sum(reward(states), 0)

        _, rewards = jax.lax.scan(slot, start, jnp.moveaxis(plans, 1, 0))
        return jnp.sum(rewards, 0)
    seq = jnp.repeat(jnp.moveaxis(plans, 1, 0), skill_steps, axis=0)  # (H, K, D)

    def step(obs, z):
        nxt = predict(obs, z)
        return nxt, reward(nxt)

    _, rewards = jax.lax.scan(step, start, seq)
    return jnp.sum(rewards, 0)


ScoreFn = Callable[[jax.Array, jax.Array], jax.Array]
"""score(plans (K, H, D), key) -> (K,) returns: how a planner rolls its candidates out."""


def mppi_refine(key: jax.Array, mean: jax.Array, score: ScoreFn,
                cfg: MPPIConfig) -> tuple[jax.Array, dict[str, jax.Array]]:  # fmt: skip
    """The MPPI refinement shared by the skill planner (``mppi``) and action planners: R times,
    K candidates around ``mean`` (H, D) with the fixed covariance, clipped to [-1, 1], smoothed,
    scored, and the mean set to their softmax(temperature * return)-weighted average."""

    def refine(mu, k):
        noise = jax.random.normal(k, (cfg.candidates,) + mu.shape)
        plans = smooth(jnp.clip(mu + jnp.sqrt(cfg.sigma) * noise, -1.0, 1.0), cfg.smoothing)
        r = score(plans, jax.random.fold_in(k, 1))
        w = jax.nn.softmax(cfg.temperature * r)
        return jnp.einsum("k,khd->hd", w, plans), jnp.max(r)

    mean, best = jax.lax.scan(refine, mean, jax.random.split(key, cfg.refinements))
    return mean, {"best_return": best[-1]}


def mppi(key: jax.Array, mean: jax.Array, obs0: jax.Array, predict: PredictFn, reward: RewardFn,
         cfg: MPPIConfig, state_free: bool = False) -> tuple[jax.Array, dict[str, jax.Array]]:  # fmt: skip
    """R refinements of the plan mean (H_P, D) from state obs0; returns (mean, info).
    ``state_free`` as in ``plan_returns``."""

    def score(plans, _):
        return plan_returns(plans, obs0, predict, reward, cfg.skill_steps, state_free)

    return mppi_refine(key, mean, score, cfg)


def enumerate_plan(skills: jax.Array, obs0: jax.Array, predict: PredictFn, reward: RewardFn,
                   cfg: MPPIConfig, state_free: bool = False) -> jax.Array:  # fmt: skip
    """Discrete skills: greedy over slots, each slot the skill (of all D) whose H_Z-step predicted
    rollout from the current predicted state scores best. Returns (H_P, D) one-hot plan."""

    def slot(obs, _):
        plans = skills[:, None, :]
        r = plan_returns(plans, obs, predict, reward, cfg.skill_steps, state_free)
        best = skills[jnp.argmax(r)]

        def hold(o, _):
            return predict(o[None], best[None])[0], None

        obs, _ = jax.lax.scan(hold, obs, None, length=cfg.skill_steps)
        return obs, best

    _, plan = jax.lax.scan(slot, obs0, None, length=cfg.horizon_slots)
    return plan


def shift_plan(mean: jax.Array, key: jax.Array) -> jax.Array:
    """Receding horizon: drop the executed first slot, start a random (Uniform(-1,1)) last one."""
    return jnp.concatenate([mean[1:], jax.random.uniform(key, mean[:1].shape, minval=-1, maxval=1)])
