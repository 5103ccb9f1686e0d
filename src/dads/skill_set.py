"""Learned skills as a Python object: ``dads.load(path) -> Skills``.

A ``Skills`` holds what a run learned and what it was trained on: the skill policy pi(a | s, z),
the skill dynamics q(s' | s, z) (DADS; a DIAYN run has a discriminator instead), the resolved
config and the environment's layout. It acts, predicts, makes the environment the skills expect
and refuses one they cannot drive::

    import dads
    skills = dads.load("ant-xy")            # a shipped skill set, a run directory or a checkpoint
    env = skills.make_env()                 # Ant-v5 with the 29-d observation the skills expect
    obs, _ = env.reset(seed=0)
    action = skills.act(obs, [0.5, -0.5])   # one action of skill z = (0.5, -0.5)
    next_xy = skills.predict(obs, [0.5, -0.5])[:2]

Shipped skill sets (``SHIPPED``) are package data: ``dads.load("ant-xy")`` finds them wherever
dads is installed, and every command takes their names for ``--run``.
"""

from __future__ import annotations

import functools
from dataclasses import replace
from pathlib import Path
from typing import Any

import gymnasium as gym
import jax
import jax.numpy as jnp
import numpy as np

from dads.config import ConfigError, TrainConfig, parse_env_kwargs
from dads.envs import EnvSpec, env_factory, gym_equivalent, to_env_action
from dads.runs import CKPT_RE, LoadedRun, load_run
from dads.shipped import shipped, shipped_dir
from dads.skill_dynamics import SkillDynamics


def resolve(path_or_name: str | Path) -> tuple[Path, Path | None]:
    """(run directory, checkpoint file or None) for a run directory, a checkpoint file of a run
    (``RUN/checkpoints/ckpt_N.npz``, ``RUN/checkpoints/kept/ckpt_N.npz``), an exported run's
    ``model.npz``, or the name of a shipped skill set. A path that exists wins over a shipped
    name. ConfigError (one line) for anything else."""
    path = Path(path_or_name)
    if path.is_dir():
        return path, None
    if path.is_file():
        if path.name == "model.npz":
            return path.parent, None
        if CKPT_RE.search(path.name):
            parents = path.parents
            run = parents[2] if parents[0].name == "kept" else parents[1]
            return run, path
        raise ConfigError(f"{path}: not a run directory, a checkpoint (ckpt_N.npz) or a model.npz")
    name = str(path_or_name)
    if name in shipped():
        return shipped_dir() / name, None
    raise ConfigError(f"{name}: no such run directory or checkpoint, and not a shipped skill set (those are: "
                      f"{', '.join(shipped()) or 'none'})")  # fmt: skip


def env_recipe(cfg: TrainConfig) -> str:
    """How to make the environment of ``cfg`` by hand: the ``gym.make`` call with dads' keyword
    arguments for its own envs, else the config's env and kwargs."""
    known = gym_equivalent(cfg.env)
    if known is not None:
        gym_id, kwargs = known
        kwargs.update(parse_env_kwargs(cfg.env_kwargs))
        args = ", ".join(f"{k}={v!r}" for k, v in kwargs.items())
        return f"skills.make_env(), or gym.make({gym_id!r}, {args})"
    extra = f" with kwargs {cfg.env_kwargs}" if cfg.env_kwargs else ""
    return f"skills.make_env() (env {cfg.env!r}{extra})"


