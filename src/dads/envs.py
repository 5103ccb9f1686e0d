"""Environments of the paper (spec section 5) and any gymnasium id.

Each environment declares which observation dimensions are *global coordinates* (hidden from the
policy and from the skill-dynamics input) and which are the *x-y* (or x) coordinates used by the
x-y prior. Collection steps ``num_envs`` copies in lockstep through a gymnasium vector env with
same-step autoreset, so the true final observation of an episode is kept and no stored transition
crosses an episode boundary.
"""

from __future__ import annotations

import importlib
import os
import sys
import warnings
from collections.abc import Callable
from dataclasses import dataclass
from typing import Any

import gymnasium as gym
import numpy as np
from gymnasium.vector import AutoresetMode, SyncVectorEnv

from dads.config import ConfigError, TrainConfig, parse_dims, parse_env_kwargs, parse_global_dims
from dads.tasks import REACH_RADIUS

os.environ.setdefault("MUJOCO_GL", "egl")  # headless offscreen rendering (read at first render)


class PointMass(gym.Env):
    """Kinematic unicycle of the released code: state (x, y, theta), the policy sees theta only.

    theta <- theta + a1 with a1 in [-0.25, 0.25]; (x, y) <- (x, y) + 0.2 a0 (cos theta, sin theta)
    with a0 in [-1, 1]; x and y are clipped to [-arena_size, arena_size]. It never terminates.
    """

    metadata = {"render_modes": ["rgb_array"], "render_fps": 20}

    def __init__(self, arena_size: float = 10.0, render_mode: str | None = None):
        self.arena_size = float(arena_size)
        self.render_mode = render_mode
        high = np.array([arena_size, arena_size, np.pi], dtype=np.float32)
        self.observation_space = gym.spaces.Box(-high, high, dtype=np.float32)
        self.action_space = gym.spaces.Box(
            np.array([-1.0, -0.25], dtype=np.float32), np.array([1.0, 0.25], dtype=np.float32)
        )
        self._state = np.zeros(3)

    def reset(self, *, seed: int | None = None, options: dict | None = None):
        super().reset(seed=seed)
        self._state = np.zeros(3)
        return self._state.astype(np.float32), {}

    def step(self, action):
        a = np.clip(np.asarray(action, dtype=np.float64), self.action_space.low,
                    self.action_space.high)  # fmt: skip
        x, y, theta = self._state
        theta = (theta + a[1] + np.pi) % (2 * np.pi) - np.pi
        x = np.clip(x + 0.2 * a[0] * np.cos(theta), -self.arena_size, self.arena_size)
        y = np.clip(y + 0.2 * a[0] * np.sin(theta), -self.arena_size, self.arena_size)
        self._state = np.array([x, y, theta])
        return self._state.astype(np.float32), 0.0, False, False, {}

    def render(self, size: int = 320, goal=None, trail=None, reach: float = REACH_RADIUS) -> np.ndarray:
        """A top view of the arena: its border, the ``goal`` (x, y) with its ``reach`` circle, the
        ``trail`` (k, 2) of positions so far, and the mass as a red disc with a heading tick."""
        from dads.video import TopView

        view = TopView(size, (-self.arena_size, self.arena_size, -self.arena_size, self.arena_size),
                       border=True)  # fmt: skip
        x, y, theta = self._state
        return view.draw(trail if trail is not None else [(x, y)], goal, reach, heading=theta)


@dataclass(frozen=True)
class EnvSpec:
    """What the learner needs to know about an environment."""

    name: str
    obs_dim: int
    act_dim: int
    global_dims: tuple[int, ...]
    """Observation indices of global coordinates: removed from policy, critic and dynamics input."""
    xy_dims: tuple[int, ...]
    """Observation indices the x-y prior predicts (x, y for Ant/Humanoid, x for HalfCheetah)."""

    @property
    def local_dims(self) -> tuple[int, ...]:
        """Observation indices the policy sees (everything but the global coordinates)."""
        return tuple(i for i in range(self.obs_dim) if i not in self.global_dims)


Factory = Callable[[int, TrainConfig, str | None], gym.Env]


RENDER_SIZE = 320
"""Width and height of a MuJoCo frame (gymnasium's default, 480, makes 3x larger videos)."""


class MujocoWarning(RuntimeWarning):
    """A warning of the MuJoCo engine (e.g. "Nan, Inf or huge value in QVEL ... The simulation is
    unstable"), with MuJoCo's own message."""


