"""Typed configuration for a DADS run, and the named presets of the released code.

``TrainConfig`` holds the fields every method shares (environment, seed, budget, checkpoints,
the SAC schedule and networks, the skill prior and the skill model's schedule), CleanRL style:
each field has a docstring (shown by ``dads train --help``). The fields of the run's own method
(``--algorithm``) are ``cfg.method``, an instance of the dataclass that method registers as
``Method.config`` (the built-in ones: ``dads.methods.configs``): a method with its own
hyperparameters touches only its module. On the command line and in ``from_dict``/``replace``
every field is flat (``--num-alt-skills 500``, ``num_alt_skills=500``); a field of another method
is refused in one line ("--plan-horizon is an MBRL field; a DADS run has none"). config.json nests
the method's fields under "method"; a flat config.json of an older run (every method's fields at
the top) still loads: the fields of other methods are dropped.

Presets are sets of overrides over the defaults; any field can be overridden from the CLI.
The preset values are the ones of ``shared/spec/dads-spec.md`` section 4.
"""

from __future__ import annotations

import ast
import dataclasses
import inspect
import json
import math
import textwrap
from dataclasses import dataclass
from functools import cache
from typing import Any

from dads.errors import ConfigError
from dads.method import (
    NoFields,
    config_class,
    get_method,
    method_configs,
    method_for,
    method_names,
    method_title,
)

__all__ = ["CHANGEABLE_ON_RESUME", "MAX_FLOAT", "MAX_INT", "PRESETS", "UPPER_BOUNDS", "ConfigError",
           "TrainConfig", "field_owners", "flag_field", "parse_dims", "preset_config",
           "resume_changes"]  # fmt: skip

MAX_INT = 2**53
"""No integer setting comes near this (exact in float64, far inside int64): any integer field
beyond +-MAX_INT is refused by ``validate`` and by the reader of config.json alike."""
MAX_FLOAT = 1e15
"""No real-valued setting (rates, scales, the arena) comes near this; 1e308 would overflow float32.
Beyond it ``validate`` and the reader of config.json both refuse."""
UPPER_BOUNDS: dict[str, int] = {
    "episode_length": 100_000, "num_envs": 1_024, "skill_dim": 256, "dynamics_steps": 10_000, "hidden": 4_096,
    "agent_steps": 10_000, "batch_size": 16_384, "collect_steps": 1_000_000,
    "initial_collect_steps": 10_000_000, "buffer_size": 10_000_000, "total_env_steps": 10**12,
    "checkpoint_every": 1_000_000, "eval_skills": 1_024,
}  # fmt: skip
"""The upper bound of every shared size flag (a method's own are its config's ``BOUNDS``), each
stated in its field's docstring, so in ``--help``, checked by ``validate`` before anything is
written. Each is generously above every preset and
method default (x10 or more: the largest preset has 20 skills, L = 500, 1,024 hidden units, 10
envs, 1M replay, 50M env steps); beyond them a run would never make a row, or fail on a huge
allocation after its first checkpoint. All are far below ``MAX_INT``, so a run's own config.json
is always read back."""


