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

The loop never names a method (docs/architecture.md): it asks the run's ``Method``
(``dads.method.method_for(cfg)``) for its environment, models, reward, evaluation, metric columns
and summary. DADS's reward comes from its skill dynamics, DIAYN's from its discriminator
(``dads.methods.diayn``); a task-reward method (the meta-controller of
``dads.methods.hierarchical``, GCRL) fits no skill model, so phase 2 is skipped and SAC learns
from the environment rewards stored at collection. A method with its own loop (MBRL) is handed
to it by ``train``.
"""

from __future__ import annotations

import contextlib
import shutil
import time
from collections.abc import Callable
from dataclasses import asdict, replace
from pathlib import Path
from typing import Any, NamedTuple

import jax
import jax.numpy as jnp
import numpy as np
from tqdm import tqdm

from dads import checkpoint
from dads.collect import Collector
from dads.config import TrainConfig
from dads.envs import make_env
from dads.errors import NumericsError
from dads.method import Method, method_for
from dads.metrics import MetricsLogger, whole_rows
from dads.networks import tanh_gaussian_log_prob_of_action
from dads.replay import ReplayBuffer
from dads.run_dir import (
    FlatStop,
    check_finite,
    finish,
    passes_keep,
    prepare_run_dir,
    read_summary,
    record_resume,
    resume_at,
    save_kept,
    save_rotating,
    stop_on_signals,
    write_json,
)
from dads.run_files import load_config_file
from dads.runs import Models, list_checkpoints, load_latest, spec_to_json
from dads.sac import SACBatch
from dads.skill_dynamics import importance_weights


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
    """The jitted update phases of an iteration; the reward is the method's
    (``Method.make_rewards``: the skill model's intrinsic reward, or the task's stored reward).
    ``reward_block_rows``: how a DADS reward's alternatives are blocked (``skill_rewards``'s
    ``block_rows``; None: by backend)."""
    cfg, spec, sac = models.cfg, models.spec, models.sac
    model = models.skill_model
    make_rewards = method_for(cfg).make_rewards
    local = jnp.asarray(spec.local_dims, int)
    if make_rewards is None:  # a task-reward method: the environment's reward, stored at collection
        def rewards(skill_state, b, key):
            return b["reward"], {"task_reward": jnp.mean(b["reward"])}
    else:
        rewards = make_rewards(models, reward_block_rows)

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

    dynamics = None if make_rewards is None else jax.jit(dynamics_phase)
    return Phases(dynamics, jax.jit(agent_phase), jax.jit(rewards), jax.jit(agent_fixed_phase))


EVAL_SUMMARY = ("eval_reward", "eval_distinctness", "eval_prediction_error", "eval_delta", "eval_success",
                "eval_final_distance", "eval_coverage", "eval_speed")
"""The evaluation metrics of the last row that summary.json repeats (those the method has)."""

def train(cfg: TrainConfig, resume: bool = False, on_row: Callable[[dict], None] | None = None
          ) -> dict[str, Any]:  # fmt: skip
    """Train a run as ``cfg`` says.

    A method with its own loop (``Method.train``, e.g. MBRL: no SAC) is trained by it, sharing the
    run directory, checkpoints, replay and metrics.

    Args:
        cfg: the resolved configuration; ``cfg.run_dir`` is the run directory.
        resume: continue the run in ``cfg.run_dir`` from its newest good checkpoint.
        on_row: called with every metrics row once it is written (``dads sweep`` reports them to
            Ray Tune).

    Returns:
        The run's summary, also written to summary.json.
    """
    method = method_for(cfg)
    if method.train is not None:
        return method.train(cfg, resume, on_row)
    cfg.validate()
    with contextlib.ExitStack() as stack:
        return _train(cfg, method, resume, stack, on_row)


def run_state(cfg: TrainConfig) -> str:
    """Where the run of ``cfg`` stands against its budget: ``"finished"`` (its summary has
    ``cfg.total_env_steps`` or more, or its evaluations are flat by ``cfg.stop_when_flat``),
    ``"resumable"`` (it has a checkpoint) or ``"new"`` (no run,
    or one killed before its first checkpoint)."""
    run_dir = Path(cfg.run_dir)
    summary = read_summary(run_dir)  # a damaged one counts as none (one warning)
    done = summary is not None and summary["env_steps"]
    if done and done >= cfg.total_env_steps:
        return "finished"
    if done and FlatStop(cfg, method_for(cfg).flat_metric, run_dir, resumed=True).flat:  # short of it, flat
        return "finished"
    return "resumable" if list_checkpoints(run_dir) else "new"


def train_to_budget(cfg: TrainConfig, on_row: Callable[[dict], None] | None = None) -> tuple[str, dict]:
    """Bring the run of ``cfg`` to ``cfg.total_env_steps`` from wherever it stands (``run_state``):
    finished: nothing is trained; resumable: from its newest good checkpoint, with its own
    config.json and this budget (and ``stop_when_flat``); new: from scratch (a run killed before
    its first checkpoint is cleared first). Returns (the state it was in, the run's summary)."""
    run_dir = Path(cfg.run_dir)
    state = run_state(cfg)
    if state == "finished":
        return state, read_summary(run_dir)
    if state == "resumable":
        saved = load_config_file(run_dir / "config.json")
        resumed = replace(saved, total_env_steps=cfg.total_env_steps, stop_when_flat=cfg.stop_when_flat,
                          run_dir=cfg.run_dir)  # where it is now (it may have moved)
        return state, train(resumed, resume=True, on_row=on_row)
    if run_dir.exists():
        shutil.rmtree(run_dir)
    return state, train(cfg.validate(), on_row=on_row)


def _train(cfg: TrainConfig, method: Method, resume: bool, stack: contextlib.ExitStack,
           on_row: Callable[[dict], None] | None = None) -> dict[str, Any]:  # fmt: skip
    """The loop of every SAC method: collect, fit the skill model, compute rewards, update the
    agent, evaluate, checkpoint (module docstring); what differs by method comes from ``method``."""
    venv, spec = (method.make_env or make_env)(cfg)
    stack.callback(venv.close)
    run_dir, lock, resume, changes = prepare_run_dir(cfg, resume)
    stack.callback(lock.close)
    stop = stack.enter_context(stop_on_signals(method.command))  # SIGINT/SIGTERM: a checkpoint, then exit
    models = method.build_models(cfg, spec)
    sac, prior = models.sac, models.prior
    phases = make_phases(models)
    per_transition = method.steps_per_transition(cfg)  # env steps behind a stored transition
    buffer = ReplayBuffer(cfg.buffer_size if not cfg.on_policy else max(cfg.collect_steps + cfg.num_envs, 1),
                          spec.obs_dim, prior.dim, spec.act_dim)  # fmt: skip
    collector = Collector(venv, spec, prior, sac.act, seed=cfg.seed, resample_prob=cfg.resample_prob,
                          resample_min_steps=cfg.resample_min_steps)  # fmt: skip
    sample_rng = np.random.default_rng(cfg.seed + 1)
    evaluate = method.make_evaluator(models, run_dir, stack)

    if resume:
        tree, meta, extra = load_latest(models, run_dir, whole_rows(run_dir))  # nothing written before
        sac_state, skill_state, key = tree["sac"], tree.get(models.skill_key), tree["key"]
        iteration, env_steps, episodes = meta["iteration"], meta["env_steps"], meta["episodes"]
        collector.rng.bit_generator.state = meta["rng"]["collector"]
        sample_rng.bit_generator.state = meta["rng"]["sample"]
        if extra:
            buffer.load_state_dict({k[len("replay/"):]: v for k, v in extra.items()})
        resume_at(run_dir, iteration, list(method.columns), env_steps)
        record_resume(run_dir, iteration, env_steps, changes)
    else:
        state = models.init_fast(jax.random.PRNGKey(cfg.seed))  # the same numbers as op-by-op init (tested)
        sac_state, skill_state, key = state["sac"], state.get(models.skill_key), state["key"]
        iteration = env_steps = episodes = 0
    flat = FlatStop(cfg, method.flat_metric, run_dir, resume)  # --stop-when-flat
    checkpoint.atomic_write_bytes(run_dir / "config.json", lambda f: f.write(cfg.to_json().encode()))
    write_json(run_dir / "env_spec.json", spec_to_json(spec))

    def save_checkpoint(iteration: int, kept: bool = False) -> None:
        logger.sync()  # the rows on disk are never older than a checkpoint
        tree = {"sac": sac_state, "key": key}
        if models.skill_key:
            tree[models.skill_key] = skill_state
        meta = {"config": asdict(cfg), "iteration": iteration, "env_steps": env_steps,
                "episodes": episodes, "env_spec": spec_to_json(spec),
                "rng": {"collector": collector.rng.bit_generator.state,
                        "sample": sample_rng.bit_generator.state}}  # fmt: skip
        if kept:  # --keep-every: outside the rotation, without the replay buffer
            save_kept(run_dir, iteration, tree, meta)
            return
        extra = {f"replay/{k}": v for k, v in buffer.state_dict().items()} if not cfg.on_policy else {}
        save_rotating(run_dir, iteration, tree, meta, extra)

    def collect(steps: int, k: jax.Array):
        nonlocal env_steps, episodes
        traj = collector.collect(sac_state.actor, -(-steps // (cfg.num_envs * per_transition)), k)
        buffer.add(**traj.as_dict())
        env_steps += len(traj.obs) * per_transition
        episodes += traj.episodes
        bar.update(min(len(traj.obs) * per_transition, max(bar.total - bar.n, 0)))  # ends at the budget
        return traj

    logger = MetricsLogger(run_dir, columns=list(method.columns), on_row=on_row)
    stack.callback(logger.close)
    bar = tqdm(total=cfg.total_env_steps, initial=min(env_steps, cfg.total_env_steps), unit="step",
               disable=not cfg.progress, dynamic_ncols=True, mininterval=1.0)  # fmt: skip
    stack.callback(bar.close)
    start = time.time()
    row: dict[str, Any] = {}
    last_eval: dict[str, Any] = {}  # the progress bar shows the last evaluation's numbers until the next
    try:
        if not resume:
            if not cfg.on_policy and cfg.initial_collect_steps > 0:
                key, k = jax.random.split(key)
                collect(cfg.initial_collect_steps, k)
            save_checkpoint(0)
            stop.check(cfg.run_dir, 0, None)
        while (iteration == 0 or env_steps < cfg.total_env_steps) and not flat.flat:
            t0, steps_before = time.time(), env_steps
            iteration += 1
            key, k_col, k_agent, k_eval = jax.random.split(key, 4)
            traj = collect(cfg.collect_steps, k_col)  # 1. collect
            if phases.dynamics is not None:  # 2. fit the skill model (a task-reward method has none)
                batches = buffer.sample(sample_rng, cfg.dynamics_steps, cfg.batch_size)
                new_skill, dinfo = phases.dynamics(skill_state, sac_state.actor, batches)
            else:
                new_skill, dinfo = skill_state, {}
            if cfg.on_policy:  # 3-4. rewards once over the iteration's transitions (spec section 4)
                data = buffer.contents()
                k_rew, k_upd = jax.random.split(k_agent)
                reward, rinfo = phases.rewards(new_skill, data, k_rew)
                idx = buffer.sample_indices(sample_rng, cfg.agent_steps, cfg.batch_size)
                new_sac, ainfo = phases.agent_fixed(sac_state, data, reward, idx, k_upd)
                ainfo = {**ainfo, **rinfo}
            else:  # 3-4. rewards recomputed for every SAC batch
                batches = buffer.sample(sample_rng, cfg.agent_steps, cfg.batch_size)
                new_sac, ainfo = phases.agent(sac_state, new_skill, batches, k_agent)
            infos = {k: float(v) for k, v in {**dinfo, **ainfo}.items()}
            check_finite(iteration, infos, {
                f"{method.skill_model_name} parameters": getattr(new_skill, "params", None),
                "actor parameters": new_sac.actor,
                "critic parameters": new_sac.critic, "temperature": new_sac.log_alpha})  # fmt: skip
            skill_state, sac_state = new_skill, new_sac
            if cfg.on_policy:
                buffer.clear()
            train_s = time.time() - t0  # collection + updates; evaluation and checkpoints excluded

            row = {"iteration": iteration, "env_steps": env_steps, "episodes": episodes,
                   "nonfinite_resets": traj.nonfinite_resets, **infos,
                   "env_steps_per_s": len(traj.obs) * per_transition / max(train_s, 1e-9)}  # fmt: skip
            last = env_steps >= cfg.total_env_steps
            if (cfg.eval_every and iteration % cfg.eval_every == 0) or last:  # 5. evaluate
                name = "final" if last else f"{iteration:06d}"
                row.update(evaluate(name, sac_state, skill_state, k_eval, env_steps))
                last = flat.add(row) or last  # flat: the run ends here, as at its budget
            logger.log(row)
            saved = iteration % cfg.checkpoint_every == 0 or last
            if saved and not last and collector.nonfinite_streak.any():
                saved = False  # an env mid-fault: the rotation keeps the checkpoints from before it
            if saved:  # 6. checkpoint
                save_checkpoint(iteration)
            if passes_keep(cfg, steps_before, env_steps):
                save_checkpoint(iteration, kept=True)
            last_eval.update({k: v for k, v in row.items() if k.startswith("eval_")})
            bar.set_postfix(method.progress({**last_eval, **row}))
            if not last:  # a signal in the last iteration lets the run finish
                stop.check(cfg.run_dir, iteration, None if saved else lambda i=iteration: save_checkpoint(i))
    except NumericsError as e:
        good = list_checkpoints(run_dir)
        last_good = good[0] if good else "none"
        raise NumericsError(f"{e}; run stopped, last good checkpoint: {last_good}") from None

    def summary_of(row: dict[str, Any]) -> dict[str, Any]:
        return {"env": cfg.env, "env_steps": env_steps, "iterations": iteration, "episodes": episodes,
                "seconds": round(time.time() - start, 1), **method.summary(cfg, models, row),
                **{k: row[k] for k in EVAL_SUMMARY if k in row},
                **({"stopped_flat": True} if flat.flat else {})}

    # resumed a finished run: its summary, or rebuilt from its last metrics row if the process died first
    return finish(run_dir, iteration, row, summary_of)
