"""Humanoid skills of one or more training runs side by side: how long the body stays up during
training (the mean episode length: episodes end when the torso leaves the env's healthy height,
1-2 m) and what ``dads analyze --run RUN --steps 1000 --out RUN/analysis-1000`` measured over a z
grid of 1000-step episodes (``upright.csv``: per skill the steps before the torso first falls, the
distance travelled until then and its heading). Writes results/humanoid-skills.json (the table of
docs/methods/dads.md, "Humanoid") and, with ``--figure``, the training curve of each run.

    dads analyze --run RUN --steps 1000 --out RUN/analysis-1000      # for each run, then
    python bench/humanoid_runs.py RUN ... [--figure docs/humanoid/episode-length.png]

``--measure`` writes RUN/analysis-1000/upright.csv (with traces.png and traces.csv) itself where it
is missing: the first stage of ``dads analyze`` alone (``dads.analysis.skill_traces``: its 25 skills
of the traces' grid, 1000 steps, seed 0: the same rows), a few minutes where the whole analysis of
a Humanoid run takes far longer on 2 cores.
"""

import argparse
import csv
import json
from pathlib import Path

import numpy as np
from _common import die, write_docs_results

FAR_M = 1.0
"""How far (m) a skill must get before its torso first falls to count as going somewhere (walking
ones go much farther: the paper's skills walk for 1,000 steps)."""


def setting(cfg: dict) -> str:
    """How the run's skill dynamics sees the Humanoid, and its skills."""
    seen = "x-y prior" if cfg.get("xy_prior") else "full observation"
    return f"{seen}, {cfg['skill_type']} D = {cfg['skill_dim']}"


def iterations(run: Path) -> tuple[list[dict], np.ndarray, np.ndarray, np.ndarray]:
    """(metrics.csv's rows, env steps, env steps of each iteration, episodes it finished) of a run."""
    with open(run / "metrics.csv", newline="") as f:
        rows = [r for r in csv.DictReader(f) if r.get("env_steps")]
    steps = np.array([int(r["env_steps"]) for r in rows])
    d_episodes = np.diff(np.array([int(r["episodes"]) for r in rows]), prepend=0)
    return rows, steps, np.diff(steps, prepend=0), d_episodes


def curve(run: Path) -> tuple[np.ndarray, np.ndarray, float]:
    """(env steps, mean training episode length per iteration, training seconds) of a run: the
    episode length is the iteration's env steps over the episodes it finished."""
    rows, steps, d_steps, d_episodes = iterations(run)
    rate = np.array([float(r["env_steps_per_s"]) for r in rows])
    length = d_steps / np.maximum(d_episodes, 1)
    return steps, length, float(np.sum(d_steps / np.maximum(rate, 1e-9)))


def windows(run: Path, window: int) -> list[list]:
    """Per ``window`` env steps of a run's training: the median intrinsic reward of its iterations and
    the mean episode length (the window's env steps over the episodes it finished)."""
    rows, steps, d_steps, d_episodes = iterations(run)
    reward = np.array([float(r["intrinsic_reward"]) for r in rows])
    out = []
    for start in range(0, int(steps[-1]) + 1, window):
        sel = (steps >= start) & (steps < start + window)
        if sel.any():
            out.append([f"`{run.name}`", f"{start / 1e6:g}-{(start + window) / 1e6:g}", int(sel.sum()),
                        f"{np.median(reward[sel]):.4f}",
                        f"{d_steps[sel].sum() / max(d_episodes[sel].sum(), 1):.0f}"])  # fmt: skip
    return out


