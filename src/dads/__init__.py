"""dads: Dynamics-Aware Unsupervised Discovery of Skills (Sharma et al., ICLR 2020) in JAX."""

from dads.config import PRESETS, ConfigError, TrainConfig, preset_config
from dads.intrinsic_reward import intrinsic_reward

__all__ = ["PRESETS", "ConfigError", "TrainConfig", "intrinsic_reward", "preset_config", "train"]
__version__ = "0.1.0"


def train(cfg: TrainConfig):
    """Train DADS skills (see dads.trainer.train)."""
    from dads.trainer import train as _train

    return _train(cfg)
