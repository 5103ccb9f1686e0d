"""The run loop: one skeleton for every training loop (the SAC methods' of ``dads.trainer`` and
MBRL's of ``dads.methods.mbrl``), with what a method does in one iteration plugged in as a
``Loop``.

The skeleton owns what every run does the same way: the run directory (checked and locked),
SIGINT/SIGTERM (a checkpoint, then a clean exit), starting fresh or from the newest good
checkpoint, config.json and env_spec.json, metrics.csv, the progress bar, the training-time
evaluation every ``eval_every`` iterations and at the end, ``--stop-when-flat``, the checkpoint
rotation, ``--keep-every`` and summary.json. The run's position is an explicit value,
``LoopState``: the counters and the tree a checkpoint holds (learner states and the JAX key);
one iteration is a function ``iterate(state) -> (state, row, eval_key)`` of it.

What the skeleton keeps between iterations besides ``LoopState`` is the method's machinery: its
environments, collector, replay buffer and numpy generators (their states are saved with every
checkpoint from ``Loop.rngs`` and ``Loop.buffer``).
"""

from __future__ import annotations

import contextlib
import time
from collections.abc import Callable, Sequence
from dataclasses import asdict, dataclass, field, replace
from typing import Any

import jax
import numpy as np
from tqdm import tqdm

from dads import checkpoint
from dads.config import TrainConfig
from dads.errors import NumericsError
from dads.metrics import MetricsLogger, whole_rows
from dads.replay import ReplayBuffer
from dads.run_dir import (
    FlatStop,
    StopFlag,
    finish,
    passes_keep,
    prepare_run_dir,
    record_resume,
    resume_at,
    save_kept,
    save_rotating,
    stop_on_signals,
    write_json,
)
from dads.runs import Models, list_checkpoints, load_latest, spec_to_json


@dataclass(frozen=True)
class LoopState:
    """Where a run stands: what the loop carries from one iteration to the next."""

    iteration: int
    """Iterations trained (0 before the first)."""
    env_steps: int
    """Environment steps collected."""
    episodes: int
    """Episodes ended."""
    tree: dict[str, Any]
    """What a checkpoint holds: the learner states by checkpoint key (``Models.init``'s) and the
    JAX key ``"key"``."""

    def collected(self, env_steps: int, episodes: int) -> LoopState:
        """This state after collecting ``env_steps`` environment steps that ended ``episodes``."""
        return replace(self, env_steps=self.env_steps + env_steps, episodes=self.episodes + episodes)


def _no_initial(state: LoopState) -> LoopState:
    return state


def _nothing() -> None:
    return None


def _always() -> bool:
    return True


@dataclass
class Loop:
    """A method's part of the run loop (module docstring)."""

    models: Models
    columns: Sequence[str]
    """Its metrics.csv columns."""
    iterate: Callable[[LoopState], tuple[LoopState, dict[str, Any], jax.Array]]
    """One iteration: ``state -> (state after it, its metrics row, the key of its evaluation)``. The
    row holds the method's columns; the skeleton adds ``iteration``, ``env_steps``, ``episodes``
    and ``env_steps_per_s`` (the iteration's steps over its wall-clock time)."""
    evaluate: Callable[[LoopState, str, jax.Array], dict[str, Any]]
    """The training-time evaluation: ``(state, name, key) -> its metrics`` (``name``: "final" at the
    end, else the iteration, zero-padded: its plots' names)."""
    summary: Callable[[dict[str, Any]], dict[str, Any]]
    """The method's fields of summary.json from the last row."""
    rngs: dict[str, np.random.Generator]
    """The numpy generators whose states every checkpoint saves and a resume restores."""
    initial: Callable[[LoopState], LoopState] = _no_initial
    """What a new run does before checkpoint 0 (off-policy: the initial collection)."""
    started: Callable[[], None] = _nothing
    """Called once before the first iteration of this process, new run or resumed."""
    buffer: ReplayBuffer | None = None
    """The replay buffer the rotating checkpoints save (None: none, e.g. on-policy)."""
    may_checkpoint: Callable[[], bool] = _always
    """False while a periodic checkpoint would capture a fault (an env mid-fault): it waits."""
    progress: Callable[[dict[str, Any]], dict[str, str]] = field(default=lambda row: {})
    """The progress bar's fields from the last row (with the last evaluation's numbers)."""


