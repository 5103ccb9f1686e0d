"""Evaluation rollouts of a grid of skills, the skill-quality numbers shown during training, and
the policy wrapper that rollouts, planning and analysis share.

- ``eval_reward``: mean intrinsic reward (code form) of the evaluation transitions: how
  *predictable* the skills are (0 = indistinguishable, log(L+1) at most);
- ``eval_distinctness``: mean pairwise distance between the final x-y positions of the skills;
- ``eval_prediction_error``: mean one-step error of the skill dynamics' deterministic prediction
  of the dynamics target (x-y under the x-y prior), in environment units;
- ``eval_coverage`` (``sector_coverage``): the fraction of 16 heading sectors, seen from each
  skill's start, in which some skill of the coverage grid (``coverage_grid``) ends at least 5 m
  from its start (1.0: every direction);
- ``eval_speed`` (``skill_speed``): the median over the coverage grid's skills of the
  straight-line distance from start to end divided by the steps taken (m per step).

The first three come from the ``--eval-skills`` grid (9 skills by default), as in earlier runs;
the last two from their own grid (``coverage_grid``: 5 x 5 for 2-D continuous skills, every
discrete skill), so that the old numbers stay comparable.
"""

from __future__ import annotations

from functools import partial

import jax
import jax.numpy as jnp
import numpy as np

from dads.envs import to_env_action, true_next_obs
from dads.errors import env_call
from dads.intrinsic_reward import skill_rewards
from dads.sac import act

COVERAGE_SECTORS = 16
"""Heading sectors of ``eval_coverage`` (22.5 degrees each)."""
COVERAGE_RADIUS = 5.0
"""Distance from the start (environment units, m) at which a skill's end covers its sector."""
COVERAGE_GRID = 25
"""``prior.grid(COVERAGE_GRID)``: the skills of eval_coverage and eval_speed (5 x 5 for 2-D
continuous skills; every skill of a discrete prior)."""


def env_policy(sac, actor, spec, action_space, deterministic: bool = False):
    """``policy(obs, skills, key) -> env actions`` for ``rollout``: the learned actor on the
    policy's view of the observation, its [-1, 1] output rescaled to the action box."""
    local = np.asarray(spec.local_dims, int)
    def policy(obs, skills, key):
        a, _ = act(sac, actor, obs[:, local], skills, key, deterministic=deterministic)
        return to_env_action(a, action_space)

    return policy


def rollout(policy, venv, skills: np.ndarray, steps: int, key: jax.Array, seed: int = 0):
    """One episode per skill (``venv.num_envs == len(skills)``). ``policy(obs, skill, key)``
    returns env actions. Returns obs (steps+1, n, D) and alive (steps+1, n): False once an
    episode has ended (its later rows repeat the final observation)."""
    n = len(skills)
    obs, _ = env_call("reset", lambda: venv.reset(seed=seed))  # a raising env: one line (exit 3)
    traj, alive = [obs.copy()], [np.ones(n, bool)]
    live = np.ones(n, bool)
    for k in jax.random.split(key, steps):
        action = np.asarray(policy(obs, skills, k))
        nxt, _, term, trunc, info = env_call("step", lambda a=action: venv.step(a), obs.shape)
        done = term | trunc
        shown = true_next_obs(nxt, done, info)
        shown[~live] = traj[-1][~live]
        traj.append(shown)
        alive.append(live.copy())
        live &= ~done
        obs = nxt
    return np.stack(traj), np.stack(alive)


def alive_transitions(traj, alive, skills) -> tuple[jax.Array, jax.Array, jax.Array]:
    """(s, z, s') of the rollouts' steps alive, flattened: ``traj`` (T + 1, K, obs), ``alive``
    (T + 1, K), ``skills`` (K, dim z); a finished episode's later steps left out."""
    obs, nxt = traj[:-1], traj[1:]
    mask = alive[1:].reshape(-1)
    z_all = np.broadcast_to(skills, obs.shape[:2] + skills.shape[-1:])
    flat = lambda x: jnp.asarray(x.reshape(-1, x.shape[-1])[mask])  # noqa: E731
    return flat(obs), flat(z_all), flat(nxt)


def skill_quality(dyn, dyn_state, prior, traj, alive, skills, num_alt: int, key, xy_dims) -> dict:
    """The three eval_* numbers for a batch of rollouts (distinctness over ``xy_dims``)."""
    o, z, n = alive_transitions(traj, alive, skills)
    reward, err = _reward_and_error(dyn, prior, num_alt, dyn_state, o, z, n, key)
    return {
        "eval_reward": float(reward),
        "eval_distinctness": distinctness(traj[-1][:, list(xy_dims)]),
        "eval_prediction_error": float(err),
    }


