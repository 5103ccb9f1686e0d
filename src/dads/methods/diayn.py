"""DIAYN (Eysenbach et al. 2018) with our conventions: a skill discriminator q(z | s') whose reward
log q(z | s') - log p(z) replaces the DADS reward in the same trainer loop.

- input: the same selection as the skill dynamics: the x-y coordinates of s' under the x-y prior
  (global coordinates included: where the agent is, is what the discriminator reads), else the
  whole state s' without its global coordinates; two ReLU layers, no BatchNorm;
- continuous skills (Uniform(-1, 1)^D): a diagonal Gaussian over atanh(z) with learned std
  clipped to [0.3, 10], squashed by tanh into (-1, 1), as in the released code; so
  log q(z | s') = log N(atanh z; mu, sigma) - sum log(1 - z^2), and log p(z) = -D log 2;
- discrete skills (one-hot of D): a categorical over the D skills, log p(z) = -log D;
- trained (before the agent in each iteration, like the skill dynamics) by Adam on
  -mean(w * log q(z | s')), w the importance weights when the run uses them;
- opt-in ``--discriminator-input delta`` (not in the DIAYN paper): it reads s' - s in those dims,
  the step's displacement, instead of s';
- opt-in ``--discriminator-noise SIGMA`` (not in the DIAYN paper): trained on x + SIGMA * eps,
  eps ~ N(0, I), x its input, so skills that end closer together than SIGMA cannot be told
  apart and the reward grows with how far they separate; eps is drawn from the run's seed folded
  with the discriminator's step count (its Adam count), so a resumed run continues the same
  draws and checkpoints keep their format. The reward reads the noise-free s';
- opt-in ``--discriminator-noise-final SIGMA1`` (with ``--discriminator-noise-anneal-steps T``): the
  noise std goes linearly from SIGMA at the first update to SIGMA1 at update K = T *
  dynamics_steps / collect_steps (the updates of T env steps of training) and stays there;
- the reward is recomputed with the current discriminator for every SAC batch;
- evaluation as DADS's (a grid of skills, and the coverage grid for ``eval_coverage`` and
  ``eval_speed``), with ``eval_reward`` the DIAYN reward and no prediction error; its runs
  cannot plan zero-shot (no skill dynamics).
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from functools import partial

import flax.linen as nn
import jax
import jax.numpy as jnp
import numpy as np
import optax
from flax import struct

from dads.config import TrainConfig
from dads.envs import EnvSpec
from dads.evaluation import alive_transitions, distinctness
from dads.method import Method
from dads.methods.configs import DIAYNConfig
from dads.methods.dads import skill_grid_evaluator, skills_progress, skills_summary
from dads.metrics import DIAYN_COLUMNS
from dads.networks import MLP
from dads.runs import Models
from dads.sac import sac_for
from dads.skills import SkillPrior

STD_MIN, STD_MAX = 0.3, 10.0
Z_EPS = 1e-3
"""Skills are clipped to [-1 + eps, 1 - eps] before atanh: the prior's edges have measure zero,
but evaluation grids include them (atanh(1 - 1e-3) = 3.8)."""


def squashed_gaussian_log_prob(z: jax.Array, mean: jax.Array, std: jax.Array) -> jax.Array:
    """log density at z in (-1, 1)^D of tanh(u), u ~ N(mean, diag(std^2)), summed over D."""
    z = jnp.clip(z, -1.0 + Z_EPS, 1.0 - Z_EPS)
    u = jnp.arctanh(z)
    gauss = -0.5 * ((u - mean) / std) ** 2 - jnp.log(std) - 0.5 * jnp.log(2 * jnp.pi)
    return jnp.sum(gauss - jnp.log1p(-(z**2)), -1)


class DiscriminatorNet(nn.Module):
    """q(z | s'): Gaussian parameters (continuous) or logits (discrete) from the input dims."""

    skill_dim: int
    hidden: int
    discrete: bool

    @nn.compact
    def __call__(self, x: jax.Array) -> tuple[jax.Array, jax.Array]:
        h = MLP((self.hidden, self.hidden))(x)
        if self.discrete:
            return nn.Dense(self.skill_dim)(h), jnp.zeros(())
        mean = nn.Dense(self.skill_dim)(h)
        std = jnp.clip(jax.nn.softplus(nn.Dense(self.skill_dim)(h)), STD_MIN, STD_MAX)
        return mean, std


@struct.dataclass
class DiscriminatorState:
    params: dict
    opt_state: optax.OptState


@dataclass(frozen=True)
class SkillDiscriminator:
    """Pure functions around DiscriminatorNet; ``input_dims`` index s' (see module docstring)."""

    input_dims: tuple[int, ...]
    skill_dim: int
    hidden: int
    discrete: bool
    lr: float = 3e-4
    input_noise: float = 0.0
    """Std of the Gaussian noise on the input while training (module docstring); 0: none."""
    input_delta: bool = False
    """Read s' - s in ``input_dims`` (the step's displacement) instead of s'."""
    noise_seed: int = 0
    noise_final: float | None = None
    """With annealing: the noise std from update ``noise_anneal_updates`` on (None: constant)."""
    noise_anneal_updates: int = 1
    """The update count at which the annealed noise reaches ``noise_final``."""

    @property
    def net(self) -> DiscriminatorNet:
        return DiscriminatorNet(self.skill_dim, self.hidden, self.discrete)

    @property
    def optimizer(self) -> optax.GradientTransformation:
        return optax.adam(self.lr)

    def init(self, key: jax.Array) -> DiscriminatorState:
        params = self.net.init(key, jnp.zeros((1, len(self.input_dims))))["params"]
        return DiscriminatorState(params, self.optimizer.init(params))

    def log_prior(self) -> float:
        """log p(z): -log D (discrete) or -D log 2 (Uniform(-1, 1)^D)."""
        return -math.log(self.skill_dim) if self.discrete else -self.skill_dim * math.log(2.0)

    def inputs(self, next_obs: jax.Array, obs: jax.Array | None = None) -> jax.Array:
        """The discriminator's input: the ``input_dims`` of s' (of s' - s with ``input_delta``)."""
        dims = jnp.asarray(self.input_dims, int)
        if not self.input_delta:
            return next_obs[..., dims]
        if obs is None:
            raise ValueError("a displacement discriminator needs s as well as s'")
        return next_obs[..., dims] - obs[..., dims]

    @property
    def noisy(self) -> bool:
        return self.input_noise > 0 or bool(self.noise_final)

    def noise_std(self, step: jax.Array) -> jax.Array:
        """The training noise's std at update ``step`` (the Adam count): ``input_noise``, or with
        annealing input_noise + (noise_final - input_noise) * min(1, step / noise_anneal_updates)."""
        if self.noise_final is None:
            return jnp.asarray(self.input_noise, jnp.float32)
        frac = jnp.minimum(1.0, step / self.noise_anneal_updates)
        return self.input_noise + (self.noise_final - self.input_noise) * frac

    def training_noise(self, opt_state: optax.OptState, shape: tuple[int, ...]) -> jax.Array:
        """The noise added to the inputs of the update at this step count: noise_std * eps."""
        step = optax.tree_utils.tree_get(opt_state, "count")
        key = jax.random.fold_in(jax.random.PRNGKey(self.noise_seed), step)
        return self.noise_std(step) * jax.random.normal(key, shape)

    def _log_q(self, params, x: jax.Array, skill: jax.Array) -> tuple[jax.Array, jax.Array]:
        """(log q(z | x), 1[argmax q == z] for discrete skills, else zeros), x the input."""
        a, b = self.net.apply({"params": params}, x)
        if self.discrete:
            logp = jax.nn.log_softmax(a, -1)
            hit = (jnp.argmax(a, -1) == jnp.argmax(skill, -1)).astype(jnp.float32)
            return jnp.sum(logp * skill, -1), hit
        return squashed_gaussian_log_prob(skill, a, b), jnp.zeros(skill.shape[:-1])

    def log_prob(self, state: DiscriminatorState, next_obs: jax.Array, skill: jax.Array,
                 obs: jax.Array | None = None) -> jax.Array:  # fmt: skip
        """log q(z | s') for a batch (noise-free; ``obs`` = s, read by ``input_delta`` only)."""
        return self._log_q(state.params, self.inputs(next_obs, obs), skill)[0]

    def rewards(self, state: DiscriminatorState, next_obs: jax.Array, skill: jax.Array,
                obs: jax.Array | None = None):  # fmt: skip
        """DIAYN's reward log q(z | s') - log p(z), and the same logging keys as DADS's."""
        logq = self.log_prob(state, next_obs, skill, obs)
        reward = logq - self.log_prior()
        return reward, {"intrinsic_reward": jnp.mean(reward), "log_q_true": jnp.mean(logq)}

    def update(self, state: DiscriminatorState, obs: jax.Array, skill: jax.Array, next_obs: jax.Array,
               weights: jax.Array) -> tuple[DiscriminatorState, dict[str, jax.Array]]:  # fmt: skip
        """One Adam step on -mean(w * log q(z | x)), x the input of s' (plus the training noise
        when ``noisy``: constant or annealed); ``obs`` (s) is read by ``input_delta`` only (the
        signature is the skill dynamics' update's, so that the trainer's first phase serves both)."""
        x = self.inputs(next_obs, obs)
        if self.noisy:
            x = x + self.training_noise(state.opt_state, x.shape)

        def loss_fn(params):
            logq, hit = self._log_q(params, x, skill)
            return -jnp.mean(weights * logq), (logq, hit)

        (loss, (logq, hit)), grads = jax.value_and_grad(loss_fn, has_aux=True)(state.params)
        updates, opt_state = self.optimizer.update(grads, state.opt_state, state.params)
        info = {"discriminator_loss": loss, "discriminator_log_lik": jnp.mean(logq)}
        if self.discrete:
            info["discriminator_accuracy"] = jnp.mean(hit)
        return DiscriminatorState(optax.apply_updates(state.params, updates), opt_state), info


def discriminator_for(cfg, spec) -> SkillDiscriminator:
    """The discriminator a config asks for: x-y of s' under the x-y prior, else s' without its
    global coordinates."""
    inputs = spec.xy_dims if cfg.xy_prior else spec.local_dims
    own = cfg.method
    anneal = {}
    if own.discriminator_noise_final:
        updates = own.discriminator_noise_anneal_steps * cfg.dynamics_steps / cfg.collect_steps
        anneal = {"noise_final": own.discriminator_noise_final,
                  "noise_anneal_updates": max(1, round(updates))}
    return SkillDiscriminator(tuple(inputs), cfg.skill_dim, cfg.hidden, cfg.skill_type == "discrete",
                              lr=cfg.dynamics_lr, input_noise=own.discriminator_noise, noise_seed=cfg.seed,
                              input_delta=own.discriminator_input == "delta", **anneal)  # fmt: skip


def discriminator_quality(disc, disc_state, traj, alive, skills, xy_dims) -> dict:
    """DIAYN runs: ``eval_reward`` (mean DIAYN reward log q(z | s') - log p(z) of the evaluation
    transitions) and ``eval_distinctness``; there is no skill dynamics to predict with."""
    o, z, n = alive_transitions(traj, alive, skills)
    return {"eval_reward": float(_mean_reward(disc, disc_state, n, z, o)),
            "eval_distinctness": distinctness(traj[-1][:, list(xy_dims)])}  # fmt: skip


@partial(jax.jit, static_argnums=0)
def _mean_reward(disc, disc_state, next_obs, skill, obs) -> jax.Array:
    """The mean DIAYN reward of ``discriminator_quality`` as one jitted program (not op by op)."""
    return jnp.mean(disc.rewards(disc_state, next_obs, skill, obs)[0])


def build_models(cfg: TrainConfig, spec: EnvSpec) -> Models:
    """SAC on (s, z) and the skill discriminator, under the checkpoint key 'discriminator'."""
    return Models(cfg, spec, SkillPrior(cfg.skill_type, cfg.skill_dim), sac_for(cfg, spec),
                  discriminator_for(cfg, spec), "discriminator", WHY_NOT)  # fmt: skip


def make_rewards(models: Models, block_rows: int | None):
    """log q(z | s') - log p(z) with the current discriminator (no alternatives)."""
    del block_rows
    disc = models.skill_model

    def rewards(disc_state, b, key):
        return disc.rewards(disc_state, b["next_obs"], b["skill"], b["obs"])

    return rewards


def _quality(models: Models, disc_state, traj, alive, skills, key) -> dict[str, float]:
    del key
    return discriminator_quality(models.skill_model, disc_state, traj, alive, skills, models.spec.xy_dims)


def _summary(cfg: TrainConfig, models: Models, row: dict) -> dict:
    return skills_summary(cfg, models, row, float(np.log(cfg.skill_dim)) if models.prior.discrete else None)


WHY_NOT = ("a DIAYN run: it learns a skill discriminator, not skill dynamics, so it cannot plan zero-shot "
           "(plan with a DADS run)")  # fmt: skip

METHOD = Method(
    name="diayn",
    build_models=build_models,
    make_rewards=make_rewards,
    make_evaluator=skill_grid_evaluator(_quality),
    columns=tuple(DIAYN_COLUMNS),
    navigator=WHY_NOT,
    progress=skills_progress("discriminator_loss"),
    summary=_summary,
    skill_model_name="discriminator",
    config=DIAYNConfig,
)