def _mujoco_warning(message: str) -> None:
    # a deprecation of a model's attribute is the asset's (gymnasium's HalfCheetah-v5 warns at every
    # load): a DeprecationWarning, attributed to this module, which Python hides unless asked
    # (-W default); gymnasium shows those attributed to its own modules
    category = DeprecationWarning if "deprecated" in message else MujocoWarning
    try:
        warnings.warn(f"MuJoCo: {message}", category, stacklevel=1)
    except Exception:  # -W error: an exception must not cross MuJoCo's C code (the process aborts)
        print(f"{category.__name__}: MuJoCo: {message}", file=sys.stderr)


def _route_mujoco_warnings() -> None:
    """Send MuJoCo's warnings to ``warnings`` instead of its default handler, which prints them and
    appends them to MUJOCO_LOG.TXT in the current directory. A handler the user set is kept."""
    import mujoco

    if mujoco.get_mju_user_warning() is None:
        mujoco.set_mju_user_warning(_mujoco_warning)


def _mujoco(env_id: str, **kwargs: Any) -> Factory:
    def make(steps, cfg, render_mode):
        _route_mujoco_warnings()
        size = {"width": RENDER_SIZE, "height": RENDER_SIZE} if render_mode else {}
        given = parse_env_kwargs(cfg.env_kwargs)
        return gym.make(env_id, max_episode_steps=steps, render_mode=render_mode,
                        **{**kwargs, **given}, **size)  # fmt: skip

    make.gym_id, make.kwargs = env_id, kwargs  # what ``gym_equivalent`` reports
    return make


# name -> (factory(episode_length, cfg, render_mode), global dims, xy dims)
HUMANOID_HEALTHY_Z = (1.0, 2.0)
"""The torso heights (m) of a healthy Humanoid (its episode ends outside them; ``UPRIGHT``)."""

ENVS: dict[str, tuple[Factory, tuple[int, ...], tuple[int, ...]]] = {
    "point-mass": (
        lambda steps, cfg, render_mode: gym.wrappers.TimeLimit(
            PointMass(render_mode=render_mode, **{"arena_size": cfg.arena_size,
                                                  **parse_env_kwargs(cfg.env_kwargs)}), steps
        ),
        (0, 1),
        (0, 1),
    ),
    # 29 dims: qpos(15) + qvel(14), x, y first; no contact forces; no termination when flipped.
    "ant": (
        _mujoco(
            "Ant-v5",
            exclude_current_positions_from_observation=False,
            include_cfrc_ext_in_observation=False,
            terminate_when_unhealthy=False,
        ),
        (0, 1),
        (0, 1),
    ),
    # 47 dims: qpos(24) + qvel(23), x, y first; terminates when torso z leaves [1, 2].
    "humanoid": (
        _mujoco(
            "Humanoid-v5",
            exclude_current_positions_from_observation=False,
            include_cinert_in_observation=False,
            include_cvel_in_observation=False,
            include_qfrc_actuator_in_observation=False,
            include_cfrc_ext_in_observation=False,
            healthy_z_range=HUMANOID_HEALTHY_Z,
        ),
        (0, 1),
        (0, 1),
    ),
    # 18 dims: qpos(9) + qvel(9), x first.
    "halfcheetah": (
        _mujoco("HalfCheetah-v5", exclude_current_positions_from_observation=False),
        (0,),
        (0,),
    ),
}


def gym_equivalent(name: str) -> tuple[str, dict[str, Any]] | None:
    """(gymnasium id, keyword arguments) that make dads' env ``name`` with ``gym.make`` (its
    observation layout), or None for one that is not a gymnasium id of its own (the point-mass)."""
    make = ENVS[name][0] if name in ENVS else None
    return (make.gym_id, dict(make.kwargs)) if hasattr(make, "gym_id") else None


UNKNOWN_ENV_HINT = ("dads' own are {own}; your own: register it with gymnasium.register(id, "
                    "entry_point) in a module and give --env module:EnvId, or --env module:factory for "
                    "a module-level function that returns the env")  # fmt: skip


