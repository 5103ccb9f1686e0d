"""The config fields of the built-in methods, one small dataclass each (``Method.config``).

``TrainConfig`` (``dads.config``) holds what every method shares; a run's own method's fields are
``cfg.method`` (an instance of one of these), nested under "method" in its config.json and flat on
the command line (``--num-alt-skills 500``). Each field's docstring is its ``--help``; ``TITLE``
names the method in ``--help``'s groups and in the refusal of another method's flag ("--plan-horizon
is an MBRL field; a DADS run has none"); ``BOUNDS`` and ``POSITIVE`` are its size checks and
``check(cfg)`` its other checks of single fields, run by ``TrainConfig.validate`` (the method's
``validate`` checks what needs its models or files). ``COMMAND`` (``CommandFlags``) says what a
method with a command of its own (``dads hierarchical``, ``gcrl``, ``mbrl``) takes as flags: the
command line builds that command's parser from it and the dataclasses' fields.

These five live in one module that imports no JAX, so that ``dads train --help`` and a bad flag are
answered before JAX is imported (``dads/__init__.py`` hands the registry ``CONFIGS``). A method of
your own declares its config dataclass in its own module (docs/architecture.md, "Adding a method").
"""

from __future__ import annotations

from dataclasses import dataclass, field
from typing import Any, ClassVar

from dads.config import ConfigError, TrainConfig


@dataclass(frozen=True)
class CommandFlags:
    """The flags of a method's own command (``dads hierarchical|gcrl|mbrl``): every field of the
    method's config, the ``shared`` fields of ``TrainConfig``, and ``--resume RUN`` and
    ``--print-config``. The rest of a run's config comes from the method's defaults."""

    shared: tuple[str, ...]
    """The ``TrainConfig`` fields it takes as flags."""
    renamed: dict[str, str] = field(default_factory=dict)
    """Its flag names of fields that it names otherwise, {field: flag without --} (``dads mbrl
    --variant`` for ``mbrl_variant``)."""
    default_env: str = ""
    """Its ``--env`` default (one of ``shared``); '' when the command has no ``--env``."""
    run_dir: str = ""
    """Its ``--run-dir`` default."""

    def flag(self, name: str) -> str:
        """The command's flag of the field ``name``, e.g. '--variant'."""
        return "--" + self.renamed.get(name, name).replace("_", "-")


_BASELINE_SHARED = ("total_env_steps", "run_dir", "seed", "episode_length", "num_envs", "hidden",
                    "batch_size", "collect_steps", "initial_collect_steps", "buffer_size", "eval_every",
                    "stop_when_flat", "checkpoint_every", "keep_every", "arena_size", "progress")  # fmt: skip
"""The shared fields of ``dads gcrl`` and ``dads mbrl`` (episodes, widths, schedule, budget, files)."""


def _choice(flag: str, value: str, choices: tuple[str, ...]) -> None:
    if value not in choices:
        quoted = " or ".join(f"'{c}'" for c in choices)
        raise ConfigError(f"{flag} must be {quoted}, got {value!r}")


@dataclass(frozen=True)
class DADSConfig:
    """DADS's fields: the alternative skills of its reward and its skill-dynamics network."""

    TITLE: ClassVar[str] = "DADS"
    BOUNDS: ClassVar[dict[str, int]] = {"num_experts": 64, "num_alt_skills": 10_000}
    POSITIVE: ClassVar[tuple[str, ...]] = ("num_experts", "num_alt_skills")

    prior_state_input: bool = False
    """With the x-y prior: also feed the (non-global) state to the skill dynamics. False is the
    faithful mode of the released code, q(dxy | z) with no state input."""
    num_experts: int = 4
    """Gaussian experts in the skill-dynamics mixture. At most 64."""
    learn_variance: bool = False
    """Learn the experts' std (clipped to [0.3, 10]) instead of the fixed identity covariance."""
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

    def check(self, cfg: TrainConfig) -> None:
        _choice("--reward-dtype", self.reward_dtype, ("float32", "bfloat16"))
        _choice("--alt-sharing", self.alt_sharing, ("per-transition", "batch"))
        if self.alt_sharing == "batch" and (not cfg.xy_prior or self.prior_state_input):
            why = "--no-xy-prior" if not cfg.xy_prior else "--prior-state-input"
            raise ConfigError(f"--alt-sharing batch needs state-free skill dynamics (the faithful "
                              f"x-y prior); with {why} the network sees each transition's state, "
                              "so a shared pool saves no forward passes")  # fmt: skip
        _choice("--reward-form", self.reward_form, ("code", "paper"))


@dataclass(frozen=True)
class DIAYNConfig:
    """DIAYN's fields: its skill discriminator's input and the opt-in noise on it."""

    TITLE: ClassVar[str] = "DIAYN"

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

    def check(self, cfg: TrainConfig) -> None:
        del cfg
        _choice("--discriminator-input", self.discriminator_input, ("state", "delta"))
        if not self.discriminator_noise >= 0.0:
            raise ConfigError(f"--discriminator-noise must be >= 0, got {self.discriminator_noise}")
        if not self.discriminator_noise_final >= 0.0:
            raise ConfigError("--discriminator-noise-final must be >= 0, got "
                              f"{self.discriminator_noise_final}")  # fmt: skip
        if self.discriminator_noise_final and self.discriminator_noise_anneal_steps < 1:
            raise ConfigError("--discriminator-noise-anneal-steps must be >= 1, got "
                              f"{self.discriminator_noise_anneal_steps}")  # fmt: skip


