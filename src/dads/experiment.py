"""Training from Python: ``dads.train(preset_or_config, **fields) -> Run``.

``resolve_config`` is the one resolver of presets and defaults: ``dads train`` calls it with its
flags, so the same fields give the same config (and config.json) from Python and the command line::

    import dads
    run = dads.train("point-mass", total_env_steps=20_000, run_dir="runs/pm")
    run.summary["eval_distinctness"], run.metrics[-1]["intrinsic_reward"]
    skills = run.skills                     # dads.load(run.dir)

``env`` takes a name (``dads.envs.ENVS``), a gymnasium id, 'module:EnvId', or a module-level
function returning a gymnasium env (recorded as 'module:function', so every later command and
``dads.load`` rebuild it).
"""

from __future__ import annotations

import csv
import functools
import json
from collections.abc import Callable
from dataclasses import dataclass
from pathlib import Path
from typing import Any

from dads.config import PRESETS, ConfigError, TrainConfig, flag_field, preset_config
from dads.method import get_method
from dads.skill_set import Skills, load

DEFAULT_PRESET = "point-mass"
"""The preset of ``dads train`` (and ``dads.train``) when none is named."""


def env_name(env: str | Callable[..., Any]) -> str:
    """``env`` as the config's string: a name as it is, a module-level function as
    'module:function' (ConfigError, one line, for one that cannot be imported again)."""
    if isinstance(env, str):
        return env
    module, name = getattr(env, "__module__", None), getattr(env, "__qualname__", "")
    if not callable(env) or not module or not name.isidentifier():
        raise ConfigError(f"env must be a name, a gymnasium id or a module-level function returning an env; "
                          f"got {env!r} (a lambda or nested function cannot be made again by later "
                          f"commands)")  # fmt: skip
    return f"{module}:{name}"


def resolve_config(preset: str | TrainConfig | None = None, **fields_: Any) -> TrainConfig:
    """The config a run of ``preset`` with ``fields_`` trains, validated.

    Args:
        preset: a preset name (``dads.PRESETS``), a TrainConfig to start from, or None: the
            defaults of the method named by ``algorithm`` when it has its own (GCRL, MBRL, the
            meta-controller), else the 'point-mass' preset, as ``dads train`` does.
        **fields_: TrainConfig fields and the method's own (``num_alt_skills=500``), flat, over
            the preset's values (``env`` may be a function, ``env_kwargs`` a dict); a field of
            another method is refused (ConfigError, one line).
    Returns:
        The validated TrainConfig.
    """
    values = dict(fields_)
    if "env" in values:
        values["env"] = env_name(values["env"])
    if isinstance(values.get("env_kwargs"), dict):
        values["env_kwargs"] = json.dumps(values["env_kwargs"], sort_keys=True)
    unknown = sorted(k for k in values if k == "method" or flag_field(k) is None)
    if unknown:
        raise ConfigError(f"unknown config field(s) {unknown}")
    if isinstance(preset, TrainConfig):  # a field of another method than its own: one line
        return preset.replace(**values).validate()
    if preset is not None and preset not in PRESETS:
        raise ConfigError(f"unknown preset {preset!r}; choose one of {', '.join(PRESETS)}")
    algorithm = values.get("algorithm", PRESETS[preset or DEFAULT_PRESET].get("algorithm", "dads"))
    method = get_method(algorithm)
    if preset is None and method.defaults is not None:
        env = values.pop("env", None) or "ant"
        return method.defaults(env, values).validate()
    return preset_config(preset or DEFAULT_PRESET, **values).validate()


@dataclass
class Run:
    """A trained run directory: its summary, metrics and skills."""

    dir: Path
    """The run directory."""
    summary: dict[str, Any]
    """summary.json: final skill-quality numbers and timing."""

    @property
    def config(self) -> TrainConfig:
        """The run's config.json."""
        from dads.run_files import load_config_file

        return load_config_file(self.dir / "config.json")

    @property
    def metrics(self) -> list[dict[str, float]]:
        """metrics.csv, one dict per iteration (numbers as floats; empty cells as NaN)."""
        with open(self.dir / "metrics.csv", newline="", encoding="utf-8") as f:
            return [{k: float(v) if v != "" else float("nan") for k, v in row.items()}
                    for row in csv.DictReader(f)]  # fmt: skip

    @functools.cached_property
    def skills(self) -> Skills:
        """The learned skills (``dads.load(run.dir)``)."""
        return load(self.dir)


def train(preset: str | TrainConfig | None = None, *, resume: bool = False,
          on_row: Callable[[dict], None] | None = None, **fields_: Any) -> Run:  # fmt: skip
    """Learn skills (or train a baseline) and return the run.

    Args:
        preset: as ``resolve_config``: a preset name, a TrainConfig, or None.
        resume: continue the run in ``run_dir`` from its newest good checkpoint (only the budget
            and cadence fields may change, as ``dads train --resume``).
        on_row: called with every metrics row once it is written.
        **fields_: TrainConfig fields, e.g. ``env="ant"``, ``total_env_steps=200_000``,
            ``run_dir="runs/x"``, ``progress=False``.
    Returns:
        The trained ``Run``. No signal handler or other process-wide state outlives the call.
    """
    from dads.trainer import train as train_cfg

    if resume:  # the trainer refuses a change of the run's own fields (config.resume_changes)
        from dads.run_files import load_config_file

        if not isinstance(preset, TrainConfig) and "run_dir" not in fields_:
            raise ConfigError("resume=True needs run_dir= (or the run's TrainConfig)")
        run_dir = Path(preset.run_dir if isinstance(preset, TrainConfig) else fields_["run_dir"])
        if not (run_dir / "config.json").is_file():
            raise ConfigError(f"{run_dir}: not a dads run directory (no config.json)")
        saved = load_config_file(run_dir / "config.json")
        cfg = saved.replace(**{k: v for k, v in fields_.items() if k != "run_dir"})
    else:
        cfg = resolve_config(preset, **fields_)
    summary = train_cfg(cfg.validate(), resume=resume, on_row=on_row)
    return Run(Path(cfg.run_dir), summary)