class Skills:
    """A learned skill set (module docstring). ``dads.load`` makes one; ``run`` is the loaded run
    (its models and states) for what this class does not wrap."""

    def __init__(self, run: LoadedRun, path: Path | None = None):
        """
        Args:
            run: a loaded run (``dads.runs.load_run``) of a method with skills (DADS, DIAYN).
            path: the directory it was loaded from (shown by ``repr``).
        """
        if run.sac_state is None or run.models.prior.dim == 0:
            raise ConfigError(f"{path or 'this run'}: a {run.models.cfg.algorithm} run has no skills")
        self.run, self.path = run, path
        self._key = jax.random.PRNGKey(run.models.cfg.seed)

    def __repr__(self) -> str:
        cfg = self.config
        return (f"Skills({str(self.path)!r}: {cfg.algorithm}, {self.prior.dim}-d {cfg.skill_type} skills on "
                f"{cfg.env}, {self.run.meta.get('env_steps', '?')} env steps)")  # fmt: skip

    # ---- what they are -----------------------------------------------------------------------
    @property
    def config(self) -> TrainConfig:
        """The resolved config of the run that learned them."""
        return self.run.models.cfg

    @property
    def spec(self) -> EnvSpec:
        """The environment's layout: observation size, action size, global and x-y dims."""
        return self.run.models.spec

    @property
    def prior(self):
        """p(z): ``dads.skills.SkillPrior`` (continuous Uniform(-1, 1)^D or one-hot of D)."""
        return self.run.models.prior

    @property
    def discrete(self) -> bool:
        """Whether the skills are discrete (one-hot of ``skill_dim``)."""
        return self.prior.discrete

    @property
    def skill_dim(self) -> int:
        """D: the skill's dimension (continuous) or the number of skills (discrete)."""
        return self.prior.dim

    @property
    def skill_space(self) -> gym.spaces.Space:
        """The skills as a gymnasium space: Box(-1, 1, (D,)) for continuous skills, Discrete(D)."""
        if self.discrete:
            return gym.spaces.Discrete(self.skill_dim)
        return gym.spaces.Box(-1.0, 1.0, (self.skill_dim,), np.float32)

    @property
    def has_dynamics(self) -> bool:
        """Whether they come with skill dynamics to predict and plan with (DADS; not DIAYN)."""
        return isinstance(self.run.models.skill_model, SkillDynamics)

    # ---- acting ------------------------------------------------------------------------------
    def skill(self, z: Any) -> np.ndarray:
        """``z`` as the policy's skill input (D,) float32: a discrete skill may be given by its
        index or one-hot; a continuous one is clipped to [-1, 1].

        Args:
            z: a skill (D,), or an int index of a discrete skill.
        Returns:
            The skill vector.
        """
        if self.discrete and np.ndim(z) == 0:
            index = int(z)
            if not 0 <= index < self.skill_dim:
                raise ConfigError(f"discrete skill index {index} out of range 0..{self.skill_dim - 1}")
            return np.eye(self.skill_dim, dtype=np.float32)[index]
        z = np.asarray(z, np.float32)
        if z.shape[-1:] != (self.skill_dim,):
            raise ConfigError(f"a skill of these skills has {self.skill_dim} numbers, got shape {z.shape}")
        return z if self.discrete else np.clip(z, -1.0, 1.0)

    @functools.cached_property
    def _act(self):
        sac, local = self.run.models.sac, jnp.asarray(self.spec.local_dims, int)

        @functools.partial(jax.jit, static_argnames="deterministic")
        def act(actor, obs, z, key, deterministic):
            return sac.act(actor, obs[..., local], z, key, deterministic)[0]

        return act

    def act(self, obs: Any, z: Any, deterministic: bool = True, key: jax.Array | None = None) -> np.ndarray:
        """The skill policy's action for ``obs`` and skill ``z``, in the env's action units.

        Args:
            obs: one observation (obs_dim,) or a batch (n, obs_dim) of the skills' environment.
            z: the skill (D,) (a discrete one may be its index), or one per observation (n, D).
            deterministic: the policy's mean action (default) instead of a sample.
            key: the sampling key when not deterministic (default: an internal key, split per call).
        Returns:
            The action (act_dim,), or (n, act_dim) for a batch.
        """
        obs = np.asarray(obs, np.float32)
        if obs.shape[-1] != self.spec.obs_dim:
            raise ConfigError(self._shape_error(obs.shape[-1]))
        z = self.skill(z) if np.ndim(z) <= 1 else np.stack([self.skill(s) for s in z])
        batch = obs.ndim == 2
        o, zz = (obs, z) if batch else (obs[None], z[None])
        zz = np.broadcast_to(zz, (len(o), self.skill_dim))
        if key is None:
            self._key, key = jax.random.split(self._key)
        a = np.asarray(self._act(self.run.sac_state.actor, o, zz, key, deterministic))
        low, high = self._action_bounds
        out = to_env_action(a, gym.spaces.Box(low, high))
        return out if batch else out[0]

    @functools.cached_property
    def _action_bounds(self) -> tuple[np.ndarray, np.ndarray]:
        env = self.make_env(episode_length=1)
        try:
            return np.asarray(env.action_space.low), np.asarray(env.action_space.high)
        finally:
            env.close()

    def predict(self, obs: Any, z: Any) -> np.ndarray:
        """The skill dynamics' next observation for ``obs`` under skill ``z``: the deterministic
        prediction on the dims the skill dynamics models (x-y under the x-y prior), the others held.

        Args:
            obs: one observation (obs_dim,) or a batch (n, obs_dim).
            z: the skill (D,) (a discrete one may be its index), or one per observation (n, D).
        Returns:
            The predicted next observation, the shape of ``obs``.
        """
        dyn = self.dynamics
        obs = np.asarray(obs, np.float32)
        z = self.skill(z) if np.ndim(z) <= 1 else np.stack([self.skill(s) for s in z])
        o = obs if obs.ndim == 2 else obs[None]
        zz = np.broadcast_to(z if z.ndim == 2 else z[None], (len(o), self.skill_dim))
        target = np.asarray(dyn.target_dims, int)
        out = o.copy()
        out[:, target] = np.asarray(dyn.predict(self.run.skill_state, jnp.asarray(o), jnp.asarray(zz)))
        return out if obs.ndim == 2 else out[0]

    @property
    def dynamics(self) -> SkillDynamics:
        """The skill dynamics (ConfigError, one line, for skills that have none: DIAYN)."""
        return self.run.models.dynamics

    # ---- their environment -------------------------------------------------------------------
    def make_env(self, episode_length: int | None = None, render_mode: str | None = None,
                 **kwargs: Any) -> gym.Env:  # fmt: skip
        """The environment the skills were trained on, with their observation layout.

        Args:
            episode_length: steps per episode (default: the training episode length).
            render_mode: gymnasium's render mode, e.g. 'rgb_array'.
            **kwargs: the env's own keyword arguments, over the recorded ones.
        Returns:
            A new gymnasium env.
        """
        cfg = self.config
        if kwargs:
            import json

            cfg = replace(cfg, env_kwargs=json.dumps({**parse_env_kwargs(cfg.env_kwargs), **kwargs}))
        if episode_length is not None:
            cfg = replace(cfg, episode_length=int(episode_length))
        make, _, _ = env_factory(cfg, render_mode)
        return make()

    def _shape_error(self, got: int) -> str:
        return (f"these skills expect a {self.spec.obs_dim}-d observation of {self.config.env!r}, got "
                f"{got}-d; "
                f"make the env with {env_recipe(self.config)}")  # fmt: skip

    def check_env(self, env: gym.Env) -> None:
        """Refuse an environment the skills cannot drive, in one line that says what they expect
        and how to make it (ConfigError): a different observation or action size, or for dads'
        MuJoCo envs a different layout (e.g. Ant-v5 without x, y in the observation, or one that
        terminates when the torso flips).

        Args:
            env: a gymnasium env (a vector env's single spaces are checked).
        """
        obs_space = getattr(env, "single_observation_space", env.observation_space)
        act_space = getattr(env, "single_action_space", env.action_space)
        got = int(np.prod(obs_space.shape)) if obs_space.shape else -1
        if got != self.spec.obs_dim:
            raise ConfigError(self._shape_error(got))
        got_a = int(np.prod(act_space.shape)) if act_space.shape else -1
        if got_a != self.spec.act_dim:
            raise ConfigError(f"these skills act with {self.spec.act_dim}-d actions, the env takes "
                              f"{got_a}-d; "
                              f"make the env with {env_recipe(self.config)}")  # fmt: skip
        known = gym_equivalent(self.config.env)
        base = getattr(env, "unwrapped", env)
        if known is not None:
            want = {**known[1], **parse_env_kwargs(self.config.env_kwargs)}
            for name, value in want.items():
                have = getattr(base, f"_{name}", value)
                if isinstance(value, (bool, int, float, str)) and have != value:
                    raise ConfigError(f"these skills were trained with {name}={value!r}, the env has "
                                      f"{have!r}; make the env with {env_recipe(self.config)}")  # fmt: skip


def load(path: str | Path) -> Skills:
    """Load learned skills.

    Args:
        path: a run directory (its newest good checkpoint), a checkpoint file of a run (e.g.
            ``RUN/checkpoints/kept/ckpt_002496.npz``), an exported run (``dads export``), or the
            name of a shipped skill set (``dads.shipped.shipped()``, e.g. 'ant-xy').
    Returns:
        The skills.
    """
    run_dir, checkpoint = resolve(path)
    return Skills(load_run(run_dir, checkpoint), run_dir)
