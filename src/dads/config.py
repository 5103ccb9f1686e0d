"""Typed configuration for a DADS run, and the named presets of the released code.

One flat dataclass, CleanRL style: each field has a docstring (shown by ``dads train --help``).
Presets are sets of overrides over the defaults; any field can be overridden from the CLI.
The preset values are the ones of ``shared/spec/dads-spec.md`` section 4.
"""

from __future__ import annotations

import ast
import dataclasses
import inspect
import json
import math
from dataclasses import dataclass
from functools import cache
from typing import Any

from dads.errors import ConfigError
from dads.method import get_method, method_for, method_names

__all__ = ["CHANGEABLE_ON_RESUME", "MAX_FLOAT", "MAX_INT", "PRESETS", "UPPER_BOUNDS", "ConfigError",
           "TrainConfig", "parse_dims", "preset_config", "resume_changes"]  # fmt: skip

MAX_INT = 2**53
"""No integer setting comes near this (exact in float64, far inside int64): any integer field
beyond +-MAX_INT is refused by ``validate`` and by the reader of config.json alike."""
MAX_FLOAT = 1e15
"""No real-valued setting (rates, scales, the arena) comes near this; 1e308 would overflow float32.
Beyond it ``validate`` and the reader of config.json both refuse."""
UPPER_BOUNDS: dict[str, int] = {
    "hold_steps": 10_000, "ensemble_size": 64, "plan_horizon": 1_000, "plan_candidates": 65_536,
    "plan_refinements": 100, "episode_length": 100_000, "num_envs": 1_024, "skill_dim": 256,
    "num_experts": 64, "dynamics_steps": 10_000, "num_alt_skills": 10_000, "hidden": 4_096,
    "agent_steps": 10_000, "batch_size": 16_384, "collect_steps": 1_000_000,
    "initial_collect_steps": 10_000_000, "buffer_size": 10_000_000, "total_env_steps": 10**12,
    "checkpoint_every": 1_000_000, "eval_skills": 1_024,
}  # fmt: skip
"""The upper bound of every size flag (each stated in its field's docstring, so in ``--help``),
checked by ``validate`` before anything is written. Each is generously above every preset and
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
    'mbrl' (a PETS-style model p(s' | s, a) planned with MPPI over actions; ``dads mbrl``)."""
    skills_run: str = ""
    """Hierarchical only: the run directory (DADS or DIAYN) whose frozen skill policy the
    meta-controller commands."""
    goal: str = ""
    """Hierarchical: the goal 'x,y' the meta-controller is trained to reach; MBRL strong-oracle:
    the one goal its planner collects data for (and is tested on)."""
    hold_steps: int = 10
    """Hierarchical only: H_Z, environment steps each chosen skill is held (the paper: 10). At
    most 10,000."""
    goal_reward: str = "dense"
    """GCRL only: 'dense' -||g - u|| or 'sparse' 1[||u - g|| <= 1.5]."""
    goal_range: float = 10.0
    """GCRL and MBRL weak-oracle: training goals are drawn from Uniform[-goal_range, goal_range]^2
    at the start of every episode (the paper: 10 for GCRL, the test set's 15 for WO-MBRL)."""
    mbrl_variant: str = "random"
    """MBRL only: 'random' (rMBRL, data from uniformly random actions), 'weak-oracle' (WO-MBRL,
    the planner's data for a goal drawn every episode) or 'strong-oracle' (SO-MBRL, the planner's
    data for the one --goal)."""
    ensemble_size: int = 3
    """MBRL only: members of the probabilistic ensemble (the paper: 3). At most 64."""
    plan_horizon: int = 20
    """MBRL only: MPPI planning horizon in actions (the paper: 20). At most 1,000."""
    plan_candidates: int = 64
    """MBRL only: action sequences sampled per MPPI refinement. At most 65,536."""
    plan_refinements: int = 2
    """MBRL only: MPPI refinements per decision (one decision per environment step). At most 100."""
    plan_dtype: str = "float32"
    """MBRL only: matmul dtype of the action planner's ensemble rollouts: 'float32' (exact) or
    'bfloat16' (opt-in approximation, float32 accumulation; training stays float32; measured in
    docs/benchmarks.md)."""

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
    prior_state_input: bool = False
    """With the x-y prior: also feed the (non-global) state to the skill dynamics. False is the
    faithful mode of the released code, q(dxy | z) with no state input."""
    num_experts: int = 4
    """Gaussian experts in the skill-dynamics mixture. At most 64."""
    learn_variance: bool = False
    """Learn the experts' std (clipped to [0.3, 10]) instead of the fixed identity covariance."""
    dynamics_lr: float = 3e-4
    """Adam learning rate of the skill dynamics (MBRL: of the ensemble)."""
    dynamics_steps: int = 32
    """Skill-dynamics gradient steps per iteration (MBRL: the ensemble's). At most 10,000."""
    importance_sampling: bool = False
    """Weight the dynamics loss by clipped pi_now/pi_old ratios (off-DADS)."""
    is_clip: float = 10.0
    """eps of the importance-weight clip [1/eps, eps]; must be >= 1."""
    discriminator_input: str = "state"
    """DIAYN only: what its skill discriminator reads. 'state' (DIAYN as published): the x-y of s'
    under the x-y prior (where the agent is), else s' without its global coordinates. 'delta'
    (opt-in, not in the DIAYN paper): the same dims of s' - s, the step's displacement, as DADS's
    x-y prior reads (the policy and critics never see the global x-y, so they cannot tell what a
    reward on where the agent is depends on; a displacement they can: it is the velocity)."""
    discriminator_noise: float = 0.0
    """DIAYN only (opt-in, not in the DIAYN paper): std of Gaussian noise added to the skill
    discriminator's input while it is trained, in the input's units (metres of x-y under the x-y
    prior). Skills that end closer together than this cannot be told apart, so DIAYN's reward
    grows with how far the skills separate; 0 (default) is DIAYN as published."""
    discriminator_noise_final: float = 0.0
    """DIAYN only (opt-in): anneal the discriminator's input noise linearly from
    --discriminator-noise at its first update to this std at the end of
    --discriminator-noise-anneal-steps env steps of training, and hold it there: skills first
    separate by a little, then must keep separating to stay distinguishable. 0 (default): no
    annealing, the noise stays at --discriminator-noise."""
    discriminator_noise_anneal_steps: int = 1_000_000
    """DIAYN with --discriminator-noise-final only: the env steps of training (after the initial
    collection) over which the noise is annealed; the discriminator makes --dynamics-steps updates
    per --collect-steps env steps, so the annealing ends at update
    anneal_steps * dynamics_steps / collect_steps."""

    # ---- intrinsic reward --------------------------------------------------------------------
    num_alt_skills: int = 100
    """L: alternative skills per transition for the marginal (continuous skills). At most 10,000."""
    reward_form: str = "code"
    """'code' (log(L+1) - log(1 + sum exp(clip(dlogq)))) or 'paper' (eq. 6)."""
    reward_dtype: str = "float32"
    """Matmul dtype of the reward's skill-dynamics forward passes: 'float32' (exact) or
    'bfloat16' (opt-in approximation, 1.7-4.4x faster on CPUs with bf16 units; docs/benchmarks.md)."""

    alt_sharing: str = "per-transition"
    """'per-transition' (released: L fresh alternatives for each transition) or 'batch' (opt-in,
    state-free skill dynamics only: one pool of L fresh alternatives per reward computation,
    shared by the batch; L forward passes instead of N x L, same per-transition distribution)."""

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

    # ------------------------------------------------------------------------------------------
    def validate(self) -> TrainConfig:
        """Raise ConfigError (one line) for any value that is not allowed."""
        positive = [
            "episode_length", "num_envs", "skill_dim", "num_experts", "dynamics_steps",
            "num_alt_skills", "hidden", "agent_steps", "batch_size", "collect_steps",
            "buffer_size", "total_env_steps", "checkpoint_every", "eval_skills",
        ]  # fmt: skip
        for name in positive:
            if getattr(self, name) < 1:
                raise ConfigError(f"--{_flag(name)} must be >= 1, got {getattr(self, name)}")
        for name, bound in UPPER_BOUNDS.items():
            if getattr(self, name) > bound:
                raise ConfigError(f"--{_flag(name)} must be <= {bound:,}, got {getattr(self, name):,}")
        for f in dataclasses.fields(self):  # NaN and inf are never meaningful here
            v = getattr(self, f.name)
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
        if self.discriminator_input not in ("state", "delta"):
            raise ConfigError("--discriminator-input must be 'state' or 'delta', got "
                              f"{self.discriminator_input!r}")  # fmt: skip
        if not self.discriminator_noise >= 0.0:
            raise ConfigError(f"--discriminator-noise must be >= 0, got {self.discriminator_noise}")
        if not self.discriminator_noise_final >= 0.0:
            raise ConfigError("--discriminator-noise-final must be >= 0, got "
                              f"{self.discriminator_noise_final}")  # fmt: skip
        if self.discriminator_noise_final and self.discriminator_noise_anneal_steps < 1:
            raise ConfigError("--discriminator-noise-anneal-steps must be >= 1, got "
                              f"{self.discriminator_noise_anneal_steps}")  # fmt: skip
        if not self.is_clip >= 1.0:
            raise ConfigError(f"--is-clip (eps) must be >= 1, got {self.is_clip}")
        parse_env_kwargs(self.env_kwargs)
        if self.skill_type not in ("continuous", "discrete"):
            raise ConfigError(
                f"--skill-type must be 'continuous' or 'discrete', got {self.skill_type!r}"
            )
        if self.skill_type == "discrete" and self.skill_dim > 128:
            raise ConfigError(f"--skill-dim must be <= 128 for discrete skills, got {self.skill_dim}")
        for name in ("reward_dtype", "sac_dtype", "plan_dtype"):
            if getattr(self, name) not in ("float32", "bfloat16"):
                flag = "--" + name.replace("_", "-")
                raise ConfigError(f"{flag} must be 'float32' or 'bfloat16', got {getattr(self, name)!r}")
        method = method_for(self)
        method.validate(self)  # the method's own checks (dads.methods)
        if self.stop_when_flat and not method.flat_metric:
            which = ", ".join(n for n in method_names() if get_method(n).flat_metric)
            raise ConfigError(f"--stop-when-flat needs a training-time goal-reaching evaluation "
                              f"({which} runs have one); a {method.name} run has none")  # fmt: skip
        if self.stop_when_flat and not self.eval_every:
            raise ConfigError("--stop-when-flat needs --eval-every > 0 (it watches the evaluations)")
        if self.goal_reward not in ("dense", "sparse"):
            raise ConfigError(f"--goal-reward must be 'dense' or 'sparse', got {self.goal_reward!r}")
        if not self.goal_range > 0:
            raise ConfigError(f"--goal-range must be > 0, got {self.goal_range}")
        if self.alt_sharing not in ("per-transition", "batch"):
            raise ConfigError(
                f"--alt-sharing must be 'per-transition' or 'batch', got {self.alt_sharing!r}"
            )
        if self.alt_sharing == "batch" and (not self.xy_prior or self.prior_state_input):
            why = "--no-xy-prior" if not self.xy_prior else "--prior-state-input"
            raise ConfigError(f"--alt-sharing batch needs state-free skill dynamics (the faithful "
                              f"x-y prior); with {why} the network sees each transition's state, "
                              "so a shared pool saves no forward passes")  # fmt: skip
        if self.reward_form not in ("code", "paper"):
            raise ConfigError(f"--reward-form must be 'code' or 'paper', got {self.reward_form!r}")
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
        return json.dumps(dataclasses.asdict(self), indent=2, sort_keys=True)

    @classmethod
    def from_dict(cls, data: dict[str, Any]) -> TrainConfig:
        known = {f.name for f in dataclasses.fields(cls)}
        unknown = sorted(set(data) - known)
        if unknown:
            raise ConfigError(f"unknown config field(s) {unknown}")
        return cls(**data)


