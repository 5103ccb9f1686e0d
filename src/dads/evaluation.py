"""Evaluation rollouts of a grid of skills, the skill-quality numbers shown during training, and
the x-y trace figure.

- ``eval_reward``: mean intrinsic reward (code form) of the evaluation transitions: how
  *predictable* the skills are (0 = indistinguishable, log(L+1) at most);
- ``eval_distinctness``: mean pairwise distance between the final x-y positions of the skills;
- ``eval_prediction_error``: mean one-step error of the skill dynamics' deterministic prediction
  of the dynamics target (x-y under the x-y prior), in environment units.
"""

from __future__ import annotations

from pathlib import Path

import jax
import jax.numpy as jnp
import matplotlib

matplotlib.use("Agg")
import matplotlib.pyplot as plt  # noqa: E402
import numpy as np  # noqa: E402

from dads.intrinsic_reward import skill_rewards  # noqa: E402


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
        shown = nxt.copy()
        for i in np.flatnonzero(done):
            shown[i] = info["final_obs"][i]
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
        "eval_distinctness": distinctness(final_positions(traj, alive, xy_dims)),
        "eval_prediction_error": float(jnp.mean(err)),
    }


def final_positions(traj: np.ndarray, alive: np.ndarray, dims) -> np.ndarray:
    """The last observed position (given dims) of each rollout: (n, len(dims))."""
    return traj[-1][:, list(dims)]


def distinctness(points: np.ndarray) -> float:
    """Mean pairwise Euclidean distance between points (n, d)."""
    d = np.linalg.norm(points[:, None] - points[None], axis=-1)
    n = len(points)
    return float(d.sum() / max(n * (n - 1), 1))


def plot_traces(traj: np.ndarray, alive: np.ndarray, xy_dims, skills: np.ndarray, path: Path,
                title: str = "") -> None:  # fmt: skip
    """x-y traces of the skills (x against time when only one coordinate is declared)."""
    fig, ax = plt.subplots(figsize=(5, 5))
    colors = plt.cm.hsv(np.linspace(0, 1, len(skills), endpoint=False))
    for i in range(traj.shape[1]):
        steps = int(alive[:, i].sum())
        if len(xy_dims) >= 2:
            x, y = traj[:steps, i, xy_dims[0]], traj[:steps, i, xy_dims[1]]
        else:
            x, y = np.arange(steps), traj[:steps, i, xy_dims[0]]
        label = np.array2string(skills[i], precision=2, separator=",")
        ax.plot(x, y, color=colors[i], lw=1.5, label=label if len(skills) <= 16 else None)
        ax.plot(x[-1], y[-1], "o", color=colors[i], ms=4)
    ax.plot([0], [0], "k+", ms=10)
    if len(xy_dims) >= 2:
        ax.set_xlabel("x")
        ax.set_ylabel("y")
        ax.set_aspect("equal", adjustable="datalim")
    else:
        ax.set_xlabel("step")
        ax.set_ylabel("x")
    if len(skills) <= 16:
        ax.legend(fontsize=6, loc="best", title="z", title_fontsize=7)
    ax.set_title(title)
    ax.grid(alpha=0.3)
    fig.tight_layout()
    fig.savefig(path, dpi=110)
    plt.close(fig)