@dataclass
class TrainConfig:
    # ---- method ------------------------------------------------------------------------------
    algorithm: str = "dads"
    """'dads' (skill dynamics, the DADS reward), 'diayn' (the DIAYN baseline: a skill
    discriminator q(z | s') in the skill dynamics' place, reward log q(z | s') - log p(z)),
    'hierarchical' (a meta-controller choosing the skills of the frozen policy of --skills-run
    to reach --goal; see ``dads hierarchical``), 'gcrl' (goal-conditioned SAC; ``dads gcrl``) or
    'mbrl' (a PETS-style model p(s' | s, a) planned with MPPI over actions; ``dads mbrl``).
    Each method's own fields are listed under its name below."""

    # ---- environment -------------------------------------------------------------------------
    env: str = "point-mass"
    """Environment: point-mass, ant, halfcheetah, humanoid, any registered gymnasium id, or your
    own as 'module:EnvId' (gymnasium's convention: the module is imported, which registers EnvId)
    or 'module:factory' (a module-level function returning a gymnasium env; keyword arguments
    from --env-kwargs). For an env that is not one of dads' own, give --xy-dims (and
    --global-dims). The run records it, so every later command rebuilds the env without flags."""
    env_kwargs: str = ""
    """Keyword arguments for the environment's constructor as a JSON object, e.g.
    '{"ctrl_cost_weight": 0.1}' (they override dads' own for its envs). Recorded with the run."""
    episode_length: int = 50
    """Environment steps per episode (time-limit truncation, bootstrapped through). At most 100,000."""
    num_envs: int = 4
    """Environments stepped in lockstep, with one batched policy call per step. At most 1,024."""
    global_dims: str = ""
    """Comma-separated observation indices holding global coordinates (hidden from the policy).
    Empty: the environment's declared ones. 'none' (opt-in): hide nothing, so policy and critics
    see the global x-y too (DIAYN's published Ant policy saw its full state)."""
    xy_dims: str = ""
    """Comma-separated observation indices of the x-y (or x) coordinates used by the x-y prior.
    Empty: the environment's declared ones."""
    arena_size: float = 10.0
    """Point-mass only: x and y are clipped to [-arena_size, arena_size] (the original used 2)."""

    # ---- skills ------------------------------------------------------------------------------
    skill_type: str = "continuous"
    """Skill prior: 'continuous' (Uniform(-1,1)^D) or 'discrete' (one-hot of D skills)."""
    skill_dim: int = 2
    """D: dimension of a continuous skill, or number of discrete skills. At most 256 (discrete
    skills: 128)."""
    resample_prob: float = 0.0
    """Probability per step of drawing a new skill inside an episode (0: one skill per episode)."""
    resample_min_steps: int = 0
    """Steps a skill is held at least before it may be re-sampled inside an episode."""

    # ---- skill dynamics ----------------------------------------------------------------------
    xy_prior: bool = True
    """Skill dynamics predicts only the x-y delta (the paper's x-y prior)."""
    dynamics_lr: float = 3e-4
    """Adam learning rate of the skill dynamics (MBRL: of the ensemble)."""
    dynamics_steps: int = 32
    """Skill-dynamics gradient steps per iteration (MBRL: the ensemble's). At most 10,000."""
    importance_sampling: bool = False
    """Weight the dynamics loss by clipped pi_now/pi_old ratios (off-DADS)."""
    is_clip: float = 10.0
    """eps of the importance-weight clip [1/eps, eps]; must be >= 1."""

    # ---- SAC ---------------------------------------------------------------------------------
    hidden: int = 256
    """Width of the two hidden ReLU layers of policy, critics and skill dynamics (MBRL: of each
    ensemble member). At most 4,096."""
    sac_dtype: str = "float32"
    """Matmul dtype of the policy's and critics' hidden layers (acting and updates): 'float32'
    (exact) or 'bfloat16' (opt-in approximation, float32 accumulation; see docs/benchmarks.md)."""
    actor_lr: float = 3e-4
    """Adam learning rate of the actor."""
    critic_lr: float = 3e-4
    """Adam learning rate of the twin critics."""
    alpha_lr: float = 3e-4
    """Adam learning rate of log(alpha); 0 keeps alpha at its initial 1, i.e. a fixed entropy
    coefficient of 1 / reward_scale (DIAYN's and the first SAC paper's fixed 0.1 at scale 10)."""
    gamma: float = 0.99
    """Discount factor."""
    tau: float = 0.005
    """Polyak coefficient of the target critics."""
    reward_scale: float = 10.0
    """SAC's reward multiplier: of the intrinsic reward, the paper's entropy coefficient 0.1 as
    1/0.1; a meta-controller's task reward is taken as it is (1)."""
    target_entropy_scale: float = 0.5
    """Target entropy = -target_entropy_scale * dim(A) (the released code: 1/2)."""
    agent_steps: int = 64
    """SAC gradient steps per iteration. At most 10,000."""
    batch_size: int = 256
    """Batch size of dynamics and SAC updates. At most 16,384."""

    # ---- schedule ----------------------------------------------------------------------------
    on_policy: bool = True
    """On-policy DADS (buffer cleared every iteration) or off-policy DADS (FIFO replay)."""
    collect_steps: int = 2000
    """Environment steps collected per iteration (rounded up to a multiple of num_envs). At most
    1,000,000."""
    initial_collect_steps: int = 0
    """Off-policy: steps collected with the untrained policy before the first update. At most
    10,000,000."""
    buffer_size: int = 10000
    """Off-policy replay capacity (FIFO). At most 10,000,000."""
    total_env_steps: int = 100000
    """Stop once this many environment steps are collected, at the end of the iteration that
    reaches them (so the count is rounded up to whole iterations: 3000 with 400-step iterations
    after 1000 initial steps ends at 3400). At most 1,000,000,000,000."""
    seed: int = 0
    """Seed of everything (environments, networks, skills)."""

    # ---- outputs -----------------------------------------------------------------------------
    run_dir: str = "runs/default"
    """Directory for config, metrics, TensorBoard events, checkpoints and plots."""
    checkpoint_every: int = 10
    """Write a checkpoint every this many iterations (and at the end); the newest three are kept.
    At most 1,000,000."""
    keep_every: int = 0
    """Also keep a checkpoint each time the run passes a multiple of this many env steps (0: none),
    in checkpoints/kept/, outside the rotation: policy, critics, skill model and optimiser states,
    without the replay buffer (for evaluation along a run and warm restarts)."""
    eval_every: int = 10
    """Write an x-y trace plot of evaluation skills every this many iterations (0: only at end)."""
    stop_when_flat: int = 0
    """Stop before the budget once the training-time evaluation (eval_delta, of the goal-reaching
    runs: dads gcrl, mbrl, hierarchical) has not improved by more than 0.02 in this many env steps
    (0: train to the budget); summary.json then says stopped_flat: true."""
    eval_skills: int = 9
    """Continuous skills: evaluation skills on a grid (rounded down to a square). At most 1,024."""
    eval_deterministic: bool = False
    """Evaluate with the policy's mean action (the original evaluates the stochastic policy)."""
    progress: bool = True
    """Show a progress bar with ETA and key metrics."""

    # ---- the method's own --------------------------------------------------------------------
    method: Any = None
    """The fields of the run's method: an instance of its ``Method.config`` dataclass (None: its
    defaults; a dict: those fields; one of another method's dataclass, after a ``replace`` of
    ``algorithm``: the fields the two share)."""

    def __post_init__(self) -> None:
        try:
            cls = config_class(self.algorithm)
        except ConfigError:  # an unknown --algorithm: ``validate`` says so
            cls = NoFields
        if self.method is None:
            self.method = cls()
        elif isinstance(self.method, dict):
            self.method = _method_fields(cls, self.method, self.algorithm)
        elif type(self.method) is not cls:
            self.method = cls(**{f.name: getattr(self.method, f.name) for f in dataclasses.fields(cls)
                                 if f.init and hasattr(self.method, f.name)})  # fmt: skip

    # ------------------------------------------------------------------------------------------
    def validate(self) -> TrainConfig:
        """Raise ConfigError (one line) for any value that is not allowed."""
        positive = [
            "episode_length", "num_envs", "skill_dim", "dynamics_steps", "hidden", "agent_steps",
            "batch_size", "collect_steps", "buffer_size", "total_env_steps", "checkpoint_every",
            "eval_skills",
        ]  # fmt: skip
        own = self.method
        checked = [(self, name) for name in positive] + [(own, n) for n in getattr(own, "POSITIVE", ())]
        for obj, name in checked:
            if getattr(obj, name) < 1:
                raise ConfigError(f"--{_flag(name)} must be >= 1, got {getattr(obj, name)}")
        bounds = [(self, UPPER_BOUNDS), (own, getattr(own, "BOUNDS", {}))]
        for obj, limits in bounds:
            for name, bound in limits.items():
                if getattr(obj, name) > bound:
                    raise ConfigError(f"--{_flag(name)} must be <= {bound:,}, got {getattr(obj, name):,}")
        for obj, f in [(self, f) for f in _fields(self)] + [(own, f) for f in _fields(own)]:
            v = getattr(obj, f.name)  # NaN and inf are never meaningful here
            if isinstance(v, float) and not math.isfinite(v):
                raise ConfigError(f"--{_flag(f.name)} must be a finite number, got {v}")
            limit = MAX_FLOAT if isinstance(v, float) else MAX_INT if isinstance(v, int) else None
            if limit is not None and abs(v) > limit:  # what the reader of config.json refuses too
                raise ConfigError(f"--{_flag(f.name)} is out of range (at most {limit:.0e} in size), "
                                  f"got {v:.6g}")  # fmt: skip
        for name in ["dynamics_lr", "actor_lr", "critic_lr", "arena_size", "reward_scale"]:
            if not getattr(self, name) > 0:
                raise ConfigError(f"--{_flag(name)} must be > 0, got {getattr(self, name)}")
        if not self.alpha_lr >= 0:
            raise ConfigError(f"--alpha-lr must be >= 0 (0: a fixed alpha), got {self.alpha_lr}")
        for name in ["initial_collect_steps", "resample_min_steps", "eval_every", "keep_every",
                     "stop_when_flat"]:
            if getattr(self, name) < 0:
                raise ConfigError(f"--{_flag(name)} must be >= 0, got {getattr(self, name)}")
        if not 0.0 <= self.gamma < 1.0:
            raise ConfigError(f"--gamma must be in [0, 1), got {self.gamma}")
        if not 0.0 < self.tau <= 1.0:
            raise ConfigError(f"--tau must be in (0, 1], got {self.tau}")
        if not 0.0 <= self.resample_prob <= 1.0:
            raise ConfigError(f"--resample-prob must be in [0, 1], got {self.resample_prob}")
        if not self.is_clip >= 1.0:
            raise ConfigError(f"--is-clip (eps) must be >= 1, got {self.is_clip}")
        parse_env_kwargs(self.env_kwargs)
        if self.skill_type not in ("continuous", "discrete"):
            raise ConfigError(
                f"--skill-type must be 'continuous' or 'discrete', got {self.skill_type!r}"
            )
        if self.skill_type == "discrete" and self.skill_dim > 128:
            raise ConfigError(f"--skill-dim must be <= 128 for discrete skills, got {self.skill_dim}")
        if self.sac_dtype not in ("float32", "bfloat16"):
            raise ConfigError(f"--sac-dtype must be 'float32' or 'bfloat16', got {self.sac_dtype!r}")
        method = method_for(self)
        if hasattr(own, "check"):
            own.check(self)  # its own fields' checks (its config dataclass)
        method.validate(self)  # the method's own checks (dads.methods)
        if self.stop_when_flat and not method.flat_metric:
            which = ", ".join(n for n in method_names() if get_method(n).flat_metric)
            raise ConfigError(f"--stop-when-flat needs a training-time goal-reaching evaluation "
                              f"({which} runs have one); a {method.name} run has none")  # fmt: skip
        if self.stop_when_flat and not self.eval_every:
            raise ConfigError("--stop-when-flat needs --eval-every > 0 (it watches the evaluations)")
        parse_global_dims(self.global_dims)
        parse_dims(self.xy_dims, "xy_dims")
        if not self.run_dir:
            raise ConfigError("--run-dir must not be empty")
        return self

    @property
    def steps_per_transition(self) -> int:
        """Environment steps behind one stored transition (H_Z for a meta-controller, else 1)."""
        return method_for(self).steps_per_transition(self)

    def to_json(self) -> str:
        """config.json: the shared fields, and the method's own nested under "method"."""
        return json.dumps(dataclasses.asdict(self), indent=2, sort_keys=True)

    def flat(self) -> dict[str, Any]:
        """Every field of the run, flat: the shared ones and its method's own (no "method")."""
        out = {f.name: getattr(self, f.name) for f in _fields(self)}
        out.update(dataclasses.asdict(self.method))
        return out

    def replace(self, **changes: Any) -> TrainConfig:
        """A copy with ``changes``, flat field names (``cfg.replace(num_alt_skills=500)``); a field
        of another method is a ConfigError (one line). The method's own fields are kept while they
        are the fields of the (new) algorithm's config; another starts from its defaults. Not
        validated."""
        try:
            keeps_own = type(self.method) is config_class(changes.get("algorithm", self.algorithm))
        except ConfigError:  # an unknown algorithm: from_dict says so
            keeps_own = False
        own = dataclasses.asdict(self.method) if keeps_own else {}
        return TrainConfig.from_dict({**{f.name: getattr(self, f.name) for f in _fields(self)}, **own,
                                      **{k: v for k, v in changes.items() if k != "method"}})  # fmt: skip

    @classmethod
    def from_dict(cls, data: dict[str, Any], legacy: bool = False) -> TrainConfig:
        """A TrainConfig from flat fields (the method's own among them) or config.json's nesting
        (its own under "method"; a field given flat too takes the flat value). A field of another
        method is refused in one line ("--plan-horizon is an MBRL field; a DADS run has none"),
        except with ``legacy`` (a flat config.json of an older run, which held every method's
        fields): then they are dropped. Not validated."""
        data = dict(data)
        algorithm = data.get("algorithm", "dads")
        nested = data.pop("method", None)
        try:
            own_cls = config_class(algorithm)
        except ConfigError:
            own_cls = NoFields
        shared, own_names = _names(cls), _names(own_cls)
        own = {k: data.pop(k) for k in list(data) if k not in shared and k in own_names}
        if nested is not None and not isinstance(nested, dict):
            nested = dataclasses.asdict(nested)
        own = {**(nested or {}), **own}  # a flat field wins ({**cfg.__dict__, "num_alt_skills": 5})
        foreign = sorted(set(data) - shared)
        if foreign and legacy:
            data = {k: v for k, v in data.items() if k in shared or not field_owners(k)}
            foreign = sorted(set(data) - shared)
        if foreign:
            raise ConfigError(_foreign(foreign, algorithm))
        return cls(**data, method=_method_fields(own_cls, own, algorithm))


