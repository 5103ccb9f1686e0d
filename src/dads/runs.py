"""The run directory: where a training run keeps everything, and how to load it back.

    RUN/config.json          resolved TrainConfig
    RUN/metrics.csv          one row per iteration (see dads.metrics for the columns)
    RUN/tb/                  TensorBoard events (the same scalars as metrics.csv)
    RUN/checkpoints/         ckpt_<iteration>.npz: SAC + skill dynamics + counters (+ replay)
    RUN/checkpoints/kept/    ckpt_<iteration>.npz kept along the run (--keep-every), no replay
    RUN/plots/               traces_final.png, and traces_<iteration>.png every --eval-every
                             iterations: x-y traces of eval skills
    RUN/summary.json         final skill-quality numbers and timing

An *exported* run (``export_run``; what ``pretrained/`` holds) has config.json, env_spec.json,
metrics.csv and ``model.npz`` in place of checkpoints/: the policy's and the skill dynamics'
parameters only (no critics, optimiser states or replay), enough to plan and analyse but not to
resume training. Loaded, the states it does not store are zeros (the critics, their targets, the
temperature's log, the Adam states, which are then what a fresh Adam starts from): nothing that
plans or analyses reads them, and building them from the shapes compiles nothing.
"""

from __future__ import annotations

import functools
import json
import re
import shutil
import uuid
import warnings
from collections.abc import Callable
from dataclasses import dataclass, fields
from pathlib import Path
from typing import Any

import jax
import numpy as np

from dads import checkpoint, safe_io
from dads.config import ConfigError, TrainConfig
from dads.envs import EnvSpec
from dads.jsonio import dumps
from dads.method import method_for
from dads.metrics import MAX_METRICS_BYTES, truncate_metrics
from dads.run_files import MAX_FILE_BYTES, holds_run, load_config_file, load_env_spec_file
from dads.sac import SAC, SACState
from dads.skill_dynamics import SkillDynamics
from dads.skills import SkillPrior

CKPT_RE = re.compile(r"ckpt_(\d+)\.npz$")
_checkpoints = checkpoint  # the module, under a name ``load_run``'s ``checkpoint`` argument leaves free


def checkpoint_dir(run_dir: Path) -> Path:
    return Path(run_dir) / "checkpoints"


def checkpoint_path(run_dir: Path, iteration: int) -> Path:
    return checkpoint_dir(run_dir) / f"ckpt_{iteration:06d}.npz"


def kept_dir(run_dir: Path) -> Path:
    """Where ``--keep-every`` keeps checkpoints along a run (outside the rotation)."""
    return checkpoint_dir(run_dir) / "kept"


def list_kept(run_dir: Path) -> list[Path]:
    """The kept checkpoints of a run (``--keep-every``), oldest first."""
    d = kept_dir(run_dir)
    found = [p for p in d.glob("ckpt_*.npz") if CKPT_RE.search(p.name)] if d.is_dir() else []
    return sorted(found, key=lambda p: int(CKPT_RE.search(p.name).group(1)))


def kept_at(run_dir: Path, env_steps: int) -> Path:
    """The first checkpoint kept along a run (``list_kept``) at or past ``env_steps`` env steps
    (read from each one's metadata, oldest first); ConfigError naming the kept ones if none is."""
    seen = []
    for path in list_kept(Path(run_dir)):
        steps = checkpoint.read_meta(path).get("env_steps", 0)
        if steps >= env_steps:
            return path
        seen.append(steps)
    kept = (f"those kept are at {', '.join(map(str, seen))}" if seen
            else "none is kept (dads train --keep-every)")  # fmt: skip
    raise ConfigError(f"{run_dir}: no checkpoint kept at or past {env_steps} env steps; {kept}")


def list_checkpoints(run_dir: Path) -> list[Path]:
    """Checkpoints of a run, newest first."""
    d = checkpoint_dir(run_dir)
    found = [p for p in d.glob("ckpt_*.npz") if CKPT_RE.search(p.name)] if d.is_dir() else []
    return sorted(found, key=lambda p: int(CKPT_RE.search(p.name).group(1)), reverse=True)


