"""How one training iteration's time grows with the number of parallel environments, the number
L of alternative skills and the hidden width (ant-xy-offpolicy schedule: 500 steps collected,
8 dynamics + 64 SAC updates of batch 256), so users can size runs.

    python bench/scaling.py
"""

from __future__ import annotations

import tempfile

import numpy as np
from _common import save

from dads.config import preset_config
from dads.metrics import read_metrics
from dads.trainer import train


def seconds_per_iteration(**overrides) -> float:
    with tempfile.TemporaryDirectory() as d:
        cfg = preset_config("ant-xy-offpolicy", run_dir=f"{d}/run", total_env_steps=2000 + 4 * 500,
                            progress=False, eval_every=0, checkpoint_every=10**6, **overrides)  # fmt: skip
        train(cfg)
        rows = read_metrics(f"{d}/run")
    return float(np.median([500 / r["env_steps_per_s"] for r in rows[1:]]))


if __name__ == "__main__":
    rows = []
    for name, values in (("num_envs", (1, 5, 20)), ("num_alt_skills", (10, 100, 500)),
                         ("hidden", (128, 256, 512))):  # fmt: skip
        for v in values:
            rows.append({"vary": name, "value": v,
                         "s_per_iteration": round(seconds_per_iteration(**{name: v}), 3)})  # fmt: skip
    save("scaling", {"rows": rows})