def resolve_env(env: str) -> Callable[..., gym.Env]:
    """``make(max_episode_steps=..., render_mode=..., **kwargs) -> gym.Env`` for an env name that
    is not one of dads' own: a registered gymnasium id, 'module:EnvId' (the module is imported
    first, as ``gym.make`` does) or 'module:factory' (a module-level callable returning an env).
    ConfigError (one line) saying how to make it visible otherwise."""
    hint = UNKNOWN_ENV_HINT.format(own=", ".join(ENVS))
    module, _, name = env.rpartition(":")
    if module:
        try:
            mod = importlib.import_module(module)
        except Exception as e:  # ModuleNotFoundError, or the user's module failing on import
            raise ConfigError(f"--env {env}: cannot import module {module!r} ({type(e).__name__}: {e}); "
                              f"{hint}") from None  # fmt: skip
        if name not in gym.registry:
            factory = getattr(mod, name, None)
            if not callable(factory):
                raise ConfigError(f"--env {env}: module {module!r} registers no gymnasium id {name!r} "
                                  f"and has no function {name!r}; {hint}")  # fmt: skip

            def make_from_factory(max_episode_steps=None, render_mode=None, **kwargs):
                made = factory(**({"render_mode": render_mode} if render_mode else {}), **kwargs)
                if not isinstance(made, gym.Env):
                    raise ConfigError(f"--env {env}: {name}() returned {type(made).__name__}, not a "
                                      "gymnasium env")  # fmt: skip
                return gym.wrappers.TimeLimit(made, max_episode_steps) if max_episode_steps else made

            return make_from_factory
    elif name not in gym.registry:
        raise ConfigError(f"unknown env {env!r}: not a registered gymnasium id; {hint}")

    def make_registered(max_episode_steps=None, render_mode=None, **kwargs):
        _route_mujoco_warnings()  # any gymnasium id may be a MuJoCo one (Hopper-v5, ...)
        return gym.make(name, max_episode_steps=max_episode_steps, render_mode=render_mode, **kwargs)

    return make_registered


def env_factory(
    cfg: TrainConfig, render_mode: str | None = None
) -> tuple[Callable[[], gym.Env], tuple[int, ...], tuple[int, ...]]:
    """(make() -> one env of ``cfg.env``, its global dims, its x-y dims): the config's dims, else
    the environment's declared ones."""
    given = parse_global_dims(cfg.global_dims)
    xdims = parse_dims(cfg.xy_dims, "xy_dims")
    if cfg.env in ENVS:
        make, g0, x0 = ENVS[cfg.env]
        gdims = g0 if given is None else given
        return (lambda: make(cfg.episode_length, cfg, render_mode)), gdims, xdims or x0
    maker = resolve_env(cfg.env)
    if not xdims and cfg.xy_prior:
        raise ConfigError(f"env {cfg.env!r} is not a dads env: give --xy-dims (and --global-dims)")
    kwargs = parse_env_kwargs(cfg.env_kwargs)

    def make() -> gym.Env:
        return maker(max_episode_steps=cfg.episode_length, render_mode=render_mode, **kwargs)

    return make, given or (), xdims


def make_env(
    cfg: TrainConfig, num_envs: int | None = None, render_mode: str | None = None
) -> tuple[SyncVectorEnv, EnvSpec]:
    """A lockstep vector env of ``cfg.env`` with same-step autoreset, and its EnvSpec (a method
    acting on another environment, e.g. a meta-environment, makes its own: ``Method.make_env``)."""
    factory, gdims, xdims = env_factory(cfg, render_mode)
    n = cfg.num_envs if num_envs is None else num_envs
    venv = SyncVectorEnv([factory for _ in range(n)], autoreset_mode=AutoresetMode.SAME_STEP)
    try:
        spec = env_spec(cfg, venv.single_observation_space, venv.single_action_space, gdims, xdims)
    except ConfigError:
        venv.close()
        raise
    return venv, spec


def _cheetah_upright(obs: np.ndarray) -> np.ndarray:
    return np.cos(obs[..., 2]) > 0.0  # pitch (rooty, qpos[2]) within 90 degrees of level: not on its back


def _humanoid_upright(obs: np.ndarray) -> np.ndarray:
    low, high = HUMANOID_HEALTHY_Z
    return (obs[..., 2] > low) & (obs[..., 2] < high)  # torso height (qpos[2]) in the healthy range


UPRIGHT: dict[str, tuple[str, Callable[[np.ndarray], np.ndarray]]] = {
    "halfcheetah": ("the torso within 90 degrees of level (not flipped onto its back)", _cheetah_upright),
    "humanoid": ("the torso's height in the env's healthy range, 1-2 m", _humanoid_upright),
}
"""Of dads' own envs whose bodies can fall or flip: (what upright means, ``upright(obs) -> bool``
per observation of the env's layout, x-y included)."""


def require_xy(spec: EnvSpec, name: str) -> None:
    """ConfigError (one line) unless the env ``name`` declares x-y coordinates to navigate with."""
    if len(spec.xy_dims) < 2:
        raise ConfigError(f"goal navigation needs x-y coordinates; {name} declares {spec.xy_dims}")


def env_dt(cfg: TrainConfig) -> float | None:
    """Seconds of simulated time per environment step of ``cfg.env`` (MuJoCo: ``unwrapped.dt``,
    HalfCheetah 0.05), or None for an env that does not say."""
    factory, _, _ = env_factory(cfg)
    env = factory()
    try:
        dt = getattr(env.unwrapped, "dt", None)
        return float(dt) if dt else None
    finally:
        env.close()


