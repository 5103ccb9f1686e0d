"""Paper fig. 8 (left) over skills seeds: the meta-controllers of ``bench/hierarchical_ant.sh``
(``OUT/meta/METHOD-sSEED-goalX_Y``, one per skills run and goal), each one's Delta at the end of
its training (the last ``eval_delta`` of its metrics.csv: the mean action to its goal), per goal
and averaged over the goals of each skills seed, then the interquartile mean over skills seeds with its 95%
bootstrap interval (``dads.statistics.iqm_ci``). Writes results/NAME.json.

    GOALS="10,10 -10,-10" bash bench/hierarchical_ant.sh OUT 200000 dads-s0=pretrained/ant-xy ...
    python bench/hierarchical_seeds.py --name fig8-hierarchical-ant-seeds OUT/meta
"""

import argparse
import csv
import json
import re
from pathlib import Path

import numpy as np
from _common import write_docs_results

from dads.statistics import iqm_ci

NAME = re.compile(r"^(?P<method>.+)-s(?P<seed>\d+)-goal(?P<goal>-?[\d.]+_-?[\d.]+)$")


def final_delta(run: Path) -> tuple[float, int]:
    """(the last evaluated eval_delta, its env_steps) of a meta-controller run."""
    with open(run / "metrics.csv", newline="") as f:
        rows = [r for r in csv.DictReader(f) if r.get("eval_delta") not in (None, "")]
    return float(rows[-1]["eval_delta"]), int(rows[-1]["env_steps"])


def main(argv=None):
    p = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    p.add_argument("meta", type=Path, help="the OUT/meta directory of bench/hierarchical_ant.sh")
    p.add_argument("--name", required=True, help="results/NAME.json")
    a = p.parse_args(argv)
    found: dict[str, dict[int, dict[str, float]]] = {}
    skills: dict[tuple[str, int], str] = {}  # (method, seed) -> the skills run's name
    steps = set()
    for run in sorted(a.meta.iterdir()):
        m = NAME.match(run.name)
        if m is None or not (run / "summary.json").is_file():  # unfinished runs are left out
            continue
        delta, at = final_delta(run)
        steps.add(at)
        found.setdefault(m["method"], {}).setdefault(int(m["seed"]), {})[m["goal"].replace("_", ",")] = delta
        cfg = json.loads((run / "config.json").read_text()) if (run / "config.json").is_file() else {}
        skills[m["method"], int(m["seed"])] = Path(cfg.get("method", {}).get("skills_run", "?")).name
    rows = []
    for method, seeds in found.items():
        goals = sorted({g for per in seeds.values() for g in per})
        complete = {s: per for s, per in sorted(seeds.items()) if set(per) == set(goals)}
        runs = " · ".join(f"`{skills[method, s]}`" for s in complete)
        # with several goals, a row per goal and then their mean per skills seed
        per_goal = [(g, [per[g] for per in complete.values()]) for g in goals] if len(goals) > 1 else []
        mean = (goals[0] if len(goals) == 1 else "mean of " + " and ".join(goals),
                [np.mean(list(per.values())) for per in complete.values()])
        for label, values in [*per_goal, mean]:
            point, lo, hi = iqm_ci(np.array(values))
            rows.append([method, len(complete), label, " · ".join(f"{v:.3f}" for v in values),
                         f"{point:.3f} [{lo:.3f}, {hi:.3f}]" if np.isfinite(lo) else f"{point:.3f}", runs])
    record = {"about": "final Delta of a meta-controller per skills seed, per goal and its mean over the "
                       "goals, the IQM over skills seeds [95% bootstrap]",
              "meta_steps": sorted(steps),
              "columns": ["skills", "skills seeds", "goal", "Delta per skills seed", "IQM [95%]",
                          "skills runs"],
              "rows": rows}  # fmt: skip
    write_docs_results(__file__, a.name, argv, record)
    print(json.dumps(rows, indent=1, ensure_ascii=False))


if __name__ == "__main__":
    main()
