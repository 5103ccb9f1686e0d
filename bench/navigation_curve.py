"""Zero-shot navigation along a training run: dense MPPI Delta on the six paper goals (200 steps,
the protocol of `dads evaluate --protocol paper-goals`) for checkpoints saved along the run, with
the env steps and training hours of each, and random skills once as the reference. Gives the
"time to navigable skills" row of docs/benchmarks.md.

    python bench/navigation_curve.py RUN CHECKPOINT_DIR [--seeds 3] [--every 200000] [--out DIR]

CHECKPOINT_DIR holds ckpt_*.npz files of RUN saved along the way (the trainer keeps only its
newest three: copy them aside while it trains, e.g. `cp RUN/checkpoints/ckpt_*.npz DIR/` in a
loop). Writes DIR/navigation_curve.csv|png|json (default DIR: RUN/eval/curve); rows already in
the CSV are not evaluated again.
"""

from __future__ import annotations

import argparse
import csv
import json
import shutil
import tempfile
from pathlib import Path

import numpy as np

from dads.metrics import read_metrics
from dads.protocols import goal_set
from dads.runs import CKPT_RE, load_run
from dads.zero_shot import navigate


def delta_of(run, goals, seeds, random_skills=False) -> tuple[float, float, float]:
    """(mean Delta, std over episodes, fraction of episodes that reached the goal)."""
    d, ok = [], []
    for seed in range(seeds):
        res = navigate(run, goals, steps=200, seed=seed, random_skills=random_skills)
        d += [m["delta"] for m in res.metrics]
        ok += [m["success"] for m in res.metrics]
    return float(np.mean(d)), float(np.std(d)), float(np.mean(ok))


def main() -> None:
    p = argparse.ArgumentParser()
    p.add_argument("run")
    p.add_argument("checkpoints")
    p.add_argument("--seeds", type=int, default=3)
    p.add_argument("--every", type=int, default=200_000, help="env steps between evaluated checkpoints")
    p.add_argument("--out", default=None)
    ns = p.parse_args()
    run_dir = Path(ns.run)
    out = Path(ns.out or run_dir / "eval" / "curve")
    out.mkdir(parents=True, exist_ok=True)
    rows_m = read_metrics(run_dir)
    steps_of = {int(r["iteration"]): int(r["env_steps"]) for r in rows_m}
    # training seconds up to each iteration: env steps / env_steps_per_s summed (collection and
    # updates; evaluation and checkpoints excluded); an iteration slower than 5x the median (a
    # paused or suspended process) counts as the median
    secs, total = {}, 0.0
    per_iter = [(r["env_steps"] - p["env_steps"]) / max(r["env_steps_per_s"], 1e-9)
                for p, r in zip(rows_m, rows_m[1:], strict=False)]  # fmt: skip
    med = float(np.median(per_iter)) if per_iter else 0.0
    for i, r in enumerate(rows_m):
        total += min(per_iter[i - 1], 5 * med) if i else 0.0
        secs[int(r["iteration"])] = total
    csv_path = out / "navigation_curve.csv"
    done = {}
    if csv_path.is_file():
        with open(csv_path) as f:
            done = {int(r["iteration"]): r for r in csv.DictReader(f)}
    goals = goal_set("paper-goals")
    ckpts = sorted(Path(ns.checkpoints).glob("ckpt_*.npz"),
                   key=lambda q: int(CKPT_RE.search(q.name).group(1)))  # fmt: skip
    rows, last = list(done.values()), -(10**12)
    for c in ckpts:
        it = int(CKPT_RE.search(c.name).group(1))
        if it == 0 or it not in steps_of:
            continue
        if it not in done and (steps_of[it] - last < ns.every and c != ckpts[-1]):
            continue
        last = steps_of[it]
        if it in done:
            continue
        with tempfile.TemporaryDirectory() as d:
            for name in ("config.json", "env_spec.json"):
                shutil.copyfile(run_dir / name, Path(d) / name)
            (Path(d) / "checkpoints").mkdir()
            shutil.copyfile(c, Path(d) / "checkpoints" / c.name)
            run = load_run(d)
            mean, std, reached = delta_of(run, goals, ns.seeds)
        row = {"iteration": it, "env_steps": steps_of[it], "train_hours": round(secs[it] / 3600, 3),
               "delta_mean": round(mean, 4), "delta_std": round(std, 4), "reached": round(reached, 3),
               "seeds": ns.seeds}  # fmt: skip
        print(json.dumps(row), flush=True)
        rows.append(row)
        rows.sort(key=lambda r: int(r["iteration"]))
        with open(csv_path, "w", newline="") as f:
            w = csv.DictWriter(f, fieldnames=list(row))
            w.writeheader()
            w.writerows(rows)
    summary_path = out / "navigation_curve.json"
    summary = json.loads(summary_path.read_text()) if summary_path.is_file() else {}
    if "random_skills" not in summary and ckpts:
        run = load_run(run_dir)
        mean, std, reached = delta_of(run, goals, ns.seeds, random_skills=True)
        summary["random_skills"] = {"delta_mean": mean, "delta_std": std, "reached": reached}
    for thr in (0.5, 0.35):
        first = next((r for r in rows if float(r["delta_mean"]) < thr), None)
        summary[f"first_below_{thr}"] = None if first is None else {
            "env_steps": int(first["env_steps"]), "train_hours": float(first["train_hours"])}
    summary["rows"] = len(rows)
    summary_path.write_text(json.dumps(summary, indent=2))
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    x = np.array([int(r["env_steps"]) for r in rows]) / 1e6
    y = np.array([float(r["delta_mean"]) for r in rows])
    e = np.array([float(r["delta_std"]) for r in rows])
    fig, ax = plt.subplots(figsize=(6, 4))
    ax.errorbar(x, y, yerr=e, marker="o", capsize=3, label="MPPI on learned skills")
    if "random_skills" in summary:
        ax.axhline(summary["random_skills"]["delta_mean"], color="gray", ls="--", label="random skills")
    for thr in (0.5, 0.35):
        ax.axhline(thr, color="k", lw=0.5, ls=":")
    ax.set_xlabel("env steps (M)")
    ax.set_ylabel("Delta, six paper goals, dense (lower is better)")
    ax.legend()
    fig.tight_layout()
    fig.savefig(out / "navigation_curve.png", dpi=120)
    print(json.dumps(summary, indent=2))


if __name__ == "__main__":
    main()
