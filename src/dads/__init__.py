"""dads: Dynamics-Aware Unsupervised Discovery of Skills (Sharma et al., ICLR 2020) in JAX.

Importing ``dads`` registers the built-in methods (``dads.methods.METHODS``), as importing
gymnasium registers its environments."""

from dads import methods as _methods  # noqa: F401 - registers the built-in methods
from dads.config import PRESETS, ConfigError, TrainConfig, preset_config
from dads.intrinsic_reward import intrinsic_reward
from dads.trainer import train

__all__ = ["PRESETS", "ConfigError", "TrainConfig", "intrinsic_reward", "preset_config", "train"]
__version__ = "0.1.0"
