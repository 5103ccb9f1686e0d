"""DADS training, on-policy (paper Algorithm 1) and off-policy (off-DADS), from one loop.

Each iteration:
1. collect ``collect_steps`` transitions with the current stochastic policy, one skill per
   episode (off-policy: first ``initial_collect_steps`` with the untrained policy);
2. ``dynamics_steps`` updates of the skill dynamics on fresh uniform batches (off-policy with
   importance weights clip(pi_now/pi_old, 1/eps, eps) when asked);
3. intrinsic rewards from the *updated* dynamics (moving BN statistics) and fresh alternative
   skills, then ``agent_steps`` SAC updates: off-policy on fresh batches, each with its rewards
   recomputed; on-policy (as the released code) the rewards of all the iteration's transitions
   are computed once and the SAC minibatches are drawn from them with those rewards;
4. on-policy: clear the buffer.

Both update phases are single jitted ``lax.scan`` calls over pre-sampled batches.

The same loop trains the baselines: where the reward comes from is the run's skill model
(``Models.skill_model``): the skill dynamics (DADS), the skill discriminator (DIAYN,
``dads.baselines.diayn``), or none for a task-reward method (the meta-controller of
``dads.baselines.hierarchical``: phase 2 is skipped and SAC learns from the environment rewards
stored at collection).
"""

from __future__ import annotations

import contextlib
import fcntl
import json
import os
import shutil
import time
from collections.abc import Callable
from dataclasses import asdict, replace
from functools import partial
from pathlib import Path
from typing import Any, NamedTuple

import jax
import jax.numpy as jnp
import numpy as np
from tqdm import tqdm

from dads import checkpoint
from dads.baselines.gcrl import evaluate_policy
from dads.baselines.hierarchical import EVAL_EPISODES, evaluate_controller
from dads.collect import Collector
from dads.config import ConfigError, TrainConfig
from dads.envs import make_env
from dads.errors import NumericsError
from dads.evaluation import discriminator_quality, env_policy, rollout, skill_quality
from dads.intrinsic_reward import skill_rewards
from dads.metrics import COLUMNS, DIAYN_COLUMNS, HIERARCHICAL_COLUMNS, MetricsLogger, truncate_metrics
from dads.networks import tanh_gaussian_log_prob_of_action
from dads.plots import plot_navigation, plot_traces
from dads.replay import ReplayBuffer
from dads.runs import (CKPT_RE, Models, checkpoint_path, kept_dir, list_checkpoints, load_latest,
                       spec_to_json)
from dads.sac import SACBatch
from dads.skill_dynamics import importance_weights
from dads.tasks import REACH_RADIUS, parse_goal

KEEP_CHECKPOINTS = 3


class Phases(NamedTuple):
    """The jitted update phases of an iteration (pure functions of states, data and keys).

    - ``dynamics(dyn_state, actor, batches) -> (dyn_state, info)``: ``dynamics_steps`` updates of
      the skill model (skill dynamics; the discriminator for ``--algorithm diayn``; None for a
      task-reward method, which fits none);
    - ``agent(sac_state, dyn_state, batches, key) -> (sac_state, info)``: off-policy, SAC updates
      on stacked batches, each with its rewards recomputed (fresh alternatives per batch);
    - ``rewards(dyn_state, data, key) -> (reward, info)``: on-policy, the rewards of all the
      iteration's transitions, once, with the updated dynamics;
    - ``agent_fixed(sac_state, data, reward, idx, key) -> (sac_state, info)``: on-policy, SAC
      updates on minibatches ``data[idx[t]]`` with those fixed rewards.
    """

    dynamics: Callable | None
    agent: Callable
    rewards: Callable
    agent_fixed: Callable


