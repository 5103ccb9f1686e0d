"""Env steps per second of the schedules a long run could take, each a short real run (``dads
train``), its median ``env_steps_per_s`` over the iterations after the first (compilation). Run
it with nothing else on the cores.

- ``--suite ant-no-prior``: Ant skill discovery without the x-y prior (D = 3, the paper's fig. 6
  "no prior"): on-policy DADS (the paper's schedule: rewards once per iteration over its 2,000
  transitions) against off-policy DADS (rewards per SAC minibatch, L = 100 per-transition
  alternatives through the full-state skill dynamics), and DIAYN on both; writes
  results/fig6-no-prior-throughput.json.
- ``--suite humanoid``: the Humanoid (1,000-step episodes) with the x-y prior (D = 2) and with the
  full observation (D = 5), on- and off-policy, at the released width (1,024) and narrower;
  writes results/humanoid-throughput.json.
- ``--suite humanoid-released``: the released Humanoid configuration alone (``humanoid-onpolicy``:
  1,024 wide, D = 5, full observation) for ten iterations: what ``bash bench/gpu.sh
  "schedule_throughput:--suite humanoid-released"`` runs on a GPU machine in one call.

$DADS_BENCH_RESULTS (bench/gpu.sh) puts the file there instead of results/.

    python bench/schedule_throughput.py --suite ant-no-prior
"""

import argparse
import csv
import os
import statistics
import subprocess
import sys
import tempfile
from pathlib import Path

from _common import write_docs_results

COMMON = ["--no-progress", "--eval-every", "0", "--checkpoint-every", "1000"]
NO_PRIOR = ["--no-xy-prior", "--skill-dim", "3"]
ON, OFF, W256 = ["--preset", "ant-xy-onpolicy"], ["--preset", "ant-xy-offpolicy"], ["--hidden", "256"]
HON, HOFF = ["--preset", "humanoid-onpolicy"], ["--preset", "humanoid-offpolicy"]
XY2 = ["--xy-prior", "--skill-dim", "2"]
SUITES = {  # name: (results file, [(method, schedule, flags, env steps)])
    "ant-no-prior": ("fig6-no-prior-throughput", [
        ("DADS", "on-policy (paper), 512 wide", ON + NO_PRIOR, 24_000),
        ("DADS", "on-policy, 256 wide", ON + W256 + NO_PRIOR, 24_000),
        ("DADS", "off-policy (L = 100 per transition), 256 wide", OFF + W256 + NO_PRIOR, 6_000),
        ("DIAYN", "on-policy, 512 wide", ON + ["--algorithm", "diayn"] + NO_PRIOR, 24_000),
        ("DIAYN", "off-policy, 256 wide", ["--preset", "ant-xy-diayn-offpolicy"] + W256 + NO_PRIOR, 12_000),
    ]),
    "humanoid": ("humanoid-throughput", [
        ("DADS x-y prior, D = 2", "on-policy (released), 1,024 wide", HON + XY2, 16_000),
        ("DADS x-y prior, D = 2", "on-policy, 256 wide", HON + XY2 + W256, 24_000),
        ("DADS x-y prior, D = 2", "off-policy, 256 wide", HOFF + XY2 + W256, 13_000),
        ("DADS full observation, D = 5", "on-policy (released), 1,024 wide", HON, 16_000),
        ("DADS full observation, D = 5", "on-policy, 256 wide", HON + W256, 24_000),
    ]),
    "humanoid-released": ("humanoid-released-throughput", [
        ("DADS full observation, D = 5", "on-policy (released), 1,024 wide", HON, 40_000),
    ]),
}  # fmt: skip


def measure(flags: list[str], steps: int, run_dir: Path) -> tuple[float, int]:
    cmd = [sys.executable, "-m", "dads.cli", "train", *flags, *COMMON, "--total-env-steps", str(steps),
           "--run-dir", str(run_dir)]  # fmt: skip
    subprocess.run(cmd, check=True, capture_output=True)
    with open(run_dir / "metrics.csv", newline="") as f:
        rows = list(csv.DictReader(f))
    return statistics.median(float(r["env_steps_per_s"]) for r in rows[1:]), len(rows)


def main(argv=None):
    p = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    p.add_argument("--suite", choices=list(SUITES), default="ant-no-prior")
    a = p.parse_args(argv)
    name, cases = SUITES[a.suite]
    rows = []
    with tempfile.TemporaryDirectory() as tmp:
        for i, (method, schedule, flags, steps) in enumerate(cases):
            rate, iterations = measure(flags, steps, Path(tmp) / str(i))
            rows.append([method, schedule, f"{rate:,.0f}", f"{2_000_000 / rate / 3600:.2f}", iterations])
            print(rows[-1], flush=True)
    record = {"load_average_1min": round(os.getloadavg()[0], 2),
              "columns": ["method", "schedule", "env steps/s (median)", "hours for 2M steps", "iterations"],
              "rows": rows}  # fmt: skip
    write_docs_results(__file__, name, ["--suite", a.suite], record)


if __name__ == "__main__":
    main()