def _flag(name: str) -> str:
    return name.replace("_", "-")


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
    for f in dataclasses.fields(TrainConfig):
        before, after = getattr(saved, f.name), getattr(new, f.name)
        if before == after or f.name == "run_dir":
            continue
        if f.name not in CHANGEABLE_ON_RESUME:
            allowed = ", ".join(f"--{_flag(k)}" for k in CHANGEABLE_ON_RESUME)
            raise ConfigError(f"{where}{': ' if where else ''}--{_flag(f.name)} cannot change on resume "
                              f"(the run has {before!r}, given {after!r}); a resume keeps the run's config "
                              f"except {allowed}: drop it, or start a new run")  # fmt: skip
        changes[f.name] = after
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


@cache
def field_docs() -> dict[str, str]:
    """The attribute docstrings of TrainConfig, by field name (used for --help)."""
    tree = ast.parse(inspect.getsource(TrainConfig))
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
    # The released HalfCheetah env is broken; these values are ours (see README): 200-step
    # episodes, 2-D continuous skills, the x prior (q(dx | z); full-observation dynamics learned
    # no running in 1.9M steps), paper's 128 hidden units.
    "halfcheetah": dict(
        env="halfcheetah", episode_length=200, skill_dim=2, xy_prior=True, hidden=128,
        num_envs=10, on_policy=True, collect_steps=2000, dynamics_steps=32, agent_steps=64,
        batch_size=256, gamma=0.995, total_env_steps=5_000_000,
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
# DIAYN with discrete skills, the DIAYN paper's own prior (one-hot of D; D as DADS-d's): a
# continuous-skill DIAYN discriminator fits the ~50 skills of its buffer and mispredicts new ones
# (docs/reproduction.md, fig6-variance), a discrete one sees every skill many times per buffer.
PRESETS["ant-xy-diayn-discrete-offpolicy"] = dict(PRESETS["ant-xy-diayn-offpolicy"], skill_type="discrete",
                                                  skill_dim=20)  # fmt: skip
PRESETS["point-mass-diayn-discrete"] = dict(PRESETS["point-mass-diayn"], skill_type="discrete", skill_dim=8)


def preset_config(name: str, **overrides: Any) -> TrainConfig:
    """The named preset with overrides applied (not yet validated)."""
    if name not in PRESETS:
        raise ConfigError(f"unknown preset {name!r}; choose one of {', '.join(PRESETS)}")
    values = {**PRESETS[name], **overrides}
    return TrainConfig.from_dict(values)
