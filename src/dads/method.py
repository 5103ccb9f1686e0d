"""The method interface: what one value of ``--algorithm`` tells the loop, the run directory and the
planner (Acme's agent builders are the model: one experiment loop, and per method a description
of its models, environment, reward, evaluation and way of acting; the loop never names a method).

A method is a frozen ``Method`` of functions and facts, registered under its name. The built-in
methods live in ``dads.methods`` (``dads.methods.METHODS`` lists them; the registry imports them
the first time it is used); ``register`` adds another one, e.g. from a test or a user's own
module. The core (trainer, runs, zero_shot, protocols, the commands) asks
``method_for(cfg)`` and never names a method.

What each field is for, in the order of one training iteration (``dads.trainer``):

- ``defaults(env, values)``: its config defaults (None: the presets of ``dads train``);
- ``validate(cfg)``: the method's own config checks (ConfigError, one line), after the generic
  ones of ``TrainConfig.validate``;
- ``build_models(cfg, spec) -> Models``: SAC or none, the skill model (skill dynamics,
  discriminator, ensemble or none) and its checkpoint key;
- ``make_env(cfg, num_envs, render_mode) -> (venv, spec)``: plain, meta-environment or
  goal-conditioned;
- ``steps_per_transition(cfg)``: environment steps behind one stored transition;
- ``make_rewards(models, block_rows) -> rewards(skill_state, batch, key) -> (reward, info)``: the
  agent phase's reward, a pure jittable function (the skill model's intrinsic reward, or the
  task's reward stored at collection);
- ``make_evaluator(models, run_dir, stack) -> evaluate(name, sac_state, skill_state, key,
  env_steps) -> metrics``: the training-time evaluation (its environments closed by ``stack``);
- ``columns``: metrics.csv; ``progress(row)``: the progress bar's fields; ``summary(cfg, models,
  row)``: the method's fields of summary.json;
- ``navigator``: how a run of it acts towards goals for ``dads plan``/``evaluate`` (a function
  ``navigate(run, goals, **options) -> NavigationResult``, see ``dads.zero_shot.navigate``), or a
  one-line reason why it cannot;
- ``train``: its own training loop when it has one (MBRL: no SAC), else None (the trainer's);
- ``command``: the subcommand that resumes its runs; ``flat_metric``: what ``--stop-when-flat``
  watches (``dads.run_dir.FlatStop``, in both loops);
- ``config``: its own config fields, a dataclass whose instance is a run's ``cfg.method`` (the
  built-in ones: ``dads.methods.configs``); ``method_configs`` gives every method's without
  importing the built-in methods, so the command line builds its flags before JAX is imported.
"""

from __future__ import annotations

from collections.abc import Callable
from dataclasses import dataclass
from typing import TYPE_CHECKING, Any

from dads.errors import ConfigError

if TYPE_CHECKING:  # types only: these modules sit above this one
    from dads.config import TrainConfig
    from dads.runs import Models


def _no_checks(cfg: TrainConfig) -> None:
    del cfg


def _one_step(cfg: TrainConfig) -> int:
    del cfg
    return 1


def _no_summary(cfg: TrainConfig, models: Models, row: dict) -> dict:
    del cfg, models, row
    return {}


@dataclass(frozen=True)
class Method:
    """One value of ``--algorithm`` (module docstring)."""

    name: str
    """The value of ``--algorithm``."""
    build_models: Callable[..., Models]
    """``(cfg, spec) -> Models``."""
    make_evaluator: Callable[..., Callable[..., dict[str, float]]]
    """``(models, run_dir, stack) -> evaluate(name, sac_state, skill_state, key, env_steps)``."""
    columns: tuple[str, ...]
    """The columns of its metrics.csv."""
    navigator: Callable[..., Any] | str
    """``navigate(run, goals, **options) -> NavigationResult``, or why its runs cannot navigate."""
    defaults: Callable[[str, dict[str, Any]], TrainConfig] | None = None
    """``(env, values) -> TrainConfig``: a run of it on ``env`` from its own defaults with the
    given field values (its command's and ``dads sweep``'s); None: the presets' (``dads train``)."""
    make_env: Callable[..., tuple[Any, Any]] | None = None
    """``(cfg, num_envs=None, render_mode=None) -> (venv, spec)``; None: ``dads.envs.make_env``."""
    make_rewards: Callable[..., Callable] | None = None
    """``(models, block_rows) -> rewards(skill_state, batch, key) -> (reward, info)``; None: the
    task's reward stored at collection (``batch["reward"]``), and no skill model is fitted."""
    validate: Callable[[TrainConfig], None] = _no_checks
    steps_per_transition: Callable[[TrainConfig], int] = _one_step
    progress: Callable[[dict], dict[str, str]] = lambda row: {}
    summary: Callable[..., dict] = _no_summary
    train: Callable[..., dict] | None = None
    """``(cfg, resume, on_row) -> summary``: its own loop; None: ``dads.trainer``'s."""
    skill_model_name: str = "skill model"
    """How errors name its skill model (e.g. 'skill-dynamics', 'discriminator')."""
    trained_by: str = ""
    """Non-empty: ``dads train --algorithm NAME`` refuses with this line (the command to use)."""
    no_skills: str = ""
    """Non-empty: its runs have no skills (``dads analyze`` refuses with this line; no random-skills
    baseline)."""
    no_export: str = ""
    """Non-empty: ``dads export`` refuses with this line."""
    acts_by: str = "planner"
    """The protocols' name of how it acts: 'planner' (a planner on a model) or 'policy'."""
    own_reward: Callable[[TrainConfig], str] | None = None
    """A policy trained for one goal reward: its name (it is evaluated with that reward only)."""
    command: str = "train"
    """The dads subcommand that trains and resumes its runs (``dads COMMAND --resume RUN``)."""
    flat_metric: str = ""
    """The training-time evaluation column ``--stop-when-flat`` watches (lower is better, e.g.
    ``eval_delta``); empty: its runs have none and refuse the flag."""
    config: type | None = None
    """Its own config fields: a dataclass whose instance is a run's ``cfg.method`` (attribute
    docstrings as ``--help``; optional ``TITLE``, ``BOUNDS``, ``POSITIVE`` and ``check(cfg)``, see
    ``dads.methods.configs``); None: no fields of its own. Its flags are ``dads train``'s."""


