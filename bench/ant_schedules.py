"""Ant skills along several training runs in one figure (docs/benchmarks.md section 10: "time to
navigable Ant skills"): each run's `dads evaluate --run RUN --along --protocol paper-goals
--seeds 3` curve (RUN/eval/along-paper-goals/curve.json, made first) drawn against env steps and
against training hours: dense Delta (with the skills' speed floor), the fraction of episodes that
reached the goal (dense and sparse), heading coverage (16 sectors, the 5 x 5 coverage grid) and
the skills' median speed. Prints, per run, each checkpoint's row and the first checkpoint that
meets the dense target (at least 17 of 18 episodes reached, Delta at most 0.40) and the first
below Delta 0.5.

    python bench/ant_schedules.py LABEL=RUN [LABEL=RUN ...] [--out docs/ant/schedules.png]

Training hours are ``dads.protocols.training_seconds``' estimate (collection and updates from the
run's env_steps_per_s; evaluation and checkpoints not counted), as run: runs that shared the
machine's cores show the hours they took sharing them.
"""

from __future__ import annotations

import argparse
import json
import sys
from pathlib import Path

import matplotlib

matplotlib.use("Agg")
import matplotlib.pyplot as plt  # noqa: E402
import numpy as np  # noqa: E402

TARGET_REACHED, TARGET_DELTA = 17 / 18, 0.40


def load(run: Path) -> list[dict]:
    path = run / "eval" / "along-paper-goals" / "curve.json"
    if not path.is_file():
        sys.exit(f"ant_schedules: {path} is missing: run `dads evaluate --run {run} --along "
                 "--protocol paper-goals --seeds 3` first")  # fmt: skip
    return json.loads(path.read_text())["checkpoints"]


def field(entries: list[dict], result: str, name: str) -> np.ndarray:
    """A result's field per checkpoint (``result`` ''): the checkpoint's own, e.g. coverage)."""
    values = [e["results"].get(result, {}).get(name) if result else e.get(name) for e in entries]
    return np.array([np.nan if v is None else v for v in values], float)


def dense(e: dict) -> dict:
    return e["results"].get("dense/planner", {})


def meets_target(e: dict) -> bool:
    d = dense(e)
    return d.get("reached", 0) >= TARGET_REACHED - 1e-9 and d.get("delta_mean", 9) <= TARGET_DELTA


def first(entries: list[dict], ok) -> dict | None:
    hit = next((e for e in entries if ok(e)), None)
    return None if hit is None else {"env_steps": hit["env_steps"], "train_hours": hit["train_hours"]}


def main() -> None:
    p = argparse.ArgumentParser()
    p.add_argument("runs", nargs="+", help="LABEL=RUN_DIR")
    p.add_argument("--out", default="docs/ant/schedules.png")
    ns = p.parse_args()
    runs = {}
    for arg in ns.runs:
        label, _, run = arg.partition("=")
        if not run:
            sys.exit(f"ant_schedules: expected LABEL=RUN_DIR, got {arg!r}")
        runs[label] = load(Path(run))
    panels = [("dense Delta (lower is better)", "dense/planner", "delta_mean"),
              ("reached: dense (solid), sparse (dashed)", "dense/planner", "reached"),
              ("heading coverage (of 16 sectors)", "", "coverage"),
              ("median skill speed (m / step)", "", "median_speed")]  # fmt: skip
    axes_x = [("env steps (M)", lambda es: np.array([e["env_steps"] for e in es], float) / 1e6),
              ("training hours (estimated, as run)", lambda es: field(es, "", "train_hours"))]
    fig, axes = plt.subplots(2, 4, figsize=(18, 7.5), squeeze=False)
    report = {}
    for i, (label, entries) in enumerate(runs.items()):
        color = f"C{i}"
        for row, (xlabel, xfun) in zip(axes, axes_x, strict=True):
            x = xfun(entries)
            for ax, (title, result, name) in zip(row, panels, strict=True):
                ax.plot(x, field(entries, result, name), "o-", ms=3, color=color, label=label)
                if name == "delta_mean":
                    ax.plot(x, field(entries, result, "delta_floor"), ":", color=color, lw=0.9)
                if name == "reached":
                    ax.plot(x, field(entries, "sparse/planner", "reached"), "s--", ms=3, color=color)
                ax.set_title(title, fontsize=9)
                ax.set_xlabel(xlabel)
                ax.grid(alpha=0.3)
        report[label] = {
            "first_meeting_dense_target": first(entries, meets_target),
            "first_below_0.5": first(entries, lambda e: dense(e).get("delta_mean", 9) < 0.5),
            "rows": [{"env_steps": e["env_steps"], "train_hours": e["train_hours"],
                      "coverage": e.get("coverage"), "median_speed": e.get("median_speed"),
                      **{k: {m: v.get(m) for m in ("delta_mean", "reached", "delta_floor")}
                         for k, v in e["results"].items()}} for e in entries],
        }  # fmt: skip
    axes[0][0].axhline(TARGET_DELTA, color="k", lw=0.7, ls="--")
    axes[1][0].axhline(TARGET_DELTA, color="k", lw=0.7, ls="--")
    for row in axes:
        row[0].legend(fontsize=8, title="dotted: speed floor", title_fontsize=7)
        row[1].set_ylim(-0.05, 1.05)
        row[2].set_ylim(-0.05, 1.05)
    fig.suptitle("Ant skills along training: paper goals, 200-step episodes, 3 planning seeds", fontsize=10)
    fig.tight_layout()
    Path(ns.out).parent.mkdir(parents=True, exist_ok=True)
    fig.savefig(ns.out, dpi=110)
    print(json.dumps(report, indent=2))


if __name__ == "__main__":
    main()