Build = Callable[[Any, Any, Any, contextlib.ExitStack], Loop]
"""``(venv, spec, run_dir, stack) -> Loop``: a method's loop over the environments ``venv``."""


def run(cfg: TrainConfig, resume: bool, build: Build, make_env: Callable, command: str, flat_metric: str,
        on_row: Callable[[dict], None] | None = None) -> dict[str, Any]:  # fmt: skip
    """Train the run of ``cfg`` to its budget with the loop ``build`` makes (module docstring).

    Args:
        cfg: the validated configuration; ``cfg.run_dir`` is the run directory.
        resume: continue from the newest good checkpoint.
        build: the method's loop (``Build``), made once the run directory is locked.
        make_env: ``(cfg) -> (venv, spec)``, the method's environments.
        command: the subcommand that resumes the run (the line a signal prints).
        flat_metric: the column ``--stop-when-flat`` watches.
        on_row: called with every metrics row once it is written.

    Returns:
        The run's summary, also written to summary.json.
    """
    with contextlib.ExitStack() as stack:
        venv, spec = make_env(cfg)
        stack.callback(venv.close)
        run_dir, lock, resume, changes = prepare_run_dir(cfg, resume)
        stack.callback(lock.close)
        stop = stack.enter_context(stop_on_signals(command))  # SIGINT/SIGTERM: a checkpoint, then exit
        loop = build(venv, spec, run_dir, stack)
        state = _resumed(cfg, loop, run_dir, changes) if resume else _fresh(cfg, loop)
        flat = FlatStop(cfg, flat_metric, run_dir, resume)  # --stop-when-flat
        checkpoint.atomic_write_bytes(run_dir / "config.json", lambda f: f.write(cfg.to_json().encode()))
        write_json(run_dir / "env_spec.json", spec_to_json(spec))
        logger = MetricsLogger(run_dir, columns=list(loop.columns), on_row=on_row)
        stack.callback(logger.close)
        bar = tqdm(total=cfg.total_env_steps, initial=min(state.env_steps, cfg.total_env_steps), unit="step",
                   disable=not cfg.progress, dynamic_ncols=True, mininterval=1.0)  # fmt: skip
        stack.callback(bar.close)
        runner = _Runner(cfg, loop, run_dir, logger, bar, stop, flat)
        start = time.time()
        try:
            state, row = runner.train(state, fresh=not resume)
        except NumericsError as e:
            good = list_checkpoints(run_dir)
            last_good = good[0] if good else "none"
            raise NumericsError(f"{e}; run stopped, last good checkpoint: {last_good}") from None

        def summary_of(row: dict[str, Any]) -> dict[str, Any]:
            return {"env": cfg.env, "env_steps": state.env_steps, "iterations": state.iteration,
                    "episodes": state.episodes, "seconds": round(time.time() - start, 1), **loop.summary(row),
                    **({"stopped_flat": True} if flat.flat else {})}  # fmt: skip

        # resumed a finished run: its summary, or rebuilt from its last metrics row if the process died first
        return finish(run_dir, state.iteration, row, summary_of)


def _fresh(cfg: TrainConfig, loop: Loop) -> LoopState:
    """A new run's state: the models' initialisation from the run's seed."""
    tree = loop.models.init_fast(jax.random.PRNGKey(cfg.seed))  # the same numbers as op-by-op init (tested)
    return LoopState(0, 0, 0, dict(tree))


def _resumed(cfg: TrainConfig, loop: Loop, run_dir, changes: dict[str, Any]) -> LoopState:
    """The state of the newest good checkpoint, its generators and replay restored."""
    tree, meta, extra = load_latest(loop.models, run_dir, whole_rows(run_dir))  # nothing written before
    for name, rng in loop.rngs.items():
        rng.bit_generator.state = meta["rng"][name]
    if extra and loop.buffer is not None:
        loop.buffer.load_state_dict({k[len("replay/"):]: v for k, v in extra.items()})
    state = LoopState(meta["iteration"], meta["env_steps"], meta["episodes"], dict(tree))
    resume_at(run_dir, state.iteration, list(loop.columns), state.env_steps)
    record_resume(run_dir, state.iteration, state.env_steps, changes)
    return state