@dataclass
class Models:
    """The learned objects of a run, rebuilt from its config by its method
    (``Method.build_models``). ``skill_model`` is what the trainer fits before the agent and what
    the intrinsic reward comes from (the skill dynamics of DADS, the discriminator of DIAYN), the
    model a planner acts on (MBRL's ensemble), or None for a task-reward method (SAC on the
    environment's reward; a 0-dimensional ``prior`` when the policy takes no skill)."""

    cfg: TrainConfig
    spec: EnvSpec
    prior: SkillPrior
    sac: SAC | None
    """None for a method with no policy (MBRL: its planner acts on the model)."""
    skill_model: Any
    skill_key: str | None = "dynamics"
    """The skill model's name in checkpoints (None: no skill model)."""
    why_no_dynamics: str = ""
    """What the run is instead, when it has no skill dynamics (the refusal of ``dynamics``)."""

    @classmethod
    def build(cls, cfg: TrainConfig, spec: EnvSpec) -> Models:
        """The models of ``cfg``'s method (``Method.build_models``)."""
        return method_for(cfg).build_models(cfg, spec)

    @property
    def has_dynamics(self) -> bool:
        """Whether the run learned skill dynamics (to plan and predict with)."""
        return isinstance(self.skill_model, SkillDynamics)

    @property
    def dynamics(self) -> SkillDynamics:
        """The skill dynamics; other methods have none (ConfigError, one line)."""
        if not isinstance(self.skill_model, SkillDynamics):
            raise ConfigError(f"this is {self.why_no_dynamics or 'a run with no skill dynamics'}")
        return self.skill_model

    def init_fast(self, key: jax.Array) -> dict[str, Any]:
        """``init`` as one jitted program, what a new run starts from (the same numbers as the
        op-by-op ``init``, tested): one program, cached by JAX's persistent compilation cache,
        starts in milliseconds where the op-by-op initialisation takes seconds. Traced once per
        ``Models``: a second call with another key runs the same program (a new ``jax.jit`` of
        the bound method each call traced, lowered and compiled or loaded it again, ~1 s each)."""
        return self._init_program(key)

    @functools.cached_property
    def _init_program(self) -> Callable[[jax.Array], dict[str, Any]]:
        return jax.jit(self.init)

    def template(self) -> dict[str, Any]:
        """The structure, shapes and dtypes of ``init``'s tree (``jax.ShapeDtypeStruct`` leaves),
        traced, not compiled: what reading a checkpoint into this model needs. Loading a run thus
        compiles no initialisation (~5 s of XLA compilation of ~25 random draws on a cold start)."""
        return jax.eval_shape(self.init, jax.random.PRNGKey(0))

    def init(self, key: jax.Array) -> dict[str, Any]:
        k1, k2, k3 = jax.random.split(key, 3)
        if self.sac is None:
            return {self.skill_key: self.skill_model.init(k2), "key": k3}
        if self.skill_model is None:
            return {"sac": self.sac.init(k1), "key": k3}
        return {"sac": self.sac.init(k1), self.skill_key: self.skill_model.init(k2), "key": k3}


def spec_to_json(spec: EnvSpec) -> dict[str, Any]:
    return {"name": spec.name, "obs_dim": spec.obs_dim, "act_dim": spec.act_dim,
            "global_dims": list(spec.global_dims), "xy_dims": list(spec.xy_dims)}  # fmt: skip


RELIST = 5
"""How many times ``load_latest`` lists a run's checkpoints again when one vanished before it was
read (the rotation of a run still training deleted it)."""


def load_latest(models: Models, run_dir: Path, rows: set[int] | None = None):
    """(tree, meta, extra) of the newest checkpoint that loads; a corrupt one is skipped with a
    warning. A checkpoint that no longer exists when it is read was rotated away by the run still
    training: the checkpoints are listed again (up to ``RELIST`` times), without a warning.
    ``rows`` (a resume: ``metrics.whole_rows``): the checkpoints of iterations >= 1 without a whole
    metrics row are passed over (one line) while an older one has its row, so a torn last row is
    trained again. Raises CheckpointError when none loads."""
    template = None
    last_error = None
    for _ in range(RELIST + 1):
        paths = list_checkpoints(run_dir)
        if rows:
            def has_row(p: Path) -> bool:
                return int(CKPT_RE.search(p.name).group(1)) in rows | {0}

            while len(paths) > 1 and not has_row(paths[0]) and any(has_row(p) for p in paths[1:]):
                warnings.warn(f"passing over {paths[0]}: metrics.csv has no whole row for its iteration",
                              stacklevel=2)  # fmt: skip
                paths = paths[1:]
        if not paths:
            raise checkpoint.CheckpointError(f"run directory {run_dir} has no checkpoints")
        if template is None:
            template = models.template()
        vanished = False
        for p in paths:
            try:
                return checkpoint.load(p, template)
            except checkpoint.CheckpointMismatch:
                raise
            except checkpoint.CheckpointError as e:
                if not p.exists():  # rotated away since the listing: list again
                    vanished, last_error = True, e
                    break
                warnings.warn(f"skipping checkpoint: {e}", stacklevel=2)
                last_error = e
        if not vanished:
            break
    raise checkpoint.CheckpointError(f"no readable checkpoint in {run_dir}: {last_error}")