@dataclass
class NoFields:
    """The ``cfg.method`` of a method with no config fields of its own."""


_REGISTRY: dict[str, Method] = {}
_BUILTINS: list[Callable[[], object]] = []
"""What registers the built-in methods (``dads/__init__.py`` puts the import of ``dads.methods``
here): run once, the first time the registry is used, so that ``import dads`` and parsing the
command line do not import JAX."""


def set_builtins(load: Callable[[], object]) -> None:
    """``load()`` registers the built-in methods the first time the registry is used."""
    _BUILTINS.append(load)


_BUILTIN_CONFIGS: list[Callable[[], dict[str, type]]] = []
"""What gives the built-in methods' config dataclasses by name without importing the methods
(``dads/__init__.py`` puts ``dads.methods.configs.CONFIGS`` here): the command line builds its flags
from them before JAX is imported."""


def set_builtin_configs(load: Callable[[], dict[str, type]]) -> None:
    """``load()`` gives the built-in methods' config dataclasses by name (``method_configs``)."""
    _BUILTIN_CONFIGS.append(load)


def method_configs() -> dict[str, type]:
    """Every method's config dataclass by name (``NoFields`` for one without fields), the built-in
    ones first, in registration order: what the registry holds, and the built-in ones' without
    importing them (no JAX)."""
    configs: dict[str, type] = {}
    for load in _BUILTIN_CONFIGS:
        configs.update(load())
    for name, method in _REGISTRY.items():
        configs[name] = method.config or NoFields
    return configs


def config_class(name: str) -> type:
    """The config dataclass of the method ``name`` (``NoFields`` for none); ConfigError (one line)
    for an unknown method, as ``get_method``."""
    configs = method_configs()
    if name in configs:
        return configs[name]
    return get_method(name).config or NoFields


def method_title(name: str) -> str:
    """How errors and ``--help`` name the method ``name``: its config's own ``TITLE``, else the
    name."""
    cls = method_configs().get(name)
    return cls.__dict__.get("TITLE", name) if cls is not None else name


def _ensure_builtins() -> None:
    while _BUILTINS:
        _BUILTINS.pop()()  # popped first: a built-in registering itself does not come back here


def register(method: Method) -> Method:
    """Make ``method`` the one of ``--algorithm method.name``.

    A later registration under the same name replaces it.

    Args:
        method: the method to register.

    Returns:
        ``method`` itself.
    """
    _ensure_builtins()
    _REGISTRY[method.name] = method
    return method


def unregister(name: str) -> None:
    """Forget the method ``name`` (tests that register their own)."""
    _ensure_builtins()
    _REGISTRY.pop(name, None)


def method_names() -> tuple[str, ...]:
    """The registered methods' names, in registration order."""
    _ensure_builtins()
    return tuple(_REGISTRY)


def get_method(name: str) -> Method:
    """The method registered as ``name``; ConfigError (one line) for an unknown one."""
    _ensure_builtins()
    if name not in _REGISTRY:
        raise ConfigError(f"--algorithm must be one of {', '.join(_REGISTRY)}, got {name!r}")
    return _REGISTRY[name]


def method_for(cfg: TrainConfig) -> Method:
    """The method of a run's config."""
    return get_method(cfg.algorithm)
