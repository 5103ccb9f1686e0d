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