@dataclass
class LoadedRun:
    """A trained run ready for planning or analysis."""

    models: Models
    sac_state: SACState | None
    """None for a method with no policy (MBRL)."""
    skill_state: Any
    """The skill model's state (``Models.skill_model``): skill dynamics (DADS), discriminator
    (DIAYN), ensemble (MBRL), None (hierarchical, GCRL)."""
    meta: dict[str, Any]


MODEL_FILE = "model.npz"


def _inference_tree(models: Models, sac_state: SACState | None, skill_state: Any) -> dict[str, Any]:
    """The parts of a run's state that planning and analysis use: the actor (a method with a
    policy) and every field of the skill model's state but its optimiser's (parameters, BatchNorm
    statistics; an MBRL ensemble's fitted normaliser and log-std bounds)."""
    tree = {} if sac_state is None else {"actor": sac_state.actor}
    if models.skill_key is not None:
        tree[models.skill_key] = {f.name: getattr(skill_state, f.name) for f in fields(skill_state)
                                  if f.name != "opt_state"}  # fmt: skip
    return tree


def export_run(run_dir: str | Path, out_dir: str | Path, checkpoint: str | Path | None = None,
               run: LoadedRun | None = None) -> Path:  # fmt: skip
    """Write a checkpoint of a run as an exported run (see the module docstring): a few MB
    instead of a training checkpoint's optimiser and replay state.

    Args:
        run_dir: the run directory to export.
        out_dir: where to write the exported run; it must not hold a run
            (``run_files.holds_run``): its files would be replaced under its checkpoints.
        checkpoint: a checkpoint file of ``run_dir`` (e.g. a kept one); default: its newest good
            checkpoint.
        run: ``load_run(run_dir, checkpoint)`` when the caller has already loaded it
            (``dads export`` does, to refuse a run with no loadable checkpoint).

    Returns:
        ``out_dir``, as a Path.

    Raises:
        ConfigError: ``out_dir`` holds a run.
    """
    run_dir, out_dir = Path(run_dir), Path(out_dir)
    held = holds_run(out_dir)
    if held:
        raise ConfigError(f"{out_dir} holds a run ({held}): an export never writes into a run directory")
    run = run if run is not None else load_run(run_dir, checkpoint)
    # into a new or empty out_dir: written aside and renamed in at the end, so that a failure (a
    # full disk, a kill) leaves no partial export that a retry would refuse as not empty
    empty = out_dir.is_dir() and not any(out_dir.iterdir())
    fresh = not out_dir.is_symlink() and (empty or not out_dir.exists())
    if not fresh:  # --force into a non-empty one: each file replaced whole, config.json last
        _export_into(run_dir, out_dir, out_dir, checkpoint, run)
        return out_dir / MODEL_FILE
    out_dir.parent.mkdir(parents=True, exist_ok=True)
    aside = out_dir.with_name(f".{out_dir.name}.{uuid.uuid4().hex[:12]}.export.tmp")
    aside.mkdir()
    try:
        _export_into(run_dir, out_dir, aside, checkpoint, run)
        aside.rename(out_dir)  # over an empty directory too (rename(2))
    except BaseException:
        shutil.rmtree(aside, ignore_errors=True)
        raise
    return out_dir / MODEL_FILE