def _flag(name: str) -> str:
    return name.replace("_", "-")


def _fields(obj: Any) -> list[dataclasses.Field]:
    """The dataclass fields of ``obj`` (TrainConfig: the shared ones, without "method")."""
    return [f for f in dataclasses.fields(obj) if f.init and f.name != "method"]


def _names(obj: Any) -> set[str]:
    return {f.name for f in _fields(obj)}


def field_owners(name: str) -> list[str]:
    """The names of the methods whose config has the field ``name`` ([] for a shared or unknown
    one), in registration order."""
    return [m for m, cls in method_configs().items() if name in _names(cls)]


def flag_field(name: str) -> tuple[type, str] | None:
    """(the dataclass declaring the field ``name``, its type as written): TrainConfig for a shared
    field, else the first method config that has it; None for no field of that name."""
    for cls in (TrainConfig, *method_configs().values()):
        for f in _fields(cls):
            if f.name == name:
                return cls, str(f.type)
    return None


def _foreign(names: list[str], algorithm: str) -> str:
    """The one line refusing fields that are not the ``algorithm`` run's."""
    owners = field_owners(names[0])
    if not owners:
        return f"unknown config field(s) {names}"
    titles = [method_title(m) for m in owners]
    whose = titles[0] if len(titles) == 1 else ", ".join(titles[:-1]) + " and " + titles[-1]
    more = f" (and {', '.join('--' + _flag(n) for n in names[1:])})" if len(names) > 1 else ""
    return f"--{_flag(names[0])} is {_a(whose)} field{more}; {_a(method_title(algorithm))} run has none"