def make_phases(models: Models, reward_block_rows: int | None = None) -> Phases:
    """The jitted update phases of an iteration. ``reward_block_rows``: how the rewards'
    alternatives are blocked (``skill_rewards``'s ``block_rows``; None: by backend)."""
    cfg, spec, prior, sac = models.cfg, models.spec, models.prior, models.sac
    model = models.skill_model  # skill dynamics (DADS), skill discriminator (DIAYN) or None
    diayn = cfg.algorithm == "diayn"
    task_reward = model is None  # the environment's reward, stored at collection
    reward_dyn = None if diayn or task_reward else replace(model, compute_dtype=cfg.reward_dtype)
    local = jnp.asarray(spec.local_dims, int)
    shared = cfg.alt_sharing == "batch"

    def dynamics_phase(dyn_state, actor, batches):
        def step(state, b):
            if cfg.importance_sampling:
                mean, log_std = sac.actor_net.apply({"params": actor}, b["obs"][:, local],
                                                    b["skill"])  # fmt: skip
                logp_now = tanh_gaussian_log_prob_of_action(b["action"], mean, log_std)
                w = importance_weights(logp_now, b["logp"], cfg.is_clip)
            else:
                w = jnp.ones_like(b["logp"])
            state, info = model.update(state, b["obs"], b["skill"], b["next_obs"], w)
            return state, {**info, "is_weight": jnp.mean(w)}

        state, infos = jax.lax.scan(step, dyn_state, batches)
        return state, jax.tree_util.tree_map(jnp.mean, infos)

    def rewards(dyn_state, b, key):
        if task_reward:
            return b["reward"], {"task_reward": jnp.mean(b["reward"])}
        if diayn:  # log q(z | s') - log p(z) with the current discriminator (no alternatives)
            return model.rewards(dyn_state, b["next_obs"], b["skill"])
        shared_log_prob = partial(reward_dyn.log_prob_shared, dyn_state) if shared else None
        return skill_rewards(partial(reward_dyn.log_prob, dyn_state), b["obs"], b["skill"],
                             b["next_obs"], key, prior, cfg.num_alt_skills, cfg.reward_form,
                             reward_block_rows, shared_log_prob)  # fmt: skip

    def sac_step(state, b, reward, key):
        sb = SACBatch(b["obs"][:, local], b["skill"], b["action"], reward,
                      b["next_obs"][:, local], 1.0 - b["terminated"])  # fmt: skip
        return sac.update(state, sb, key)

    def agent_phase(sac_state, dyn_state, batches, key):
        def step(state, xs):
            b, k = xs
            k_alt, k_upd = jax.random.split(k)
            reward, rinfo = rewards(dyn_state, b, k_alt)
            state, info = sac_step(state, b, reward, k_upd)
            return state, {**info, **rinfo}

        steps = batches["obs"].shape[0]
        state, infos = jax.lax.scan(step, sac_state, (batches, jax.random.split(key, steps)))
        return state, jax.tree_util.tree_map(jnp.mean, infos)

    def agent_fixed_phase(sac_state, data, reward, idx, key):
        def step(state, xs):
            i, k = xs
            b = {name: v[i] for name, v in data.items()}
            return sac_step(state, b, reward[i], k)

        state, infos = jax.lax.scan(step, sac_state, (idx, jax.random.split(key, idx.shape[0])))
        return state, jax.tree_util.tree_map(jnp.mean, infos)

    dynamics = None if task_reward else jax.jit(dynamics_phase)
    return Phases(dynamics, jax.jit(agent_phase), jax.jit(rewards), jax.jit(agent_fixed_phase))


FAULT_ENV = "DADS_INJECT_NAN"
"""Test hook: set to an iteration number to poison that iteration's dynamics batch with NaN."""


def _prepare_run_dir(cfg: TrainConfig, resume: bool):
    """Check the run directory, create it, and lock it against a second process."""
    run_dir = Path(cfg.run_dir)
    if resume:
        if not (run_dir / "config.json").is_file():
            raise ConfigError(f"--resume {run_dir}: not a dads run directory (no config.json)")
        if not list_checkpoints(run_dir):
            raise ConfigError(f"--resume {run_dir}: the run has no checkpoints to resume from")
    elif (run_dir / "metrics.csv").exists() or list_checkpoints(run_dir):
        raise ConfigError(f"run directory {run_dir} already holds a run; choose a new --run-dir "
                          "or --resume it")  # fmt: skip
    try:
        for sub in ("checkpoints", "plots"):
            (run_dir / sub).mkdir(parents=True, exist_ok=True)
        lock = open(run_dir / ".lock", "a+")  # noqa: SIM115 - held for the whole run
    except OSError as e:
        raise ConfigError(f"cannot write run directory {run_dir}: {e.strerror}") from None
    try:  # released by the OS when the process ends, however it ends
        fcntl.flock(lock, fcntl.LOCK_EX | fcntl.LOCK_NB)
    except OSError:
        lock.seek(0)
        holder = lock.read().strip()
        lock.close()
        raise ConfigError(f"run directory {run_dir} is in use by another dads process"
                          + (f" (pid {holder})" if holder.isdigit() else "")) from None  # fmt: skip
    lock.seek(0)
    lock.truncate()
    lock.write(f"{os.getpid()}\n")  # who holds it (the lock itself is the flock, not this text)
    lock.flush()
    return run_dir, lock