@dataclass
class _Runner:
    """The skeleton's machinery for one process: what it writes to and listens to."""

    cfg: TrainConfig
    loop: Loop
    run_dir: Any
    logger: MetricsLogger
    bar: Any
    stop: StopFlag
    flat: FlatStop
    last_eval: dict[str, Any] = field(default_factory=dict)
    """The progress bar shows the last evaluation's numbers until the next."""

    def train(self, state: LoopState, fresh: bool) -> tuple[LoopState, dict[str, Any]]:
        """From ``state`` to the budget (or flat); returns the last state and row ({} if none)."""
        if fresh:
            after = self.loop.initial(state)
            self._advance_bar(before=state, after=after)
            state = after
            self.save(state)
            self.stop.check(self.cfg.run_dir, 0, None)
        self.loop.started()
        row: dict[str, Any] = {}
        while (state.iteration == 0 or state.env_steps < self.cfg.total_env_steps) and not self.flat.flat:
            state, row = self.step(state)
        return state, row

    def step(self, before: LoopState) -> tuple[LoopState, dict[str, Any]]:
        """One iteration, its evaluation when due, its row and its checkpoints."""
        cfg = self.cfg
        t0 = time.time()
        state, own, k_eval = self.loop.iterate(before)
        train_s = time.time() - t0  # collection + updates; evaluation and checkpoints excluded
        steps = state.env_steps - before.env_steps
        row = {"iteration": state.iteration, "env_steps": state.env_steps, "episodes": state.episodes, **own,
               "env_steps_per_s": steps / max(train_s, 1e-9)}  # fmt: skip
        self._advance_bar(before=before, after=state)
        last = state.env_steps >= cfg.total_env_steps
        if (cfg.eval_every and state.iteration % cfg.eval_every == 0) or last:
            row.update(self.loop.evaluate(state, "final" if last else f"{state.iteration:06d}", k_eval))
            last = self.flat.add(row) or last  # flat: the run ends here, as at its budget
        self.logger.log(row)
        saved = state.iteration % cfg.checkpoint_every == 0 or last
        if saved and not last and not self.loop.may_checkpoint():
            saved = False  # an env mid-fault: the rotation keeps the checkpoints from before it
        if saved:
            self.save(state)
        if passes_keep(cfg, before.env_steps, state.env_steps):
            self.save(state, kept=True)
        self.last_eval.update({k: v for k, v in row.items() if k.startswith("eval_")})
        self.bar.set_postfix(self.loop.progress({**self.last_eval, **row}))
        if not last:  # a signal in the last iteration lets the run finish
            self.stop.check(cfg.run_dir, state.iteration, None if saved else lambda: self.save(state))
        return state, row

    def save(self, state: LoopState, kept: bool = False) -> None:
        """A checkpoint of ``state``: rotating (with the replay buffer) or kept (``--keep-every``,
        outside the rotation, without it)."""
        self.logger.sync()  # the rows on disk are never older than a checkpoint
        meta = {"config": asdict(self.cfg), "iteration": state.iteration, "env_steps": state.env_steps,
                "episodes": state.episodes, "env_spec": spec_to_json(self.loop.models.spec),
                "rng": {name: rng.bit_generator.state for name, rng in self.loop.rngs.items()}}  # fmt: skip
        if kept:
            save_kept(self.run_dir, state.iteration, state.tree, meta)
            return
        buffer = self.loop.buffer
        extra = {f"replay/{k}": v for k, v in buffer.state_dict().items()} if buffer is not None else {}
        save_rotating(self.run_dir, state.iteration, state.tree, meta, extra)

    def _advance_bar(self, before: LoopState, after: LoopState) -> None:
        steps = after.env_steps - before.env_steps
        self.bar.update(min(steps, max(self.bar.total - self.bar.n, 0)))  # ends at the budget