def _a(title: str) -> str:
    """'a DADS', 'an MBRL' (an initial capital read as a letter's name)."""
    vowel_sound = title[:1] in "AEFHILMNORSX" if title[:2].isupper() else title[:1] in "aeiou"
    return f"{'an' if vowel_sound else 'a'} {title}"


def _method_fields(cls: type, values: dict[str, Any], algorithm: str) -> Any:
    unknown = sorted(set(values) - _names(cls))
    if unknown:
        raise ConfigError(_foreign(unknown, algorithm))
    return cls(**values)


CHANGEABLE_ON_RESUME = ("total_env_steps", "checkpoint_every", "keep_every", "eval_every", "stop_when_flat",
                        "progress")  # fmt: skip
"""The fields a resume may change: the budget and its early stop, the checkpoint and evaluation
cadence, the progress bar. Every other field is the run's own (its models, environment, data,
seed): changing it on resume is refused (``resume_changes``). ``run_dir`` is where the run is
now (it may have moved)."""


def resume_changes(saved: TrainConfig, new: TrainConfig, where: str = "") -> dict[str, Any]:
    """The fields ``new`` changes from the run's ``saved`` config, {field: new value}; a change of
    a field outside ``CHANGEABLE_ON_RESUME`` (and ``run_dir``) is a ConfigError naming it (one
    line; ``where`` prefixes it, e.g. "--resume RUN")."""
    changes = {}
    old, now = saved.flat(), new.flat()
    for name in [*now, *(k for k in old if k not in now)]:
        before, after = old.get(name), now.get(name)
        if before == after or name == "run_dir":
            continue
        if name not in CHANGEABLE_ON_RESUME:
            allowed = ", ".join(f"--{_flag(k)}" for k in CHANGEABLE_ON_RESUME)
            raise ConfigError(f"{where}{': ' if where else ''}--{_flag(name)} cannot change on resume "
                              f"(the run has {before!r}, given {after!r}); a resume keeps the run's config "
                              f"except {allowed}: drop it, or start a new run")  # fmt: skip
        changes[name] = after
    return changes