def env_spec(cfg: TrainConfig, obs_space, act_space, gdims, xdims) -> EnvSpec:
    """The EnvSpec of an env of ``cfg.env`` with these spaces and dims (ConfigError, one line, for
    spaces the learner cannot use or dims out of range)."""
    if not isinstance(act_space, gym.spaces.Box) or not isinstance(obs_space, gym.spaces.Box):
        raise ConfigError(f"env {cfg.env!r} must have Box observation and action spaces")
    obs_dim, act_dim = int(np.prod(obs_space.shape)), int(np.prod(act_space.shape))
    for d in tuple(gdims) + tuple(xdims):
        if d >= obs_dim:
            raise ConfigError(f"observation index {d} out of range for {cfg.env!r} ({obs_dim} dims)")
    return EnvSpec(cfg.env, obs_dim, act_dim, tuple(gdims), tuple(xdims))


FOLLOW_DISTANCE = 9.0
"""The follow camera's distance from the point it looks at (m): about 7 m of floor across."""


def render_frame(env: gym.Env, goal=None, trail=None) -> np.ndarray:
    """One RGB frame of ``env`` (made with ``render_mode="rgb_array"``) that follows the agent.

    A MuJoCo env is seen by a camera that follows its root body (the Ant's torso) from above and
    behind, looking at a point between the body and the ``goal`` (x, y) when the goal is near (at
    most 2 m from the body, so the body stays in frame); the goal is drawn in the scene as a green
    post in a disc of the reach radius. The point-mass draws its arena with the goal and the
    ``trail`` of positions so far. Other envs render as they do. A MuJoCo body whose root is not a
    free joint moves in a plane (HalfCheetah: slide x, slide z, hinge pitch) and is seen from the
    side instead, level with it."""
    base = env.unwrapped
    if isinstance(base, PointMass):
        return base.render(goal=goal, trail=trail)
    renderer = getattr(base, "mujoco_renderer", None)
    if renderer is None:
        return env.render()
    import mujoco

    # gymnasium's offscreen viewer, made at the first frame; no multisampling and no shadows: with
    # Mesa on a CPU a frame takes 20 ms instead of 250 (turning reflections off gives black frames)
    if "rgb_array" not in renderer._viewers:
        base.model.vis.quality.offsamples = 0
    viewer = renderer._get_viewer(render_mode="rgb_array")
    viewer.scn.flags[mujoco.mjtRndFlag.mjRND_SHADOW] = 0
    body = np.array(base.data.xpos[1])  # the root body (world is 0)
    look = body.copy()
    if goal is not None:
        goal = np.asarray(goal, np.float64)
        to_goal = goal - body[:2]
        look[:2] += 0.5 * to_goal * min(1.0, 4.0 / max(float(np.linalg.norm(to_goal)), 1e-9))
        disc = mujoco.mjtGeom.mjGEOM_CYLINDER  # size: radius, half-height (MuJoCo's geom convention)
        viewer.add_marker(type=disc, pos=np.array([*goal, 0.01]), size=np.array([REACH_RADIUS, 0.005, 0.0]),
                          rgba=np.array([0.1, 0.8, 0.2, 0.35]))  # fmt: skip
        viewer.add_marker(type=disc, pos=np.array([*goal, 0.75]), size=np.array([0.06, 0.75, 0.0]),
                          rgba=np.array([0.1, 0.8, 0.2, 1.0]))  # fmt: skip
    look[2] = 0.3
    cam = viewer.cam
    cam.lookat[:] = look
    cam.distance, cam.elevation, cam.azimuth = FOLLOW_DISTANCE, -55.0, 90.0
    if base.model.jnt_type[0] != mujoco.mjtJoint.mjJNT_FREE:  # planar: from the -y side, a little above
        cam.lookat[2] = 0.5
        cam.distance, cam.elevation = 4.0, -10.0
    return env.render()


def true_next_obs(next_obs: np.ndarray, done: np.ndarray, info: dict) -> np.ndarray:
    """The observation each env actually reached. With same-step autoreset a finished env's
    ``next_obs`` is already its reset observation; the episode's last one is in
    ``info["final_obs"]``."""
    out = next_obs.copy()
    for i in np.flatnonzero(done):
        out[i] = info["final_obs"][i]
    return out


def to_env_action(action: np.ndarray, space: gym.spaces.Box) -> np.ndarray:
    """The policy's action in [-1, 1] mapped linearly onto the env's action box."""
    low, high = np.asarray(space.low), np.asarray(space.high)
    return low + (np.asarray(action) + 1.0) * (high - low) / 2.0
