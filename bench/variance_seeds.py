"""Skill variance (paper fig. 6) over training seeds: the per-run values of a ``dads analyze
--compare`` (its compare.json: each run's normalised std at the last step and how far its
variance skills travel), grouped by label, with the interquartile mean over each label's training
seeds and its 95% bootstrap interval (``dads.statistics.iqm_ci``). Writes results/NAME.json.

    dads analyze --compare RUN... --labels DADS,DADS,...,DIAYN,... --steps 200 --out OUT
    python bench/variance_seeds.py --name fig6-variance-ant-seeds OUT/compare.json
"""

import argparse
import json
from pathlib import Path

import numpy as np
from _common import write_docs_results

from dads.statistics import iqm_ci


def main(argv=None):
    p = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    p.add_argument("compare", type=Path, help="the compare.json of dads analyze --compare")
    p.add_argument("--name", required=True, help="results/NAME.json")
    p.add_argument("--compared-by", default="", help="the dads analyze --compare command (recorded)")
    a = p.parse_args(argv)
    data = json.loads(a.compare.read_text())
    labels = list(dict.fromkeys(r["label"] for r in data["runs"]))
    rows = []
    for label in labels:
        runs = [r for r in data["runs"] if r["label"] == label]
        std = np.array([r["final_normalised_std"] for r in runs])
        far = np.array([r["travelled_m"]["median"] for r in runs])
        point, lo, hi = iqm_ci(std)
        rows.append([label, len(runs), " · ".join(f"{v:.2f}" for v in std),
                     f"{point:.2f} [{lo:.2f}, {hi:.2f}]" if np.isfinite(lo) else f"{point:.2f}",
                     " · ".join(f"{v:.1f}" for v in far)])  # fmt: skip
    record = {"compared_by": a.compared_by} if a.compared_by else {}
    record |= {"about": "normalised std of the x-y position at the last step "
                       f"({data['skill_variance_protocol']}) per training seed, the IQM over seeds "
                       "[95% bootstrap]; the median distance the variance skills travel, per seed",
              "columns": ["skills", "training seeds", "normalised std per seed", "IQM [95%]",
                          "travelled (m) per seed"],
              "rows": rows}  # fmt: skip
    write_docs_results(__file__, a.name, argv, record)
    print(json.dumps(rows, indent=1, ensure_ascii=False))


if __name__ == "__main__":
    main()
