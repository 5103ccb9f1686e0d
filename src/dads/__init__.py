"""dads: Dynamics-Aware Unsupervised Discovery of Skills (Sharma et al., ICLR 2020) in JAX.

The Python API (each name documented where it is defined):

- ``dads.load(path) -> Skills``: learned skills from a run directory, a checkpoint, an exported
  run or a shipped skill set by name (``dads.load("ant-xy")``);
- ``dads.SkillPlanner(skills, goal=...)``: zero-shot MPPI in skill space, one action per
  ``act(obs)`` in your own loop;
- ``dads.SkillEnv(env, skills, hold=10)``: skills as the action space of any RL library's agent;
- ``dads.train(preset_or_config, **fields) -> Run``: learn skills, with the same defaults as
  ``dads train``; ``dads.resolve_config`` is the config it would train;
- ``dads.TrainConfig``, ``dads.PRESETS``, ``dads.ConfigError``.

The names are imported on first use (``import dads`` does not import JAX). The built-in methods
(``dads.methods.METHODS``) are registered the first time the method registry is used.
"""

from __future__ import annotations

import importlib
import sys
import types
from typing import TYPE_CHECKING

from dads import method as _method

_method.set_builtins(lambda: importlib.import_module("dads.methods").register_builtins())
_method.set_builtin_configs(lambda: importlib.import_module("dads.methods.configs").CONFIGS)

_NAMES = {
    "load": "dads.skill_set", "Skills": "dads.skill_set", "SkillPlanner": "dads.skill_planner",
    "SkillEnv": "dads.skill_env", "GoalReward": "dads.skill_env", "train": "dads.experiment",
    "resolve_config": "dads.experiment", "Run": "dads.experiment", "TrainConfig": "dads.config",
    "PRESETS": "dads.config", "ConfigError": "dads.errors", "preset_config": "dads.config",
    "intrinsic_reward": "dads.intrinsic_reward",
}  # fmt: skip

__all__ = ["PRESETS", "ConfigError", "GoalReward", "Run", "SkillEnv", "SkillPlanner", "Skills", "TrainConfig",
           "intrinsic_reward", "load", "preset_config", "resolve_config", "train"]  # fmt: skip
__version__ = "0.2.0"

if TYPE_CHECKING:
    from dads.config import PRESETS, TrainConfig, preset_config
    from dads.errors import ConfigError
    from dads.experiment import Run, resolve_config, train
    from dads.intrinsic_reward import intrinsic_reward
    from dads.skill_env import GoalReward, SkillEnv
    from dads.skill_planner import SkillPlanner
    from dads.skill_set import Skills, load


class _Package(types.ModuleType):
    """``dads`` itself: the function ``dads.intrinsic_reward`` keeps its name when its module
    ``dads.intrinsic_reward`` is first imported (the import system sets a submodule as an attribute
    of its package; before the names were imported on first use, ``__init__`` rebound it)."""

    def __setattr__(self, name: str, value) -> None:
        if name in _NAMES and isinstance(value, types.ModuleType):
            return
        super().__setattr__(name, value)


sys.modules[__name__].__class__ = _Package


def __getattr__(name: str):
    if name not in _NAMES:
        raise AttributeError(f"module 'dads' has no attribute {name!r}")
    value = getattr(importlib.import_module(_NAMES[name]), name)
    globals()[name] = value
    return value


def __dir__() -> list[str]:
    return sorted(set(globals()) | set(_NAMES))