def resume_at(run_dir: Path, iteration: int) -> None:
    """After loading the checkpoint of ``iteration``: metrics truncated to it, and the unreadable
    checkpoints newer than it set aside (``.corrupt``). Shared by every trainer."""
    truncate_metrics(run_dir, iteration)
    for newer in list_checkpoints(run_dir):
        if int(CKPT_RE.search(newer.name).group(1)) > iteration:
            newer.rename(newer.with_name(newer.name + ".corrupt"))


def save_rotating(run_dir: Path, iteration: int, tree, meta: dict, extra: dict) -> None:
    """Write the checkpoint of ``iteration`` and keep the newest ``KEEP_CHECKPOINTS``."""
    checkpoint.save(checkpoint_path(run_dir, iteration), tree, meta, extra)
    for old in list_checkpoints(run_dir)[KEEP_CHECKPOINTS:]:
        old.unlink(missing_ok=True)


@jax.jit
def _finite(tree) -> jax.Array:
    return jnp.all(jnp.stack([jnp.all(jnp.isfinite(x)) for x in jax.tree_util.tree_leaves(tree)]))


def _check_finite(iteration: int, infos: dict, states: dict) -> None:
    """Raise NumericsError naming the first non-finite loss or parameter set."""
    losses = {"skill-dynamics loss": "dynamics_loss", "critic loss": "critic_loss",
              "actor loss": "actor_loss", "temperature loss": "alpha_loss"}  # fmt: skip
    losses["discriminator loss"] = "discriminator_loss"
    for name, k in losses.items():
        if k in infos and not np.isfinite(infos[k]):
            raise NumericsError(f"non-finite {name} at iteration {iteration}")
    for name, tree in states.items():
        if tree is not None and not bool(_finite(tree)):
            raise NumericsError(f"non-finite {name} at iteration {iteration}")


def train(cfg: TrainConfig, resume: bool = False, on_row: Callable[[dict], None] | None = None
          ) -> dict[str, Any]:  # fmt: skip
    """Train DADS skills as ``cfg`` says; returns the summary also written to summary.json.

    ``resume=True`` continues the run in ``cfg.run_dir`` from its newest good checkpoint. An MBRL
    config (``--algorithm mbrl``: no SAC) is trained by ``dads.baselines.mbrl.train_mbrl``, which
    shares the run directory, checkpoints, replay and metrics. ``on_row`` receives every metrics
    row once it is written (``dads sweep`` reports them to Ray Tune)."""
    if cfg.algorithm == "mbrl":
        from dads.baselines.mbrl import train_mbrl

        return train_mbrl(cfg, resume, on_row)
    cfg.validate()
    with contextlib.ExitStack() as stack:
        return _train(cfg, resume, stack, on_row)


def run_state(cfg: TrainConfig) -> str:
    """Where the run of ``cfg`` stands against its budget: ``"finished"`` (its summary has
    ``cfg.total_env_steps`` or more), ``"resumable"`` (it has a checkpoint) or ``"new"`` (no run,
    or one killed before its first checkpoint)."""
    run_dir = Path(cfg.run_dir)
    summary_path = run_dir / "summary.json"
    done = summary_path.is_file() and json.loads(summary_path.read_text()).get("env_steps", 0)
    if done and done >= cfg.total_env_steps:
        return "finished"
    return "resumable" if list_checkpoints(run_dir) else "new"


