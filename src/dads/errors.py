"""The errors the command line turns into one line on stderr and a non-zero exit status."""


class ConfigError(ValueError):
    """A configuration or command-line value is not allowed. One line naming the value (exit 2)."""


class CheckpointError(RuntimeError):
    """A checkpoint is missing, corrupt or does not fit the model it is loaded into (exit 2)."""


class NumericsError(RuntimeError):
    """Training produced a non-finite loss or parameter; the run stops and its last good
    checkpoint stays (exit 3)."""


class CheckpointMismatch(CheckpointError):
    """A readable checkpoint written for a different architecture (never skipped silently)."""


NO_SKILL_DYNAMICS = {
    "hierarchical": "a hierarchical run: a meta-controller for one goal, with no skill dynamics "
                    "to plan with (see its metrics.csv eval_delta, or dads analyze --figure "
                    "hierarchical)",
    "diayn": "a DIAYN run: it learns a skill discriminator, not skill dynamics, so it cannot "
             "plan zero-shot (plan with a DADS run)",
    "gcrl": "a goal-conditioned RL run: a policy told the goal, with no skill dynamics",
    "mbrl": "a model-based RL run: an action model p(s' | s, a), with no skills",
}  # fmt: skip
"""Why a run of each algorithm has no skill dynamics (``dads.runs.Models.dynamics``); ``dads plan``
and ``dads evaluate`` refuse the first two from config.json alone, before loading anything (GCRL
and MBRL runs plan with their own policy or model)."""
