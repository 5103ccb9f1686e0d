"""The training seeds of one configuration, side by side: each seed's ``dads evaluate --protocol
paper-goals`` summary (dense and sparse planning, over its planning seeds, with the evaluation's
own 95% interval) and its skills' coverage and speed, then the interquartile mean over training
seeds with its 95% bootstrap interval (``dads.statistics.iqm_ci``). Writes results/NAME.json,
whose table docs/pretrained.md shows (``<!-- dads:results NAME -->``).

    for r in ant-xy ant-xy-seed1 ant-xy-seed2; do
      dads evaluate --run $r --protocol paper-goals --seeds 30 --out evals/$r-paper-goals
    done
    python bench/ant_seeds.py --name ant-xy-seeds evals/ant-xy-paper-goals evals/ant-xy-seed1-paper-goals ...

rliable's IQM interval is not used: rliable 1.2.0 needs ``arch``, which fails to import with the
pandas of this Python (``deprecate_kwarg() missing ... 'new_arg_name'``); with one task its
stratified bootstrap is the bootstrap over training seeds computed here.
"""

import argparse
import json
import re
from pathlib import Path

import numpy as np
from _common import write_docs_results

from dads.statistics import iqm_ci


def _cell(m: dict) -> str:
    lo, hi = m.get("ci95") or (None, None)
    return f"{m['mean']:.3f}" + (f" [{lo:.3f}, {hi:.3f}]" if lo is not None else "")


def main(argv=None):
    p = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    p.add_argument("evals", nargs="+", help="dads evaluate output directories, one per training seed")
    p.add_argument("--name", required=True, help="results/NAME.json")
    a = p.parse_args(argv)
    columns = ["skills", "training seed", "dense Delta [95% over planning seeds]", "dense reached",
               "sparse Delta", "sparse reached", "coverage", "median speed (m/step)", "planning seeds"]
    rows, per_seed = [], []
    for d in a.evals:
        s = json.loads((Path(d) / "summary.json").read_text())
        dense, sparse = s["results"]["dense/planner"], s["results"]["sparse/planner"]
        name = Path(d).name.removesuffix("-paper-goals")
        found = re.search(r"seed(\d+)$", name)
        seed = int(found.group(1)) if found else 0  # the shipped name without a seed is seed 0
        rows.append([f"`{name}`", seed, _cell(dense["delta"]), f"{dense['reached']['mean']:.0%}",
                     _cell(sparse["delta"]), f"{sparse['reached']['mean']:.0%}",
                     f"{s.get('coverage', float('nan')):.2f}", f"{s.get('median_speed', float('nan')):.3f}",
                     len(s["seeds"])])  # fmt: skip
        per_seed.append([dense["delta"]["mean"], dense["reached"]["mean"], sparse["delta"]["mean"],
                         sparse["reached"]["mean"]])  # fmt: skip
    v = np.array(per_seed)
    stats = [iqm_ci(v[:, i]) for i in range(v.shape[1])]

    def fmt(t, pct=False):
        f = (lambda x: f"{x:.0%}") if pct else (lambda x: f"{x:.3f}")
        return f(t[0]) + ("" if np.isnan(t[1]) else f" [{f(t[1])}, {f(t[2])}]")

    rows.append([f"**IQM over {len(v)} training seeds** [95% bootstrap]", "", fmt(stats[0]),
                 fmt(stats[1], True), fmt(stats[2]), fmt(stats[3], True), "", "", ""])  # fmt: skip
    record = {"columns": columns, "rows": rows,
              "iqm": {k: list(t) for k, t in zip(["dense_delta", "dense_reached", "sparse_delta",
                                                 "sparse_reached"], stats, strict=True)}}  # fmt: skip
    out = write_docs_results(__file__, a.name, argv, record)
    print(out.read_text())


if __name__ == "__main__":
    main()