@dataclass(frozen=True)
class HierarchicalConfig:
    """The meta-controller's fields (``dads hierarchical``)."""

    TITLE: ClassVar[str] = "meta-controller"
    BOUNDS: ClassVar[dict[str, int]] = {"hold_steps": 10_000}
    COMMAND: ClassVar[CommandFlags] = CommandFlags(
        shared=("total_env_steps", "run_dir", "seed", "episode_length", "num_envs", "hidden",
                "agent_steps", "batch_size", "collect_steps", "initial_collect_steps", "buffer_size",
                "reward_scale", "gamma", "eval_every", "stop_when_flat", "checkpoint_every", "progress"),
        renamed={"skills_run": "run"}, run_dir="runs/hierarchical")  # fmt: skip

    skills_run: str = ""
    """The run directory (DADS or DIAYN) whose frozen skill policy the meta-controller commands
    (``dads hierarchical --run``)."""
    goal: str = ""
    """The goal 'x,y' the meta-controller is trained to reach."""
    hold_steps: int = 10
    """H_Z, environment steps each chosen skill is held (the paper: 10). At most 10,000."""


@dataclass(frozen=True)
class GCRLConfig:
    """Goal-conditioned SAC's fields (``dads gcrl``)."""

    TITLE: ClassVar[str] = "GCRL"
    COMMAND: ClassVar[CommandFlags] = CommandFlags(
        shared=("env", *_BASELINE_SHARED, "agent_steps", "reward_scale", "gamma", "actor_lr", "critic_lr"),
        renamed={"goal_reward": "reward"}, default_env="ant", run_dir="runs/gcrl")  # fmt: skip

    goal_reward: str = "dense"
    """'dense' -||g - u|| or 'sparse' 1[||u - g|| <= 1.5]."""
    goal_range: float = 10.0
    """Training goals are drawn from Uniform[-goal_range, goal_range]^2 at the start of every
    episode (the paper: 10)."""

    def check(self, cfg: TrainConfig) -> None:
        del cfg
        _choice("--goal-reward (dads gcrl --reward)", self.goal_reward, ("dense", "sparse"))
        if not self.goal_range > 0:
            raise ConfigError(f"--goal-range must be > 0, got {self.goal_range}")


@dataclass(frozen=True)
class MBRLConfig:
    """Model-based RL's fields (``dads mbrl``): its variant, ensemble and action planner."""

    TITLE: ClassVar[str] = "MBRL"
    BOUNDS: ClassVar[dict[str, int]] = {"ensemble_size": 64, "plan_horizon": 1_000, "plan_candidates": 65_536,
                                        "plan_refinements": 100}  # fmt: skip
    POSITIVE: ClassVar[tuple[str, ...]] = ()  # the method's own check says "--variant ..." first
    COMMAND: ClassVar[CommandFlags] = CommandFlags(
        shared=("env", *_BASELINE_SHARED, "dynamics_lr", "dynamics_steps"),
        renamed={"mbrl_variant": "variant"}, default_env="ant", run_dir="runs/mbrl")  # fmt: skip

    mbrl_variant: str = "random"
    """'random' (rMBRL, data from uniformly random actions), 'weak-oracle' (WO-MBRL, the planner's
    data for a goal drawn every episode) or 'strong-oracle' (SO-MBRL, the planner's data for the
    one --goal)."""
    goal: str = ""
    """Strong-oracle: the one goal 'x,y' its planner collects data for (and is tested on)."""
    goal_range: float = 10.0
    """Weak-oracle: training goals are drawn from Uniform[-goal_range, goal_range]^2 at the start of
    every episode (the paper: the test set's 15); the random-goals evaluation scales with it."""
    ensemble_size: int = 3
    """Members of the probabilistic ensemble (the paper: 3). At most 64."""
    plan_horizon: int = 20
    """MPPI planning horizon in actions (the paper: 20). At most 1,000."""
    plan_candidates: int = 64
    """Action sequences sampled per MPPI refinement. At most 65,536."""
    plan_refinements: int = 2
    """MPPI refinements per decision (one decision per environment step). At most 100."""
    plan_dtype: str = "float32"
    """Matmul dtype of the action planner's ensemble rollouts: 'float32' (exact) or 'bfloat16'
    (opt-in approximation, float32 accumulation; training stays float32; measured in
    docs/benchmarks.md)."""

    def check(self, cfg: TrainConfig) -> None:
        del cfg
        _choice("--plan-dtype", self.plan_dtype, ("float32", "bfloat16"))
        if not self.goal_range > 0:
            raise ConfigError(f"--goal-range must be > 0, got {self.goal_range}")


CONFIGS: dict[str, Any] = {"dads": DADSConfig, "diayn": DIAYNConfig, "hierarchical": HierarchicalConfig,
                           "gcrl": GCRLConfig, "mbrl": MBRLConfig}  # fmt: skip
"""The built-in methods' config dataclasses by ``--algorithm`` name, in ``--help``'s order (each
method module sets its own as ``Method.config``; the registry reads this before importing them)."""