def train_to_budget(cfg: TrainConfig, on_row: Callable[[dict], None] | None = None) -> tuple[str, dict]:
    """Bring the run of ``cfg`` to ``cfg.total_env_steps`` from wherever it stands (``run_state``):
    finished: nothing is trained; resumable: from its newest good checkpoint, with its own
    config.json and this budget; new: from scratch (a run killed before its first checkpoint is
    cleared first). Returns (the state it was in, the run's summary)."""
    run_dir = Path(cfg.run_dir)
    state = run_state(cfg)
    if state == "finished":
        return state, json.loads((run_dir / "summary.json").read_text())
    if state == "resumable":
        saved = json.loads((run_dir / "config.json").read_text())
        resumed = TrainConfig.from_dict({**saved, "total_env_steps": cfg.total_env_steps,
                                         "run_dir": cfg.run_dir})  # where it is now (it may have moved)
        return state, train(resumed, resume=True, on_row=on_row)
    if run_dir.exists():
        shutil.rmtree(run_dir)
    return state, train(cfg.validate(), on_row=on_row)


def _train(cfg: TrainConfig, resume: bool, stack: contextlib.ExitStack,
           on_row: Callable[[dict], None] | None = None) -> dict[str, Any]:  # fmt: skip
    venv, spec = make_env(cfg)
    stack.callback(venv.close)
    run_dir, lock = _prepare_run_dir(cfg, resume)
    stack.callback(lock.close)

    models = Models.build(cfg, spec)
    sac, prior = models.sac, models.prior
    diayn = cfg.algorithm == "diayn"
    task = cfg.algorithm in ("hierarchical", "gcrl")  # a task-reward method: meta-controller, GCRL
    skill_name = "discriminator" if diayn else "skill-dynamics"
    phases = make_phases(models)
    per_transition = cfg.steps_per_transition  # env steps behind a stored transition
    buffer = ReplayBuffer(
        cfg.buffer_size if not cfg.on_policy else max(cfg.collect_steps + cfg.num_envs, 1),
        spec.obs_dim, prior.dim, spec.act_dim,
    )  # fmt: skip
    collector = Collector(venv, spec, prior, sac.act, seed=cfg.seed,
                          resample_prob=cfg.resample_prob,
                          resample_min_steps=cfg.resample_min_steps)  # fmt: skip
    sample_rng = np.random.default_rng(cfg.seed + 1)
    eval_skills = prior.grid(cfg.eval_skills) if not task else np.zeros((EVAL_EPISODES, 0), np.float32)
    if cfg.algorithm != "gcrl":  # GCRL evaluates on envs with fixed goals, made per evaluation
        eval_venv, _ = make_env(cfg, num_envs=len(eval_skills))
        stack.callback(eval_venv.close)

    if resume:
        tree, meta, extra = load_latest(models, run_dir)  # nothing is written before this fits
        sac_state, dyn_state, key = tree["sac"], tree.get(models.skill_key), tree["key"]
        iteration, env_steps, episodes = meta["iteration"], meta["env_steps"], meta["episodes"]
        collector.rng.bit_generator.state = meta["rng"]["collector"]
        sample_rng.bit_generator.state = meta["rng"]["sample"]
        if extra:
            buffer.load_state_dict({k[len("replay/"):]: v for k, v in extra.items()})
        resume_at(run_dir, iteration)
    else:
        state = models.init(jax.random.PRNGKey(cfg.seed))
        sac_state, dyn_state, key = state["sac"], state.get(models.skill_key), state["key"]
        iteration = env_steps = episodes = 0
    checkpoint.atomic_write_bytes(run_dir / "config.json", lambda f: f.write(cfg.to_json().encode()))
    (run_dir / "env_spec.json").write_text(json.dumps(spec_to_json(spec), indent=2))

    def evaluate(iteration: int | str, k: jax.Array) -> dict[str, float]:
        name = f"{iteration:06d}" if isinstance(iteration, int) else iteration
        if task:  # the policy's episodes to goals: the meta-controller's one, GCRL's eval goals
            if cfg.algorithm == "gcrl":
                q, positions, goals = evaluate_policy(sac, sac_state.actor, cfg, cfg.seed + 12345)
            else:
                q, positions = evaluate_controller(sac, sac_state.actor, eval_venv, cfg, k, cfg.seed + 12345)
                goals = np.repeat([parse_goal(cfg.goal)], len(eval_skills), 0)
            who = "GCRL " + cfg.goal_reward if cfg.algorithm == "gcrl" else "meta-controller"
            plot_navigation(positions, goals, run_dir / "plots" / f"navigation_{name}.png",
                            f"{who}, {env_steps} steps, Delta={q['eval_delta']:.2f}", REACH_RADIUS)
            return q
        k_roll, k_q = jax.random.split(k)
        policy = env_policy(sac, sac_state.actor, spec, eval_venv.single_action_space,
                            cfg.eval_deterministic)  # fmt: skip
        traj, alive = rollout(policy, eval_venv, eval_skills, cfg.episode_length, k_roll,
                              seed=cfg.seed + 12345)  # fmt: skip
        if diayn:
            q = discriminator_quality(models.skill_model, dyn_state, traj, alive, eval_skills, spec.xy_dims)
        else:
            q = skill_quality(models.dynamics, dyn_state, prior, traj, alive, eval_skills,
                              cfg.num_alt_skills, k_q, spec.xy_dims)  # fmt: skip
        title = f"{cfg.env}: {env_steps} steps, r={q['eval_reward']:.2f}"
        plot_traces(traj, alive, spec.xy_dims, eval_skills, run_dir / "plots" / f"traces_{name}.png",
                    title)  # fmt: skip
        np.savez(run_dir / "plots" / f"traces_{name}.npz", traj=traj, alive=alive,
                 skills=eval_skills)  # fmt: skip
        return q

    def save_checkpoint(iteration: int, kept: bool = False) -> None:
        tree = {"sac": sac_state, "key": key}
        if models.skill_key:
            tree[models.skill_key] = dyn_state
        meta = {"config": asdict(cfg), "iteration": iteration, "env_steps": env_steps,
                "episodes": episodes, "env_spec": spec_to_json(spec),
                "rng": {"collector": collector.rng.bit_generator.state,
                        "sample": sample_rng.bit_generator.state}}  # fmt: skip
        if kept:  # --keep-every: outside the rotation, without the replay buffer
            kept_dir(run_dir).mkdir(parents=True, exist_ok=True)
            checkpoint.save(kept_dir(run_dir) / checkpoint_path(run_dir, iteration).name, tree, meta)
            return
        extra = {f"replay/{k}": v for k, v in buffer.state_dict().items()} if not cfg.on_policy else {}
        save_rotating(run_dir, iteration, tree, meta, extra)

    columns = DIAYN_COLUMNS if diayn else HIERARCHICAL_COLUMNS if task else COLUMNS
    logger = MetricsLogger(run_dir, columns=columns, on_row=on_row)
    stack.callback(logger.close)
    per_iter = -(-cfg.collect_steps // (cfg.num_envs * per_transition))
    fault_at = int(os.environ.get(FAULT_ENV, "0") or 0)
    bar = tqdm(total=cfg.total_env_steps, initial=min(env_steps, cfg.total_env_steps), unit="step",
               disable=not cfg.progress, dynamic_ncols=True, mininterval=1.0)  # fmt: skip
    stack.callback(bar.close)
    start = time.time()
    row: dict[str, Any] = {}
    try:
        if not resume:
            if not cfg.on_policy and cfg.initial_collect_steps > 0:
                key, k = jax.random.split(key)
                initial = -(-cfg.initial_collect_steps // (cfg.num_envs * per_transition))
                traj = collector.collect(sac_state.actor, initial, k)
                buffer.add(**traj.as_dict())
                env_steps += len(traj.obs) * per_transition
                episodes += traj.episodes
                bar.update(len(traj.obs) * per_transition)
            save_checkpoint(0)
        while iteration == 0 or env_steps < cfg.total_env_steps:
            t0 = time.time()
            steps_before = env_steps
            iteration += 1
            key, k_col, k_agent, k_eval = jax.random.split(key, 4)
            traj = collector.collect(sac_state.actor, per_iter, k_col)
            buffer.add(**traj.as_dict())
            env_steps += len(traj.obs) * per_transition
            episodes += traj.episodes

            if phases.dynamics is not None:  # a task-reward method fits no skill model
                batches = buffer.sample(sample_rng, cfg.dynamics_steps, cfg.batch_size)
                if iteration == fault_at:
                    batches["next_obs"][:] = np.nan
                new_dyn, dinfo = phases.dynamics(dyn_state, sac_state.actor, batches)
            else:
                new_dyn, dinfo = dyn_state, {}
            if cfg.on_policy:  # rewards once over the iteration's transitions (spec section 4)
                data = buffer.contents()
                k_rew, k_upd = jax.random.split(k_agent)
                reward, rinfo = phases.rewards(new_dyn, data, k_rew)
                idx = buffer.sample_indices(sample_rng, cfg.agent_steps, cfg.batch_size)
                new_sac, ainfo = phases.agent_fixed(sac_state, data, reward, idx, k_upd)
                ainfo = {**ainfo, **rinfo}
            else:  # rewards recomputed for every batch
                batches = buffer.sample(sample_rng, cfg.agent_steps, cfg.batch_size)
                new_sac, ainfo = phases.agent(sac_state, new_dyn, batches, k_agent)
            infos = {k: float(v) for k, v in {**dinfo, **ainfo}.items()}
            _check_finite(iteration, infos, {
                f"{skill_name} parameters": getattr(new_dyn, "params", None),
                "actor parameters": new_sac.actor,
                "critic parameters": new_sac.critic, "temperature": new_sac.log_alpha})  # fmt: skip
            dyn_state, sac_state = new_dyn, new_sac
            if cfg.on_policy:
                buffer.clear()
            train_s = time.time() - t0  # collection + updates; evaluation and checkpoints excluded

            row = {"iteration": iteration, "env_steps": env_steps, "episodes": episodes,
                   "nonfinite_resets": traj.nonfinite_resets, **infos,
                   "env_steps_per_s": len(traj.obs) * per_transition / max(train_s, 1e-9)}  # fmt: skip
            last = env_steps >= cfg.total_env_steps
            if (cfg.eval_every and iteration % cfg.eval_every == 0) or last:
                row.update(evaluate("final" if last else iteration, k_eval))
            logger.log(row)
            if iteration % cfg.checkpoint_every == 0 or last:
                save_checkpoint(iteration)
            if cfg.keep_every and env_steps // cfg.keep_every > steps_before // cfg.keep_every:
                save_checkpoint(iteration, kept=True)
            bar.update(len(traj.obs) * per_transition)
            if task:
                bar.set_postfix(r=f"{row['task_reward']:.1f}", alpha=f"{row['alpha']:.3f}")
            else:
                loss = row["discriminator_loss"] if diayn else row["dynamics_nll"]
                bar.set_postfix(r=f"{row['intrinsic_reward']:.2f}", nll=f"{loss:.2f}",
                                alpha=f"{row['alpha']:.3f}")  # fmt: skip
    except NumericsError as e:
        good = list_checkpoints(run_dir)
        last_good = good[0] if good else "none"
        raise NumericsError(f"{e}; run stopped, last good checkpoint: {last_good}") from None

    if not row and (run_dir / "summary.json").is_file():  # resumed a run that had already finished
        return json.loads((run_dir / "summary.json").read_text())
    summary = {
        "env": cfg.env,
        "env_steps": env_steps,
        "iterations": iteration,
        "episodes": episodes,
        **({} if task else {"eval_skills": len(eval_skills)}),
        "seconds": round(time.time() - start, 1),
        **({"goal": list(parse_goal(cfg.goal)), "skills_run": cfg.skills_run} if cfg.goal
           else {"goal_reward": cfg.goal_reward, "goal_range": cfg.goal_range} if task else {
            "final_intrinsic_reward": row.get("intrinsic_reward"),
            "max_intrinsic_reward": (float(np.log(cfg.skill_dim)) if prior.discrete else
                                     None if diayn else float(np.log(cfg.num_alt_skills + 1)))}),
        **{k: row[k] for k in ("eval_reward", "eval_distinctness", "eval_prediction_error",
                               "eval_delta", "eval_success", "eval_final_distance") if k in row},
    }  # fmt: skip
    (run_dir / "summary.json").write_text(json.dumps(summary, indent=2))
    return summary
