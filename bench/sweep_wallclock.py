"""Wall-clock of a 4-trial point-mass sweep (2 seeds x 2 values of num_alt_skills) run by
``dads sweep`` on Ray Tune (this machine, 1 CPU per trial) against the same 4 runs as
``dads train`` commands one after another, on the same machine in the same call. Every run is a
fresh process without JAX's compilation cache (as a user's would be).

    python bench/sweep_wallclock.py [--steps 10000]
"""

from __future__ import annotations

import argparse
import json
import os
import subprocess
import sys
import tempfile
import time
from pathlib import Path

from _common import save

GRID = {"num_alt_skills": (50, 100)}
SEEDS = (0, 1)


def _run(argv: list[str]) -> float:
    env = {k: v for k, v in os.environ.items() if k != "JAX_COMPILATION_CACHE_DIR"}
    env["DADS_JAX_CACHE"] = "off"  # cold: no compilation cache (the CLI's own included)
    t0 = time.perf_counter()
    r = subprocess.run([sys.executable, "-m", "dads.cli", *argv], capture_output=True, text=True, env=env)
    if r.returncode != 0:
        raise SystemExit(f"{' '.join(argv[:2])} failed: {r.stderr[-2000:]}")
    return time.perf_counter() - t0


def main() -> None:
    p = argparse.ArgumentParser()
    p.add_argument("--steps", type=int, default=10_000)
    steps = p.parse_args().steps
    with tempfile.TemporaryDirectory() as tmp:
        seq = 0.0
        for n in GRID["num_alt_skills"]:
            for s in SEEDS:
                seq += _run(["train", "--preset", "point-mass", "--num-alt-skills", str(n), "--seed", str(s),
                             "--total-env-steps", str(steps), "--no-progress",
                             "--run-dir", str(Path(tmp) / f"seq-{n}-{s}")])  # fmt: skip
        out = Path(tmp) / "sweep"
        sweep = _run(["sweep", "--preset", "point-mass", "--seeds", "0-1",
                      "--grid", "num_alt_skills=" + ",".join(map(str, GRID["num_alt_skills"])),
                      "--set", f"total_env_steps={steps}", "--run-dir", str(out)])  # fmt: skip
        trial_s = [json.loads((d / "summary.json").read_text())["seconds"] for d in sorted(out.iterdir())
                   if (d / "summary.json").is_file()]  # fmt: skip
    save("sweep_wallclock", {"steps_per_run": steps, "runs": 4, "sequential_s": round(seq, 1),
                             "sweep_s": round(sweep, 1), "speedup": round(seq / sweep, 2),
                             "sweep_trial_training_s": trial_s})  # fmt: skip


if __name__ == "__main__":
    main()
