"""What shared alternatives (--alt-sharing batch) do to what is learned: the point-mass preset
(faithful x-y prior, so the skill dynamics is state-free) trained with per-transition
alternatives (the released behaviour) and with one shared pool per reward computation, over
several seeds: eval reward, distinctness, one-step prediction error, zero-shot planning Delta
(dense MPPI to the demo's four quadrant goals, 100 steps) and wall time.

    python bench/alt_sharing_learning.py [SEEDS]      # default 3 seeds
"""

from __future__ import annotations

import sys

import numpy as np
from _common import point_mass_seeds, save

from dads.demo import QUADRANT_GOALS
from dads.runs import load_run
from dads.zero_shot import navigate

VARIANTS = {"per-transition": {}, "batch": {"alt_sharing": "batch"}}
KEYS = ("eval_reward", "eval_distinctness", "eval_prediction_error", "planning_delta", "seconds")

def planning_delta(run_dir: str, seed: int, summary: dict) -> None:
    res = navigate(load_run(run_dir), QUADRANT_GOALS, steps=100, seed=seed)
    summary["planning_delta"] = float(np.mean([m["delta"] for m in res.metrics]))


if __name__ == "__main__":
    seeds = int(sys.argv[1]) if len(sys.argv) > 1 else 3
    rows = point_mass_seeds(VARIANTS, seeds, KEYS, after=planning_delta)
    save("alt_sharing_learning", {"preset": "point-mass", "rows": rows})
