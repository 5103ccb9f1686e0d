"""Ant skills along several training runs in one figure (docs/ant/schedules.png of the off-DADS
page of the docs): each run's `dads evaluate --run RUN --along --protocol paper-goals
--seeds 3` curve (RUN/eval/along-paper-goals/curve.json, made first) drawn against env steps and
against training hours: dense Delta (with the skills' speed floor), the fraction of episodes that
reached the goal (dense and sparse), heading coverage (16 sectors, the 5 x 5 coverage grid) and
the skills' median speed. Prints, per run, each checkpoint's row and the first checkpoint that
meets the dense target (at least 17 of 18 episodes reached, Delta at most 0.40) and the first
below Delta 0.5.

    python bench/ant_schedules.py LABEL=RUN[,RUN...] [LABEL=RUN ...] [--out docs/ant/schedules.png]
        [--markdown]

Several runs under one label are training seeds of one schedule: each seed is drawn thin, and
their mean at the env steps every seed kept a checkpoint at (``--keep-every``) bold; the report
adds, per such env step, the mean over seeds with its 95% bootstrap interval
(``dads.statistics.mean_ci``, from 3 seeds on) and names the best seed (lowest dense Delta at a
kept checkpoint: the one to ship). ``--markdown`` prints the schedules table
rows (one per checkpoint and seed) instead of the JSON report.

Training hours are ``dads.protocols.training_seconds``' estimate (collection and updates from the
run's env_steps_per_s; evaluation and checkpoints not counted), as run: runs that shared the
machine's cores show the hours they took sharing them.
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

from dads.statistics import MIN_CI_SEEDS, mean_ci  # noqa: E402

TARGET_REACHED, TARGET_DELTA = 17 / 18, 0.40


def die(message: str) -> None:
    _die("ant_schedules", message)


def is_kept(e: dict) -> bool:
    """A kept checkpoint (``--keep-every``), not the rotating newest one."""
    return e["checkpoint"].startswith("kept/")


def load(run: Path) -> list[dict]:
    path = run / "eval" / "along-paper-goals" / "curve.json"
    if not path.is_file():
        die(f"{path} is missing: run `dads evaluate --run {run} --along "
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


def kept(entries: list[dict]) -> dict[int, dict]:
    """The kept checkpoints (``--keep-every``) by env steps: the ones every seed has at the same
    env steps (rotating checkpoints land wherever a seed was when it was evaluated)."""
    return {e["env_steps"]: e for e in entries if is_kept(e)}


def seed_mean(seeds: list[list[dict]]) -> list[dict]:
    """Per env step at which every seed kept a checkpoint: the mean over seeds (and its 95%
    interval from ``MIN_CI_SEEDS`` seeds on, else null) of dense Delta, and the means of dense and
    sparse reached, coverage, median speed and training hours."""
    by_seed = [kept(entries) for entries in seeds]
    steps = sorted(set.intersection(*(set(k) for k in by_seed)))
    rows = []
    for es in steps:
        es_rows = [k[es] for k in by_seed]
        delta = np.array([dense(e).get("delta_mean", np.nan) for e in es_rows])
        mean, lo, hi = mean_ci(delta[:, None], min_seeds=MIN_CI_SEEDS)
        avg = lambda vals: float(np.mean([np.nan if v is None else v for v in vals]))  # noqa: E731
        rows.append({
            "env_steps": es, "seeds": len(es_rows),
            "delta_mean": float(mean[0]),
            "delta_ci": None if np.isnan(lo[0]) else [float(lo[0]), float(hi[0])],
            "delta_per_seed": [float(d) for d in delta],
            "reached": avg(dense(e).get("reached") for e in es_rows),
            "sparse_reached": avg(e["results"].get("sparse/planner", {}).get("reached") for e in es_rows),
            "coverage": avg(e.get("coverage") for e in es_rows),
            "median_speed": avg(e.get("median_speed") for e in es_rows),
            "train_hours": avg(e.get("train_hours") for e in es_rows),
        })  # fmt: skip
    return rows


def best_seed(runs: list[Path], seeds: list[list[dict]]) -> dict | None:
    """The seed and kept checkpoint with the lowest dense Delta (ties: the earlier checkpoint)."""
    cands = [(dense(e)["delta_mean"], e["env_steps"], str(run), e["checkpoint"])
             for run, entries in zip(runs, seeds, strict=True)
             for e in kept(entries).values() if "delta_mean" in dense(e)]  # fmt: skip
    if not cands:
        return None
    delta, es, run, ckpt = min(cands)
    return {"run": run, "checkpoint": ckpt, "env_steps": es, "delta_mean": delta}


def markdown_row(label: str, e: dict) -> str:
    """One row of the schedules table."""
    d, sp = dense(e), e["results"].get("sparse/planner", {})
    tag = "" if is_kept(e) else " (newest)"
    cov = e.get("coverage")
    pct = lambda v: "-" if v is None else f"{100 * v:.0f}%"  # noqa: E731
    num = lambda v, f: "-" if v is None else format(v, f)  # noqa: E731
    return (f"| {label} | {e['env_steps'] / 1e6:.2f}M{tag} | {num(e.get('train_hours'), '.2f')} | "
            f"{num(d.get('delta_mean'), '.2f')} | {pct(d.get('reached'))} | {pct(sp.get('reached'))} | "
            f"{num(d.get('delta_floor'), '.2f')} | {'-' if cov is None else f'{round(cov * 16)}/16'} | "
            f"{num(e.get('median_speed'), '.3f')} |")  # fmt: skip


def main() -> None:
    p = argparse.ArgumentParser()
    p.add_argument("runs", nargs="+", help="LABEL=RUN_DIR[,RUN_DIR...] (several: training seeds)")
    p.add_argument("--out", default="docs/ant/schedules.png")
    p.add_argument("--markdown", action="store_true", help="print the schedules table's rows, not JSON")
    ns = p.parse_args()
    runs: dict[str, list[Path]] = {}
    for arg in ns.runs:
        label, _, paths = arg.partition("=")
        if not paths or not label:
            die(f"expected LABEL=RUN_DIR[,RUN_DIR...], got {arg!r}")
        runs[label] = [Path(r) for r in paths.split(",") if r]
    curves = {label: [load(r) for r in dirs] for label, dirs in runs.items()}
    if ns.markdown:
        for label, seeds in curves.items():
            for k, entries in enumerate(seeds):
                name = label if len(seeds) == 1 else f"{label} s{k}"
                print("\n".join(markdown_row(name, e) for e in entries))
        return
    panels = [("dense Delta (lower is better)", "dense/planner", "delta_mean"),
              ("reached: dense (solid), sparse (dashed)", "dense/planner", "reached"),
              ("heading coverage (of 16 sectors)", "", "coverage"),
              ("median skill speed (m / step)", "", "median_speed")]  # fmt: skip
    axes_x = [("env steps (M)", lambda es: np.array([e["env_steps"] for e in es], float) / 1e6),
              ("training hours (estimated, as run)", lambda es: field(es, "", "train_hours"))]
    fig, axes = plt.subplots(2, 4, figsize=(18, 7.5), squeeze=False)
    report = {}
    for i, (label, seeds) in enumerate(curves.items()):
        color = f"C{i}"
        several = len(seeds) > 1
        means = seed_mean(seeds) if several else []
        style = dict(color=color, ms=2 if several else 3, lw=0.8 if several else 1.5,
                     alpha=0.45 if several else 1.0)  # fmt: skip
        for k, entries in enumerate(seeds):
            for row, (xlabel, xfun) in zip(axes, axes_x, strict=True):
                x = xfun(entries)
                for ax, (title, result, name) in zip(row, panels, strict=True):
                    one_label = None if (several or k) else label
                    ax.plot(x, field(entries, result, name), "o-", label=one_label, **style)
                    if name == "delta_mean" and not several:
                        ax.plot(x, field(entries, result, "delta_floor"), ":", color=color, lw=0.9)
                    if name == "reached":
                        ax.plot(x, field(entries, "sparse/planner", "reached"), "s--", **style)
                    ax.set_title(title, fontsize=9)
                    ax.set_xlabel(xlabel)
                    ax.grid(alpha=0.3)
        if means:
            mean_x = ([m["env_steps"] / 1e6 for m in means], [m["train_hours"] for m in means])
            for row, xs in zip(axes, mean_x, strict=True):
                for ax, (_, _, name) in zip(row, panels, strict=True):
                    ax.plot(xs, [m[name] for m in means], "o-", color=color, lw=2.2, ms=4,
                            label=f"{label} (mean of {len(seeds)} seeds)")  # fmt: skip
        report[label] = {
            "seeds": [{
                "run": str(run),
                "first_meeting_dense_target": first(entries, meets_target),
                "first_below_0.5": first(entries, lambda e: dense(e).get("delta_mean", 9) < 0.5),
                "rows": [{"env_steps": e["env_steps"], "train_hours": e["train_hours"],
                          "coverage": e.get("coverage"), "median_speed": e.get("median_speed"),
                          **{k: {m: v.get(m) for m in ("delta_mean", "reached", "delta_floor")}
                             for k, v in e["results"].items()}} for e in entries],
            } for run, entries in zip(runs[label], seeds, strict=True)],
            "mean_over_seeds": means,
            "best_seed": best_seed(runs[label], seeds),
        }  # fmt: skip
    axes[0][0].axhline(TARGET_DELTA, color="k", lw=0.7, ls="--")
    axes[1][0].axhline(TARGET_DELTA, color="k", lw=0.7, ls="--")
    for row in axes:
        row[0].legend(fontsize=8, title="dotted: speed floor (one-seed runs)", title_fontsize=7)
        row[1].set_ylim(-0.05, 1.05)
        row[2].set_ylim(-0.05, 1.05)
    fig.suptitle("Ant skills along training: paper goals, 200-step episodes, 3 planning seeds", fontsize=10)
    fig.tight_layout()
    Path(ns.out).parent.mkdir(parents=True, exist_ok=True)
    fig.savefig(ns.out, dpi=110)
    print(json.dumps(report, indent=2))


if __name__ == "__main__":
    main()
