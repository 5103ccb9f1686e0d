"""Env steps per second of Ant skill discovery without the x-y prior (D = 3, the paper's fig. 6
"no prior"): on-policy DADS (the paper's schedule: rewards once per iteration over its 2,000
transitions) against off-policy DADS (rewards per SAC minibatch, L = 100 per-transition
alternatives through the full-state skill dynamics), and DIAYN on both. Each a short real run
(``dads train``), its median ``env_steps_per_s`` over the iterations after the first (compilation).
Run it with nothing else on the cores. Writes results/fig6-no-prior-throughput.json.

    python bench/no_prior_throughput.py
"""

import argparse
import csv
import json
import os
import platform
import statistics
import subprocess
import sys
import tempfile
import time
from pathlib import Path

COMMON = ["--no-xy-prior", "--skill-dim", "3", "--no-progress", "--eval-every", "0",
          "--checkpoint-every", "1000"]  # fmt: skip
ON, OFF, W256 = ["--preset", "ant-xy-onpolicy"], ["--preset", "ant-xy-offpolicy"], ["--hidden", "256"]
CASES = [  # (name, schedule, flags, env steps)
    ("DADS", "on-policy (paper), 512 wide", ON, 24_000),
    ("DADS", "on-policy, 256 wide", ON + W256, 24_000),
    ("DADS", "off-policy (L = 100 per transition), 256 wide", OFF + W256, 6_000),
    ("DIAYN", "on-policy, 512 wide", ON + ["--algorithm", "diayn"], 24_000),
    ("DIAYN", "off-policy, 256 wide", ["--preset", "ant-xy-diayn-offpolicy"] + W256, 12_000),
]


def measure(flags: list[str], steps: int, run_dir: Path) -> tuple[float, int]:
    cmd = [sys.executable, "-m", "dads.cli", "train", *flags, *COMMON, "--total-env-steps", str(steps),
           "--run-dir", str(run_dir)]  # fmt: skip
    subprocess.run(cmd, check=True, capture_output=True)
    with open(run_dir / "metrics.csv", newline="") as f:
        rows = list(csv.DictReader(f))
    return statistics.median(float(r["env_steps_per_s"]) for r in rows[1:]), len(rows)


def main(argv=None):
    p = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    p.parse_args(argv)
    rows = []
    with tempfile.TemporaryDirectory() as tmp:
        for i, (method, schedule, flags, steps) in enumerate(CASES):
            rate, iterations = measure(flags, steps, Path(tmp) / str(i))
            rows.append([method, schedule, f"{rate:,.0f}", f"{2_000_000 / rate / 3600:.2f}", iterations])
            print(rows[-1], flush=True)
    record = {"command": "python bench/no_prior_throughput.py", "date": time.strftime("%Y-%m-%d"),
              "cpu": platform.processor() or platform.machine(), "cores": os.cpu_count(),
              "load_average_1min": round(os.getloadavg()[0], 2),
              "columns": ["method", "schedule", "env steps/s (median)", "hours for 2M steps", "iterations"],
              "rows": rows}  # fmt: skip
    out = Path(__file__).parents[1] / "results" / "fig6-no-prior-throughput.json"
    out.write_text(json.dumps(record, indent=2) + "\n")


if __name__ == "__main__":
    main()
