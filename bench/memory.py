"""Peak resident memory (max RSS) of each training preset: one full iteration (collection, the
replay buffer allocated in full, both update phases, a checkpoint) in a fresh process each.

    python bench/memory.py
"""

from __future__ import annotations

import subprocess
import sys
import tempfile

from _common import save

from dads.config import PRESETS

CHILD = """
import resource, sys
from dads.cli import main
code = main(sys.argv[1:])
print("MAXRSS_KIB", resource.getrusage(resource.RUSAGE_SELF).ru_maxrss)
sys.exit(code)
"""

if __name__ == "__main__":
    rows = []
    for preset in PRESETS:
        with tempfile.TemporaryDirectory() as d:
            args = [sys.executable, "-c", CHILD, "train", "--preset", preset, "--run-dir", f"{d}/run",
                    "--total-env-steps", "1", "--initial-collect-steps", "0", "--eval-every", "0",
                    "--no-progress"]  # fmt: skip
            r = subprocess.run(args, capture_output=True, text=True)
            assert r.returncode == 0, r.stderr[-1000:]
        kib = int(next(ln.split()[1] for ln in r.stdout.splitlines() if ln.startswith("MAXRSS_KIB")))
        rows.append({"preset": preset, "peak_rss_mib": round(kib / 1024, 1)})
    save("memory", {"rows": rows})
