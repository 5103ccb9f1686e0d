"""How long a command takes before any work: ``dads --help``, a bad flag (refused in one line,
exit 2) and ``import dads``, each the median of ``--repeats`` fresh processes, with whether JAX
was imported (it must not be: arguments are parsed and refused before JAX is imported).
Writes results/cli_startup.json, whose table docs/benchmarks.md shows.

    python bench/cli_startup.py --repeats 10
"""

import argparse
import os
import statistics
import subprocess
import sys
import time

from _common import write_docs_results

CASES = {
    "dads --help": [sys.executable, "-m", "dads.cli", "--help"],
    "dads train --no-such-flag (exit 2)": [sys.executable, "-m", "dads.cli", "train", "--no-such-flag"],
    "dads plan --help": [sys.executable, "-m", "dads.cli", "plan", "--help"],
    "python -c 'import dads'": [sys.executable, "-c", "import dads"],
    "python -c 'import jax' (for scale)": [sys.executable, "-c", "import jax"],
}


def main(argv=None):
    p = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    p.add_argument("--repeats", type=int, default=10)
    a = p.parse_args(argv)
    probe = ("import sys; from dads.cli import main\ntry:\n    main(['train', '--no-such-flag'])\n"
             "except SystemExit:\n    pass\nprint('jax' in sys.modules)")  # fmt: skip
    ran = subprocess.run([sys.executable, "-c", probe], capture_output=True, text=True)
    jax_imported = ran.stdout.strip()
    rows = []
    for name, cmd in CASES.items():
        times = []
        for _ in range(a.repeats):
            t = time.perf_counter()
            subprocess.run(cmd, capture_output=True)
            times.append(time.perf_counter() - t)
        rows.append([f"`{name}`", f"{statistics.median(times):.2f}", f"{max(times):.2f}"])
    load = os.getloadavg()[0]
    record = {"load_average_1min": round(load, 2), "jax_imported_by_a_refused_flag": jax_imported == "True",
              "columns": ["command", "median (s)", "max (s)"], "rows": rows}  # fmt: skip
    out = write_docs_results(__file__, "cli_startup", argv, record)
    print(out.read_text())


if __name__ == "__main__":
    main()
