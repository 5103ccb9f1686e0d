"""Zero-shot navigation along a training run: dense MPPI Delta and the fraction of episodes that
reached the goal on the six paper goals (200 steps, `dads evaluate --protocol paper-goals`) for
every checkpoint kept along the run (`dads train --keep-every STEPS`) and the newest, against env
steps and training hours; prints the first checkpoint below Delta 0.5 and 0.35 (the "time to
navigable skills" row of docs/benchmarks.md).

    python bench/navigation_curve.py RUN [CHECKPOINT_DIR] [--seeds 3] [--random-baseline] [--out DIR]

A thin call of `dads.protocols.evaluate_along`, the function behind
`dads evaluate --run RUN --along --protocol paper-goals --reward dense --seeds 3`, with the same
outputs and cache (default DIR: RUN/eval/along-paper-goals: curve.csv|json|png; checkpoints
already evaluated with the same options are not evaluated again). CHECKPOINT_DIR: instead of the
kept ones, the ckpt_*.npz files of RUN in that directory (e.g. copied aside from a run trained
without --keep-every). --random-baseline adds random skills at every checkpoint.
"""

from __future__ import annotations

import argparse
import json
import sys
from pathlib import Path

from dads.errors import ConfigError
from dads.protocols import evaluate_along
from dads.runs import CKPT_RE

THRESHOLDS = (0.5, 0.35)


def main() -> None:
    p = argparse.ArgumentParser()
    p.add_argument("run")
    p.add_argument("checkpoints", nargs="?", default=None)
    p.add_argument("--seeds", type=int, default=3)
    p.add_argument("--random-baseline", action="store_true")
    p.add_argument("--out", default=None)
    ns = p.parse_args()
    files = None
    if ns.checkpoints is not None:
        files = sorted((c for c in Path(ns.checkpoints).glob("ckpt_*.npz") if CKPT_RE.search(c.name)),
                       key=lambda c: int(CKPT_RE.search(c.name).group(1)))  # fmt: skip
    try:
        curve = evaluate_along(Path(ns.run), "paper-goals", ns.out and Path(ns.out), ("dense",),
                               tuple(range(ns.seeds)), 200, random_baseline=ns.random_baseline,
                               checkpoints=files, log=lambda m: print(m, file=sys.stderr))  # fmt: skip
    except ConfigError as e:
        sys.exit(f"navigation_curve: {e}")
    first = {}
    for thr in THRESHOLDS:
        delta = lambda c: c["results"]["dense/planner"]["delta_mean"]  # noqa: E731
        hit = next((c for c in curve["checkpoints"] if delta(c) < thr), None)
        first[f"first_below_{thr}"] = None if hit is None else {
            "env_steps": hit["env_steps"], "train_hours": hit["train_hours"]}  # fmt: skip
    print(json.dumps({"checkpoints": len(curve["checkpoints"]), "evaluated": curve["evaluated"], **first,
                      "rows": [{"env_steps": c["env_steps"], "train_hours": c["train_hours"], **c["results"]}
                               for c in curve["checkpoints"]]}, indent=2))  # fmt: skip


if __name__ == "__main__":
    main()
