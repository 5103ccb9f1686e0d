"""Evaluation rollouts of a grid of skills, the skill-quality numbers shown during training, and
the policy wrapper that rollouts, planning and analysis share.

- ``eval_reward``: mean intrinsic reward (code form) of the evaluation transitions: how
  *predictable* the skills are (0 = indistinguishable, log(L+1) at most);
- ``eval_distinctness``: mean pairwise distance between the final x-y positions of the skills;
- ``eval_prediction_error``: mean one-step error of the skill dynamics' deterministic prediction
  of the dynamics target (x-y under the x-y prior), in environment units.
"""

from __future__ import annotations

import jax
import jax.numpy as jnp
import numpy as np

from dads.envs import to_env_action, true_next_obs
from dads.intrinsic_reward import skill_rewards
from dads.sac import act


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
    obs, _ = venv.reset(seed=seed)
    traj, alive = [obs.copy()], [np.ones(n, bool)]
    live = np.ones(n, bool)
    for k in jax.random.split(key, steps):
        nxt, _, term, trunc, info = venv.step(np.asarray(policy(obs, skills, k)))
        done = term | trunc
        shown = true_next_obs(nxt, done, info)
        shown[~live] = traj[-1][~live]
        traj.append(shown)
        alive.append(live.copy())
        live &= ~done
        obs = nxt
    return np.stack(traj), np.stack(alive)


def skill_quality(dyn, dyn_state, prior, traj, alive, skills, num_alt: int, key, xy_dims) -> dict:
    """The three eval_* numbers for a batch of rollouts (distinctness over ``xy_dims``)."""
    obs, nxt = traj[:-1], traj[1:]
    mask = alive[1:].reshape(-1)
    o = jnp.asarray(obs.reshape(-1, obs.shape[-1])[mask])
    n = jnp.asarray(nxt.reshape(-1, nxt.shape[-1])[mask])
    z_all = np.broadcast_to(skills, obs.shape[:2] + skills.shape[-1:])
    z = jnp.asarray(z_all.reshape(-1, skills.shape[-1])[mask])
    log_prob = lambda a, b, c: dyn.log_prob(dyn_state, a, b, c)  # noqa: E731
    reward, _ = skill_rewards(log_prob, o, z, n, key, prior, num_alt, "code")
    pred = dyn.predict(dyn_state, o, z)
    err = jnp.linalg.norm(pred - n[:, jnp.asarray(dyn.target_dims)], axis=-1)
    return {
        "eval_reward": float(jnp.mean(reward)),
        "eval_distinctness": distinctness(traj[-1][:, list(xy_dims)]),
        "eval_prediction_error": float(jnp.mean(err)),
    }


def distinctness(points: np.ndarray) -> float:
    """Mean pairwise Euclidean distance between points (n, d)."""
    d = np.linalg.norm(points[:, None] - points[None], axis=-1)
    n = len(points)
    return float(d.sum() / max(n * (n - 1), 1))