def parse_env_kwargs(text: str) -> dict[str, Any]:
    """``--env-kwargs`` as a dict: '' is {}; otherwise a JSON object (ConfigError, one line)."""
    if not text:
        return {}
    try:
        value = json.loads(text)
    except (ValueError, RecursionError):
        raise ConfigError(f"--env-kwargs must be a JSON object, e.g. '{{\"ctrl_cost_weight\": 0.1}}', "
                          f"got {text[:60]!r}") from None  # fmt: skip
    if not isinstance(value, dict):
        raise ConfigError(f"--env-kwargs must be a JSON object, got {text[:60]!r}")
    return value


def parse_dims(text: str, name: str = "dims") -> tuple[int, ...]:
    """Parse '0,1' into (0, 1); '' into (). Raises ConfigError for anything else."""
    if text.strip() == "":
        return ()
    try:
        dims = tuple(int(t) for t in text.split(","))
    except ValueError:
        raise ConfigError(
            f"--{_flag(name)} must be comma-separated non-negative integers, got {text!r}"
        ) from None
    if any(d < 0 for d in dims) or len(set(dims)) != len(dims):
        raise ConfigError(f"--{_flag(name)} must be distinct non-negative integers, got {text!r}")
    return dims


def parse_global_dims(text: str) -> tuple[int, ...] | None:
    """``--global-dims``: None for '' (the environment's declared ones), () for 'none' (hide
    nothing), else ``parse_dims``'s indices."""
    given = text.strip()
    if given == "":
        return None
    if given == "none":
        return ()
    try:
        return parse_dims(text, "global_dims")
    except ConfigError as e:
        raise ConfigError(f"{e} (or 'none': hide nothing)") from None


