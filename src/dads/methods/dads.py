"""DADS (the paper): skills pi(a | s, z) and their skill dynamics q(s' | s, z), learned with no
reward; the intrinsic reward log q(s' | s, z) - log (1/L) sum_j q(s' | s, z_j) from the skill
dynamics fitted first in each iteration (``dads.intrinsic_reward``); zero-shot navigation by MPPI
in skill space on the skill dynamics (``dads.zero_shot.navigate_skills``).

The building blocks stay where a reader of the paper looks for them: ``dads.skill_dynamics``,
``dads.intrinsic_reward``, ``dads.planning``, ``dads.sac``; this module only says how they make a
method of the trainer's loop.
"""

from __future__ import annotations

import contextlib
from collections.abc import Callable
from dataclasses import replace
from functools import partial
from pathlib import Path

import jax
import numpy as np

from dads.config import ConfigError, TrainConfig
from dads.envs import EnvSpec, make_env
from dads.evaluation import coverage_grid, coverage_metrics, env_policy, rollout, skill_quality
from dads.intrinsic_reward import skill_rewards
from dads.method import Method
from dads.methods.configs import DADSConfig
from dads.metrics import COLUMNS
from dads.plots import plot_traces
from dads.runs import Models
from dads.sac import sac_for
from dads.skill_dynamics import dynamics_for
from dads.skills import SkillPrior
from dads.zero_shot import navigate_skills


def build_models(cfg: TrainConfig, spec: EnvSpec) -> Models:
    """SAC on (s, z) and the skill dynamics, under the checkpoint key 'dynamics'."""
    dynamics = dynamics_for(cfg, spec)
    if cfg.method.alt_sharing == "batch" and not dynamics.state_free:
        raise ConfigError(f"--alt-sharing batch needs state-free skill dynamics; here the x-y "
                          f"dims {spec.xy_dims} include non-global dims the network sees")  # fmt: skip
    return Models(cfg, spec, SkillPrior(cfg.skill_type, cfg.skill_dim), sac_for(cfg, spec), dynamics)


def make_rewards(models: Models, block_rows: int | None) -> Callable:
    """The DADS reward of a batch with the (updated) skill dynamics and fresh alternative skills
    (per transition, or one shared pool with ``--alt-sharing batch``)."""
    cfg, prior = models.cfg, models.prior
    reward_dyn = replace(models.skill_model, compute_dtype=cfg.method.reward_dtype)
    shared = cfg.method.alt_sharing == "batch"

    def rewards(dyn_state, b, key):
        shared_log_prob = partial(reward_dyn.log_prob_shared, dyn_state) if shared else None
        return skill_rewards(partial(reward_dyn.log_prob, dyn_state), b["obs"], b["skill"],
                             b["next_obs"], key, prior, cfg.method.num_alt_skills, cfg.method.reward_form,
                             block_rows, shared_log_prob)  # fmt: skip

    return rewards


def skill_grid_evaluator(quality: Callable[..., dict[str, float]]) -> Callable:
    """``Method.make_evaluator`` of a skills method: one episode of each skill of an evaluation
    grid (``--eval-skills``), ``quality(models, skill_state, traj, alive, skills, key)`` of them,
    and their x-y traces (plots/traces_NAME.png and .npz); then one episode of each skill of the
    coverage grid (``dads.evaluation.coverage_grid``: 5 x 5 for 2-D continuous skills, every
    discrete skill) for ``eval_coverage`` and ``eval_speed`` (``coverage_metrics``). The first
    rollout's skills, seed and keys are those of earlier runs, so their numbers stay comparable."""

    def make_evaluator(models: Models, run_dir: Path, stack: contextlib.ExitStack):
        cfg, spec, sac = models.cfg, models.spec, models.sac
        skills = models.prior.grid(cfg.eval_skills)
        venv, _ = make_env(cfg, num_envs=len(skills))
        stack.callback(venv.close)
        cover = coverage_grid(models.prior)
        cover_venv, _ = make_env(cfg, num_envs=len(cover))
        stack.callback(cover_venv.close)

        def evaluate(name: str, sac_state, skill_state, key: jax.Array, env_steps: int) -> dict[str, float]:
            k_roll, k_q = jax.random.split(key)
            policy = env_policy(sac, sac_state.actor, spec, venv.single_action_space, cfg.eval_deterministic)
            traj, alive = rollout(policy, venv, skills, cfg.episode_length, k_roll, seed=cfg.seed + 12345)
            q = quality(models, skill_state, traj, alive, skills, k_q)
            c_traj, c_alive = rollout(policy, cover_venv, cover, cfg.episode_length,
                                      jax.random.fold_in(key, 1), seed=cfg.seed + 23456)  # fmt: skip
            q.update(coverage_metrics(c_traj, c_alive, spec.xy_dims))
            title = f"{cfg.env}: {env_steps} steps, r={q['eval_reward']:.2f}"
            plot_traces(traj, alive, spec.xy_dims, skills, run_dir / "plots" / f"traces_{name}.png", title)
            np.savez(run_dir / "plots" / f"traces_{name}.npz", traj=traj, alive=alive, skills=skills)
            return q

        return evaluate

    return make_evaluator


def _quality(models: Models, dyn_state, traj, alive, skills, key) -> dict[str, float]:
    return skill_quality(models.dynamics, dyn_state, models.prior, traj, alive, skills,
                         models.cfg.method.num_alt_skills, key, models.spec.xy_dims)  # fmt: skip


def coverage_progress(row: dict) -> dict[str, str]:
    """The progress bar's coverage and speed of a skills method, once the run has evaluated (the
    trainer hands ``progress`` the last evaluation's eval_* values with every row)."""
    out = {}
    if "eval_coverage" in row:
        out["cov"] = f"{row['eval_coverage']:.2f}"
    if "eval_speed" in row:
        out["speed"] = f"{row['eval_speed']:.3g}"
    return out


def skills_progress(loss: str):
    """``Method.progress`` of a skills method: intrinsic reward, its skill model's loss column
    ``loss`` (shown as 'nll'), alpha, and the last coverage and speed."""
    return lambda row: {"r": f"{row['intrinsic_reward']:.2f}", "nll": f"{row[loss]:.2f}",
                        "alpha": f"{row['alpha']:.3f}", **coverage_progress(row)}


def skills_summary(cfg: TrainConfig, models: Models, row: dict, max_reward: float | None) -> dict:
    """summary.json's fields of a skills method."""
    return {"eval_skills": len(models.prior.grid(cfg.eval_skills)),
            "final_intrinsic_reward": row.get("intrinsic_reward"), "max_intrinsic_reward": max_reward}


def _summary(cfg: TrainConfig, models: Models, row: dict) -> dict:
    prior = models.prior
    top = float(np.log(cfg.skill_dim)) if prior.discrete else float(np.log(cfg.method.num_alt_skills + 1))
    return skills_summary(cfg, models, row, top)


METHOD = Method(
    name="dads",
    build_models=build_models,
    make_rewards=make_rewards,
    make_evaluator=skill_grid_evaluator(_quality),
    columns=tuple(COLUMNS),
    navigator=navigate_skills,
    progress=skills_progress("dynamics_nll"),
    summary=_summary,
    skill_model_name="skill-dynamics",
    config=DADSConfig,
)