@partial(jax.jit, static_argnums=(0, 1, 2))
def _reward_and_error(dyn, prior, num_alt: int, dyn_state, o, z, n, key) -> tuple[jax.Array, jax.Array]:
    """Mean code-form reward and mean one-step prediction error of ``skill_quality``, one jitted
    program (op by op, each of its dozens of operations was compiled on its own: ~4 s of a tiny
    run's start, ~1.5 s warm)."""
    log_prob = lambda a, b, c: dyn.log_prob(dyn_state, a, b, c)  # noqa: E731
    reward, _ = skill_rewards(log_prob, o, z, n, key, prior, num_alt, "code")
    pred = dyn.predict(dyn_state, o, z)
    err = jnp.linalg.norm(pred - n[:, jnp.asarray(dyn.target_dims)], axis=-1)
    return jnp.mean(reward), jnp.mean(err)


def distinctness(points: np.ndarray) -> float:
    """Mean pairwise Euclidean distance between points (n, d)."""
    d = np.linalg.norm(points[:, None] - points[None], axis=-1)
    n = len(points)
    return float(d.sum() / max(n * (n - 1), 1))


def coverage_grid(prior) -> np.ndarray:
    """The skills of ``eval_coverage`` and ``eval_speed``: ``prior.grid(COVERAGE_GRID)`` (5 x 5 over
    [-1, 1]^2 for 2-D continuous skills, 25 points for 1-D, 25 seeded draws above; all D skills
    of a discrete prior)."""
    return prior.grid(COVERAGE_GRID)


def sector_of(start: np.ndarray, end: np.ndarray, sectors: int = COVERAGE_SECTORS) -> np.ndarray:
    """(n,) heading sector of each displacement ``end - start`` (n, 2): sector k holds the
    headings in [k, k + 1) * 360 / sectors degrees, counter-clockwise from +x."""
    d = np.asarray(end, float) - np.asarray(start, float)
    angle = np.mod(np.arctan2(d[:, 1], d[:, 0]), 2 * np.pi)
    return np.minimum((angle / (2 * np.pi / sectors)).astype(int), sectors - 1)


def sector_coverage(start: np.ndarray, end: np.ndarray, sectors: int = COVERAGE_SECTORS,
                    radius: float = COVERAGE_RADIUS) -> float:  # fmt: skip
    """The fraction of ``sectors`` heading sectors (``sector_of``) in which some skill ends at
    least ``radius`` from its start; ``start`` and ``end`` are (n, 2) x-y positions."""
    start, end = np.asarray(start, float), np.asarray(end, float)
    far = np.linalg.norm(end - start, axis=-1) >= radius
    return len(np.unique(sector_of(start[far], end[far], sectors))) / sectors


def skill_speeds(start: np.ndarray, end: np.ndarray, steps: np.ndarray | int) -> np.ndarray:
    """(n,) straight-line distance from start to end (n, d) per step taken (``steps``: one count
    per skill, or one for all; at least 1)."""
    dist = np.linalg.norm(np.asarray(end, float) - np.asarray(start, float), axis=-1)
    return dist / np.maximum(np.asarray(steps, float), 1.0)


def skill_speed(start: np.ndarray, end: np.ndarray, steps: np.ndarray | int) -> float:
    """The median of ``skill_speeds``: how far a skill held for an episode gets per step, in a
    straight line (start to end, not the path length: what a straight run to a goal can use)."""
    return float(np.median(skill_speeds(start, end, steps)))


def coverage_metrics(traj: np.ndarray, alive: np.ndarray, xy_dims) -> dict[str, float]:
    """``eval_coverage`` and ``eval_speed`` of one rollout per skill (``rollout``'s obs and alive):
    start ``traj[0]``, end ``traj[-1]`` (an episode that ended holds its last observation), steps
    the ones taken alive. ``eval_coverage`` needs two x-y dims (absent otherwise)."""
    xy = list(xy_dims)
    start, end = traj[0][:, xy], traj[-1][:, xy]
    out = {"eval_speed": skill_speed(start, end, alive[1:].sum(0))}
    if len(xy) >= 2:
        out["eval_coverage"] = sector_coverage(start[:, :2], end[:, :2])
    return out