def field_docs(cls: type | None = None) -> dict[str, str]:
    """The attribute docstrings of a config dataclass (default TrainConfig), by field name, its
    base classes' included (used for --help)."""
    docs: dict[str, str] = {}
    for klass in reversed((cls or TrainConfig).__mro__):
        if dataclasses.is_dataclass(klass):
            docs.update(_class_docs(klass))
    return docs


@cache
def _class_docs(cls: type) -> dict[str, str]:
    tree = ast.parse(textwrap.dedent(inspect.getsource(cls)))
    body = tree.body[0].body  # type: ignore[attr-defined]
    docs: dict[str, str] = {}
    for node, nxt in zip(body, body[1:], strict=False):
        if (
            isinstance(node, ast.AnnAssign)
            and isinstance(node.target, ast.Name)
            and isinstance(nxt, ast.Expr)
            and isinstance(nxt.value, ast.Constant)
            and isinstance(nxt.value.value, str)
        ):
            docs[node.target.id] = " ".join(nxt.value.value.split())
    return docs


_ANT = dict(env="ant", episode_length=200, skill_dim=2, xy_prior=True, hidden=512, num_envs=10)
_HUMANOID = dict(env="humanoid", episode_length=1000, skill_dim=5, xy_prior=False, hidden=1024)

