"""What shared alternatives (--alt-sharing batch) do to what is learned: the point-mass preset
(faithful x-y prior, so the skill dynamics is state-free) trained with per-transition
alternatives (the released behaviour) and with one shared pool per reward computation, over
several seeds: eval reward, distinctness, one-step prediction error, zero-shot planning Delta
(dense MPPI to the demo's four quadrant goals, 100 steps) and wall time.

    python bench/alt_sharing_learning.py [SEEDS]      # default 3 seeds
"""

from __future__ import annotations

import sys
import tempfile

import numpy as np
from _common import save

from dads.config import preset_config
from dads.demo import QUADRANT_GOALS
from dads.runs import load_run
from dads.trainer import train
from dads.zero_shot import navigate

VARIANTS = {"per-transition": {}, "batch": {"alt_sharing": "batch"}}
KEYS = ("eval_reward", "eval_distinctness", "eval_prediction_error", "planning_delta", "seconds")

if __name__ == "__main__":
    seeds = int(sys.argv[1]) if len(sys.argv) > 1 else 3
    rows = []
    for name, overrides in VARIANTS.items():
        runs = []
        for seed in range(seeds):
            with tempfile.TemporaryDirectory() as d:
                cfg = preset_config("point-mass", run_dir=f"{d}/run", seed=seed, progress=False, **overrides)
                summary = train(cfg)
                res = navigate(load_run(f"{d}/run"), QUADRANT_GOALS, steps=100, seed=seed)
                summary["planning_delta"] = float(np.mean([m["delta"] for m in res.metrics]))
                runs.append(summary)
        row = {"variant": name, "seeds": seeds}
        for k in KEYS:
            vals = [r[k] for r in runs]
            row[k] = {"mean": round(float(np.mean(vals)), 3), "std": round(float(np.std(vals)), 3),
                      "min": round(float(np.min(vals)), 3), "max": round(float(np.max(vals)), 3),
                      "values": [round(float(v), 3) for v in vals]}  # fmt: skip
        rows.append(row)
        print(row, flush=True)
    save("alt_sharing_learning", {"preset": "point-mass", "rows": rows})