def _export_into(run_dir: Path, out_dir: Path, work: Path, checkpoint: str | Path | None,
                 run: LoadedRun) -> None:  # fmt: skip
    """The files of an export of ``run`` into ``work`` (``out_dir`` itself, or the directory renamed
    to it at the end), naming ``out_dir`` as their run directory."""
    # a checkpoint along the run: its metrics up to its own iteration, and not the run's summary
    # copied as bytes read through the one reader (a regular file of bounded size: a symlink or a
    # FIFO there is not copied) and written by the one writer (a link in out_dir is replaced)
    for name in ("env_spec.json", "metrics.csv") + (("summary.json",) if checkpoint is None else ()):
        limit = MAX_METRICS_BYTES if name == "metrics.csv" else MAX_FILE_BYTES
        try:
            data = safe_io.read_bytes(run_dir / name, limit)
        except FileNotFoundError:
            continue
        except safe_io.UnsafeFile as e:
            warnings.warn(f"not exported: {e}", stacklevel=2)
            continue
        _checkpoints.atomic_write_bytes(work / name, lambda f, data=data: f.write(data))
    if checkpoint is not None and (work / "metrics.csv").is_file():
        truncate_metrics(work, int(run.meta["iteration"]))
    tree = _inference_tree(run.models, run.sac_state, run.skill_state)
    meta = {k: run.meta[k] for k in ("iteration", "env_steps", "episodes") if k in run.meta}
    config = run.meta.get("config")
    if isinstance(config, dict):
        config = {**config, "run_dir": str(out_dir)}
    source = str(run_dir) if checkpoint is None else str(Path(checkpoint))
    meta.update(config=config, env_spec=run.meta.get("env_spec"), exported_from=source)
    _checkpoints.save(work / MODEL_FILE, tree, meta)
    # config.json, which makes the directory a run (``holds_run``), last and atomically: an export
    # stopped before this line leaves no half run. It names its own directory, not the one it was
    # trained in (maybe on another machine).
    saved = json.loads(safe_io.read_text(run_dir / "config.json", MAX_FILE_BYTES))  # load_run checked it
    text = dumps({**saved, "run_dir": str(out_dir)}, sort_keys=True).encode()
    _checkpoints.atomic_write_bytes(work / "config.json", lambda f: f.write(text))


def model_file(run_dir: str | Path) -> Path | None:
    """The file ``load_run`` plans with: the newest checkpoint, or an exported run's model.npz."""
    run_dir = Path(run_dir)
    ckpts = list_checkpoints(run_dir)
    if ckpts:
        return ckpts[0]
    return run_dir / MODEL_FILE if (run_dir / MODEL_FILE).is_file() else None


def load_run(run_dir: str | Path, checkpoint: str | Path | None = None) -> LoadedRun:
    """Load the config and a checkpoint of a run directory.

    Args:
        run_dir: a run directory (a training run or an exported one).
        checkpoint: a checkpoint file of that run (e.g. a kept one, ``list_kept``); default: its
            newest good checkpoint.

    Returns:
        The loaded run.

    Raises:
        ConfigError: ``run_dir`` is not a dads run directory (no config.json).
    """
    run_dir = Path(run_dir)
    cfg_path = run_dir / "config.json"
    if not cfg_path.is_file():
        raise ConfigError(f"{run_dir} is not a dads run directory (no config.json)")
    cfg = load_config_file(cfg_path)  # every field checked as the CLI checks it (one line)
    meta_spec = load_env_spec_file(run_dir / "env_spec.json")
    spec = EnvSpec(meta_spec["name"], meta_spec["obs_dim"], meta_spec["act_dim"],
                   tuple(meta_spec["global_dims"]), tuple(meta_spec["xy_dims"]))  # fmt: skip
    models = Models.build(cfg, spec)
    if checkpoint is not None:
        if not Path(checkpoint).is_file():
            raise _checkpoints.CheckpointError(f"checkpoint {checkpoint}: no such file")
        tree, meta, _ = _checkpoints.load(Path(checkpoint), models.template())
        return LoadedRun(models, tree.get("sac"), tree.get(models.skill_key), meta)
    if not list_checkpoints(run_dir) and (run_dir / MODEL_FILE).is_file():  # an exported run
        full = jax.tree_util.tree_map(lambda t: np.zeros(t.shape, t.dtype), models.template())
        template = _inference_tree(models, full.get("sac"), full.get(models.skill_key))
        tree, meta, _ = _checkpoints.load(run_dir / MODEL_FILE, template)
        sac_state = full["sac"].replace(actor=tree["actor"]) if "sac" in full else None
        key = models.skill_key
        skill_state = full[key].replace(**tree[key]) if key else None
        return LoadedRun(models, sac_state, skill_state, meta)
    tree, meta, _ = load_latest(models, run_dir)
    return LoadedRun(models, tree.get("sac"), tree.get(models.skill_key), meta)