PRESETS: dict[str, dict[str, Any]] = {
    "ant-xy-onpolicy": dict(
        _ANT, on_policy=True, collect_steps=2000, dynamics_steps=32, agent_steps=64,
        batch_size=256, gamma=0.995, importance_sampling=False, total_env_steps=20_000_000,
    ),  # released: 10,000 iterations x 2,000 steps
    "ant-xy-offpolicy": dict(
        _ANT, num_envs=5, on_policy=False, collect_steps=500, initial_collect_steps=2000,
        dynamics_steps=8, agent_steps=64, batch_size=256, buffer_size=10_000, gamma=0.99,
        importance_sampling=True, is_clip=10.0, total_env_steps=5_002_000,
    ),  # released: 2,000 initial + 10,000 iterations x 500 steps
    "humanoid-onpolicy": dict(
        _HUMANOID, num_envs=4, on_policy=True, collect_steps=4000, dynamics_steps=32,
        agent_steps=64, batch_size=256, gamma=0.995, importance_sampling=False,
        total_env_steps=50_000_000,
    ),
    "humanoid-offpolicy": dict(
        _HUMANOID, num_envs=2, on_policy=False, collect_steps=2000, initial_collect_steps=5000,
        dynamics_steps=16, agent_steps=128, batch_size=256, buffer_size=10_000, gamma=0.995,
        importance_sampling=False, total_env_steps=50_000_000,
    ),
    # The released HalfCheetah env is broken; these values are ours (docs/methods/dads.md,
    # "HalfCheetah"): 200-step episodes, 2-D continuous skills, the x prior with the rest of the
    # state as input (q(dx | s, z): of the three settings measured, the one whose skills run
    # forward and stay upright; x alone flips, full-observation dynamics barely runs), the
    # paper's 128 hidden units.
    "halfcheetah": dict(
        env="halfcheetah", episode_length=200, skill_dim=2, xy_prior=True, prior_state_input=True,
        hidden=128, num_envs=10, on_policy=True, collect_steps=2000, dynamics_steps=32,
        agent_steps=64, batch_size=256, gamma=0.995, total_env_steps=5_000_000,
    ),
    # Fast toy for tests and the demo: learns distinct, predictable skills in about a minute.
    "point-mass": dict(
        env="point-mass", episode_length=50, skill_dim=2, xy_prior=True, hidden=128,
        num_envs=8, on_policy=False, collect_steps=400, initial_collect_steps=1000,
        dynamics_steps=16, agent_steps=32, batch_size=256, buffer_size=20_000, gamma=0.99,
        importance_sampling=True, num_alt_skills=100, total_env_steps=40_000,
        checkpoint_every=20, eval_every=20,
    ),
}  # fmt: skip

