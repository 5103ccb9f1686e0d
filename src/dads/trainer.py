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

Both update phases are single jitted ``lax.scan`` calls over pre-sampled batches. One iteration
is ``SACLoop.iterate``, a function of the explicit loop state (``dads.run_loop.LoopState``); the
skeleton around it (resume, evaluation, checkpoints, metrics, signals, the summary) is
``dads.run_loop.run``, which MBRL's loop shares.

The loop never names a method (docs/architecture.md): it asks the run's ``Method``
(``dads.method.method_for(cfg)``) for its environment, models, reward, evaluation, metric columns
and summary. DADS's reward comes from its skill dynamics, DIAYN's from its discriminator
(``dads.methods.diayn``); a task-reward method (the meta-controller of
``dads.methods.hierarchical``, GCRL) fits no skill model, so phase 2 is skipped and SAC learns
from the environment rewards stored at collection. A method with its own iteration (MBRL: no
SAC) is handed to its ``Method.train`` by ``train``.
"""

from __future__ import annotations

import contextlib
import shutil
from collections.abc import Callable
from dataclasses import replace
from pathlib import Path
from typing import Any, NamedTuple

import jax
import jax.numpy as jnp
import numpy as np

from dads import run_loop
from dads.collect import Collector
from dads.config import TrainConfig
from dads.envs import make_env
from dads.method import Method, method_for
from dads.networks import tanh_gaussian_log_prob_of_action
from dads.replay import ReplayBuffer
from dads.run_dir import FlatStop, check_finite, read_summary
from dads.run_files import load_config_file
from dads.run_loop import Loop, LoopState
from dads.runs import Models, list_checkpoints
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

    def build(venv, spec, run_dir, stack):
        return SACLoop(cfg, method, venv, spec, run_dir, stack).loop()

    return run_loop.run(cfg, resume, build, method.make_env or make_env, method.command, method.flat_metric,
                        on_row)  # fmt: skip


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


class SACLoop:
    """One iteration of every SAC method (module docstring) as the run loop's ``Loop``
    (``dads.run_loop``): its machinery (models, update phases, collector, replay, generators,
    evaluator) is built once; the loop state is the explicit ``LoopState`` each call takes and
    returns."""

    def __init__(self, cfg: TrainConfig, method: Method, venv, spec, run_dir: Path,
                 stack: contextlib.ExitStack):  # fmt: skip
        self.cfg, self.method = cfg, method
        self.models = models = method.build_models(cfg, spec)
        self.phases = make_phases(models)
        self.per_transition = method.steps_per_transition(cfg)  # env steps behind a stored transition
        capacity = cfg.buffer_size if not cfg.on_policy else max(cfg.collect_steps + cfg.num_envs, 1)
        self.buffer = ReplayBuffer(capacity, spec.obs_dim, models.prior.dim, spec.act_dim)
        self.collector = Collector(venv, spec, models.prior, models.sac.act, seed=cfg.seed,
                                   resample_prob=cfg.resample_prob, resample_min_steps=cfg.resample_min_steps)
        self.sample_rng = np.random.default_rng(cfg.seed + 1)
        self.evaluator = method.make_evaluator(models, run_dir, stack)

    def loop(self) -> Loop:
        """This method's part of the run loop."""
        method = self.method
        return Loop(self.models, method.columns, self.iterate, self.evaluate, self.summary,
                    {"collector": self.collector.rng, "sample": self.sample_rng}, initial=self.initial,
                    buffer=None if self.cfg.on_policy else self.buffer,
                    may_checkpoint=lambda: not self.collector.nonfinite_streak.any(),
                    progress=method.progress)  # fmt: skip

    def collect(self, state: LoopState, steps: int, key: jax.Array):
        """Collect ``steps`` environment steps into the buffer: (state after, trajectory)."""
        per_env = -(-steps // (self.cfg.num_envs * self.per_transition))
        traj = self.collector.collect(state.tree["sac"].actor, per_env, key)
        self.buffer.add(**traj.as_dict())
        return state.collected(len(traj.obs) * self.per_transition, traj.episodes), traj

    def initial(self, state: LoopState) -> LoopState:
        """Off-policy: ``initial_collect_steps`` with the untrained policy."""
        if self.cfg.on_policy or self.cfg.initial_collect_steps <= 0:
            return state
        key, k = jax.random.split(state.tree["key"])
        state = replace(state, tree={**state.tree, "key": key})
        return self.collect(state, self.cfg.initial_collect_steps, k)[0]

    def iterate(self, state: LoopState) -> tuple[LoopState, dict[str, Any], jax.Array]:
        """Collect, fit the skill model, compute rewards, update the agent."""
        cfg, phases, buffer, skill_key = self.cfg, self.phases, self.buffer, self.models.skill_key
        key, k_col, k_agent, k_eval = jax.random.split(state.tree["key"], 4)
        sac_state, skill_state = state.tree["sac"], state.tree.get(skill_key)
        state, traj = self.collect(state, cfg.collect_steps, k_col)  # 1. collect
        if phases.dynamics is not None:  # 2. fit the skill model (a task-reward method has none)
            batches = buffer.sample(self.sample_rng, cfg.dynamics_steps, cfg.batch_size)
            skill_state, dinfo = phases.dynamics(skill_state, sac_state.actor, batches)
        else:
            dinfo = {}
        if cfg.on_policy:  # 3-4. rewards once over the iteration's transitions (spec section 4)
            data = buffer.contents()
            k_rew, k_upd = jax.random.split(k_agent)
            reward, rinfo = phases.rewards(skill_state, data, k_rew)
            idx = buffer.sample_indices(self.sample_rng, cfg.agent_steps, cfg.batch_size)
            sac_state, ainfo = phases.agent_fixed(sac_state, data, reward, idx, k_upd)
            ainfo = {**ainfo, **rinfo}
        else:  # 3-4. rewards recomputed for every SAC batch
            batches = buffer.sample(self.sample_rng, cfg.agent_steps, cfg.batch_size)
            sac_state, ainfo = phases.agent(sac_state, skill_state, batches, k_agent)
        infos = {k: float(v) for k, v in {**dinfo, **ainfo}.items()}
        check_finite(state.iteration + 1, infos, {
            f"{self.method.skill_model_name} parameters": getattr(skill_state, "params", None),
            "actor parameters": sac_state.actor,
            "critic parameters": sac_state.critic, "temperature": sac_state.log_alpha})  # fmt: skip
        if cfg.on_policy:
            buffer.clear()
        tree = {**state.tree, "sac": sac_state, "key": key}
        if skill_key:
            tree[skill_key] = skill_state
        row = {"nonfinite_resets": traj.nonfinite_resets, **infos}
        return replace(state, iteration=state.iteration + 1, tree=tree), row, k_eval

    def evaluate(self, state: LoopState, name: str, key: jax.Array) -> dict[str, Any]:
        """The method's training-time evaluation of ``state``."""
        return self.evaluator(name, state.tree["sac"], state.tree.get(self.models.skill_key), key,
                              state.env_steps)  # fmt: skip

    def summary(self, row: dict[str, Any]) -> dict[str, Any]:
        """The method's fields of summary.json and the last evaluation's (``EVAL_SUMMARY``)."""
        own = self.method.summary(self.cfg, self.models, row)
        return {**own, **{k: row[k] for k in EVAL_SUMMARY if k in row}}