def row(run: Path) -> list:
    if not (run / "config.json").is_file() or not (run / "metrics.csv").is_file():
        die("humanoid_runs.py", f"{run} is not a training run directory (no config.json and metrics.csv)")
    cfg = json.loads((run / "config.json").read_text())
    steps, length, seconds = curve(run)
    last = length[-10:]  # the last ten iterations
    analysis = run / "analysis-1000"
    if not (analysis / "upright.csv").is_file():
        die("humanoid_runs.py", f"{analysis}/upright.csv not found: run dads analyze --run {run} "
                                f"--steps 1000 --out {analysis} first")  # fmt: skip
    with open(analysis / "upright.csv", newline="") as f:
        skills = list(csv.DictReader(f))
    up = np.array([int(s["steps_upright"]) for s in skills])
    distance = np.array([float(s["distance"]) for s in skills])
    heading = np.array([float(s["heading_deg"]) for s in skills])
    far = distance >= FAR_M
    sectors = len(set(((heading[far] + 180) // 45).astype(int) % 8)) if far.any() else 0
    return [f"`{run.name}`", setting(cfg), cfg["hidden"], f"{int(steps[-1]):,}", f"{seconds / 3600:.1f}",
            f"{length[:10].mean():.0f} → {last.mean():.0f}", len(skills), f"{np.median(up):.0f}",
            f"{100 * np.mean(up >= 1000):.0f}%", f"{np.median(distance):.2f} / {distance.max():.2f}",
            f"{100 * np.mean(far):.0f}%", sectors]  # fmt: skip


def measure(run: Path, steps: int = 1000, seed: int = 0) -> None:
    """RUN/analysis-STEPS/{traces.png, traces.csv, upright.csv} as ``dads analyze --run RUN --steps
    STEPS --seed SEED`` writes them (its first stage, ``dads.analysis.skill_traces``)."""
    from dads.analysis import skill_traces
    from dads.runs import load_run

    skill_traces(load_run(run), run / f"analysis-{steps}", steps, seed)


def figure(runs: list[Path], out: Path) -> None:
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    fig, ax = plt.subplots(figsize=(6, 3.5))
    for run in runs:
        steps, length, _ = curve(run)
        smooth = np.convolve(length, np.ones(10) / 10, mode="valid") if len(length) >= 10 else length
        ax.plot(steps[len(steps) - len(smooth):] / 1e6, smooth, label=run.name)
    ax.set(xlabel="env steps (millions)", ylabel="training episode length (steps)",
           title="Humanoid: steps before the torso falls, during training")  # fmt: skip
    ax.legend()
    fig.tight_layout()
    out.parent.mkdir(parents=True, exist_ok=True)
    fig.savefig(out, dpi=110)


def main(argv=None):
    p = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    p.add_argument("runs", nargs="+", type=Path)
    p.add_argument("--figure", type=Path, help="also plot the training episode length of each run here")
    p.add_argument("--measure", action="store_true",
                   help="write RUN/analysis-1000/upright.csv (and the traces) where missing")
    p.add_argument("--window", type=int, default=500_000,
                   help="env steps per row of the training table (default 500,000)")
    p.add_argument("--plans", nargs="*", type=Path, default=[],
                   help="dads plan reports (its printed JSON, saved to a file) to tabulate too")
    a = p.parse_args(argv)
    for run in a.runs if a.measure else ():
        if (run / "config.json").is_file() and not (run / "analysis-1000" / "upright.csv").is_file():
            measure(run)
    record = {"about": "per run: the mean training episode length (the episode ends when the torso leaves "
                       "1-2 m; 1000 at most) over the first and the last ten iterations; dads analyze --run "
                       "RUN --steps 1000 (RUN/analysis-1000/upright.csv) over a z grid: steps before the "
                       "torso first falls, distance (m) travelled until then; the skills that get "
                       f"{FAR_M:g} m or more before it and their headings' 45-degree sectors",
              "columns": ["run", "skill dynamics, skills", "width", "env steps", "training hours",
                          "episode length, first → last", "skills", "median steps up", "up for 1000 steps",
                          "distance median / max", f"{FAR_M:g} m before falling",
                          "their heading sectors (of 8)"],
              "rows": [row(r) for r in a.runs]}  # fmt: skip
    record["training"] = {"columns": ["run", "env steps (millions)", "iterations",
                                      "intrinsic reward (median per iteration)", "episode length"],
                          "rows": [w for r in a.runs for w in windows(r, a.window)]}  # fmt: skip
    if a.plans:
        for f in a.plans:
            if not f.is_file():
                die("humanoid_runs.py", f"--plans {f}: no such file (save dads plan's printed JSON there)")
        reports = [json.loads(f.read_text()) for f in a.plans]
        record["plans"] = {"columns": ["goal", "reward", "Delta", "final distance (m)", "reached"],
                           "rows": [[", ".join(f"{g:g}" for g in r["goal"]), r["reward"], f"{r['delta']:.2f}",
                                     f"{r['final_distance']:.2f}", f"{r['reached']:.0%}"] for r in reports]}
    write_docs_results(__file__, "humanoid-skills", argv, record)
    if a.figure:
        figure(a.runs, a.figure)
    print(json.dumps(record["rows"], indent=1, ensure_ascii=False))


if __name__ == "__main__":
    main()