# DADS with D = 20 discrete skills on Ant (paper fig. 7 left, "DADS-d"), the off-policy schedule.
PRESETS["ant-xy-discrete-offpolicy"] = dict(PRESETS["ant-xy-offpolicy"], skill_type="discrete", skill_dim=20)
PRESETS["point-mass-discrete"] = dict(PRESETS["point-mass"], skill_type="discrete", skill_dim=8)

# Opt-in, beyond the released configs (issue 18 part 4): the off-policy Ant schedule with the
# paper appendix's L = 500 alternatives (released: 100), one set of them per batch, 256-wide
# networks (a quarter of the 512-wide arithmetic), 2M env steps: the schedule of
# pretrained/ant-xy. Measured against the released schedules in docs/benchmarks.md section 10
# (until 2026-12-16 it had L = 100, which flattened above the released schedule's best).
PRESETS["ant-xy-fast"] = dict(
    PRESETS["ant-xy-offpolicy"], alt_sharing="batch", num_alt_skills=500, hidden=256,
    total_env_steps=2_002_000,
)

# DIAYN baselines (paper section 6): the DADS presets' schedules, networks and SAC,
# with the skill discriminator in the skill dynamics' place.
PRESETS["ant-xy-diayn-offpolicy"] = dict(PRESETS["ant-xy-offpolicy"], algorithm="diayn")
PRESETS["point-mass-diayn"] = dict(PRESETS["point-mass"], algorithm="diayn")
PRESETS["ant-xy-diayn-onpolicy"] = dict(PRESETS["ant-xy-onpolicy"], algorithm="diayn")
# DIAYN with discrete skills, the DIAYN paper's own prior (one-hot of D; D as DADS-d's): a
# continuous-skill DIAYN discriminator fits the ~50 skills of its buffer and mispredicts new ones
# (docs/reproduction.md, fig6-variance), a discrete one sees every skill many times per buffer.
PRESETS["ant-xy-diayn-discrete-offpolicy"] = dict(PRESETS["ant-xy-diayn-offpolicy"], skill_type="discrete",
                                                  skill_dim=20)  # fmt: skip
PRESETS["point-mass-diayn-discrete"] = dict(PRESETS["point-mass-diayn"], skill_type="discrete", skill_dim=8)


def preset_config(name: str, **overrides: Any) -> TrainConfig:
    """The named preset with overrides applied (not yet validated). A preset's value of a field
    the run's method does not have is left out (a DIAYN run on a DADS preset's schedule keeps no
    DADS fields); an override of one is refused."""
    if name not in PRESETS:
        raise ConfigError(f"unknown preset {name!r}; choose one of {', '.join(PRESETS)}")
    nested = overrides.pop("method", None)  # a TrainConfig's own fields, e.g. from cfg.__dict__
    if nested is not None:
        overrides = {**(nested if isinstance(nested, dict) else dataclasses.asdict(nested)), **overrides}
    algorithm = overrides.get("algorithm", PRESETS[name].get("algorithm", "dads"))
    try:
        own = _names(config_class(algorithm))
    except ConfigError:
        own = set()
    base = {k: v for k, v in PRESETS[name].items() if k in _names(TrainConfig) or k in own}
    return TrainConfig.from_dict({**base, **overrides})
