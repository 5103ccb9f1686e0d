"""What the opt-in bf16 matmuls do to what is learned: the point-mass preset trained in full
(float32), with bf16 rewards (--reward-dtype bfloat16) and with bf16 rewards and bf16 SAC
(--sac-dtype bfloat16 too), over several seeds; the eval reward, distinctness and one-step
prediction error of each, and the wall time. The speed side is in sac_throughput.py,
reward_throughput.py and loop_throughput.py.

    python bench/bf16_effect.py [SEEDS]      # default 3 seeds
"""

from __future__ import annotations

import sys

from _common import point_mass_seeds, save

VARIANTS = {
    "float32": {},
    "bf16 rewards": {"reward_dtype": "bfloat16"},
    "bf16 rewards + bf16 SAC": {"reward_dtype": "bfloat16", "sac_dtype": "bfloat16"},
}
KEYS = ("eval_reward", "eval_distinctness", "eval_prediction_error", "seconds")

if __name__ == "__main__":
    seeds = int(sys.argv[1]) if len(sys.argv) > 1 else 3
    save("bf16_effect", {"preset": "point-mass", "rows": point_mass_seeds(VARIANTS, seeds, KEYS)})
