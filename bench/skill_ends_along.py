"""Where the skills go, along training: for each kept checkpoint of each run (``dads train
--keep-every``), the skills of a fine z grid (``prior.grid(N)``, 20 x 20 by default, as ``dads
analyze``'s polar plot) are rolled out for one episode, and per heading sector (16 of 22.5
degrees, ``dads.evaluation.sector_of``) the farthest end is recorded. The figure is one heatmap
per run (sector against env steps, colour: the farthest skill end in that sector, white under 5 m:
a hole), so one sees when a direction opens or closes as the run trains (the heading-coverage
study behind the off-DADS results of the docs).

    python bench/skill_ends_along.py LABEL=RUN [LABEL=RUN ...] [--grid 400] [--steps 200]
        [--out docs/ant/skill_ends_along.png]

Writes the figure and OUT.json (per run and checkpoint: env steps, the 16 farthest distances,
the sectors reached at 5 m, the median speed); prints the JSON. ~1 minute per Ant checkpoint on
2 cores (400 episodes of 200 steps in lockstep).
"""

from __future__ import annotations

import argparse
import json
from pathlib import Path

import matplotlib

matplotlib.use("Agg")
import matplotlib.pyplot as plt  # noqa: E402
import numpy as np  # noqa: E402
from _common import die as _die  # noqa: E402

from dads.analysis import rollout_skills  # noqa: E402
from dads.evaluation import COVERAGE_RADIUS, COVERAGE_SECTORS, sector_of, skill_speeds  # noqa: E402
from dads.runs import list_kept, load_run  # noqa: E402


def die(message: str) -> None:
    _die("skill_ends_along", message)


def farthest_per_sector(start: np.ndarray, end: np.ndarray, sectors: int = COVERAGE_SECTORS) -> np.ndarray:
    """(sectors,) the largest distance from start to end among the skills whose heading falls in
    each sector (0 where none does)."""
    dist = np.linalg.norm(np.asarray(end, float) - np.asarray(start, float), axis=-1)
    out = np.zeros(sectors)
    np.maximum.at(out, sector_of(start, end, sectors), dist)
    return out


def one_checkpoint(run_dir: Path, ckpt: Path, grid: int, steps: int, seed: int) -> dict:
    run = load_run(run_dir, ckpt)
    xy = list(run.models.spec.xy_dims)[:2]
    tr, alive = rollout_skills(run, run.models.prior.grid(grid), steps, seed)
    start, end = tr[0][:, xy], tr[-1][:, xy]
    far = farthest_per_sector(start, end)
    return {"checkpoint": str(ckpt.relative_to(run_dir)), "env_steps": int(run.meta.get("env_steps", -1)),
            "farthest_m": [round(float(d), 3) for d in far],
            "sectors_reached": int((far >= COVERAGE_RADIUS).sum()),
            "median_speed": float(np.median(skill_speeds(start, end, alive[1:].sum(0))))}  # fmt: skip


def main() -> None:
    p = argparse.ArgumentParser()
    p.add_argument("runs", nargs="+", help="LABEL=RUN_DIR")
    p.add_argument("--grid", type=int, default=400, help="skills of prior.grid(N) (default 400: 20 x 20)")
    p.add_argument("--steps", type=int, default=200, help="episode length (default 200)")
    p.add_argument("--seed", type=int, default=0)
    p.add_argument("--out", default="docs/ant/skill_ends_along.png")
    ns = p.parse_args()
    runs = {}
    for arg in ns.runs:
        label, _, run = arg.partition("=")
        if not label or not run:
            die(f"expected LABEL=RUN_DIR, got {arg!r}")
        if not list_kept(Path(run)):
            die(f"{run} has no kept checkpoints (checkpoints/kept/; train with --keep-every STEPS)")
        runs[label] = Path(run)
    report = {label: [one_checkpoint(run, c, ns.grid, ns.steps, ns.seed) for c in list_kept(run)]
              for label, run in runs.items()}  # fmt: skip
    fig, axes = plt.subplots(1, len(runs), figsize=(4.2 * len(runs) + 1, 4.2), squeeze=False)
    vmax = max(max(max(r["farthest_m"]) for r in rows) for rows in report.values())
    for ax, (label, rows) in zip(axes[0], report.items(), strict=True):
        m = np.array([r["farthest_m"] for r in rows]).T  # (sectors, checkpoints)
        shown = np.ma.masked_less(m, COVERAGE_RADIUS)
        cmap = plt.get_cmap("viridis").copy()
        cmap.set_bad("white")
        im = ax.imshow(shown, origin="lower", aspect="auto", cmap=cmap, vmin=COVERAGE_RADIUS, vmax=vmax,
                       extent=(-0.5, len(rows) - 0.5, 0, 360))  # fmt: skip
        ax.set_xticks(range(len(rows)), [f"{r['env_steps'] / 1e6:.2g}" for r in rows], fontsize=7)
        ax.set_yticks(np.arange(0, 361, 45))
        ax.set_xlabel("env steps (M)")
        ax.set_ylabel("heading of the skill's end (deg)")
        ax.set_title(f"{label}: farthest skill end per sector\n(white: no skill ends 5 m out)", fontsize=9)
    fig.colorbar(im, ax=axes[0].tolist(), label="m in one episode")
    Path(ns.out).parent.mkdir(parents=True, exist_ok=True)
    fig.savefig(ns.out, dpi=110, bbox_inches="tight")
    text = json.dumps({"grid": ns.grid, "steps": ns.steps, "seed": ns.seed, "runs": report}, indent=2)
    Path(ns.out).with_suffix(".json").write_text(text + "\n")
    print(text)


if __name__ == "__main__":
    main()
