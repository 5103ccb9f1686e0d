"""Peak resident memory (max RSS) of a short run of each training preset, in a fresh process
each (the replay buffer and networks are allocated in full from the start).

    python bench/memory.py
"""

from __future__ import annotations

import resource
import subprocess
import sys
import tempfile

from _common import save

from dads.config import PRESETS

if __name__ == "__main__":
    rows = []
    for preset in PRESETS:
        with tempfile.TemporaryDirectory() as d:
            args = [sys.executable, "-m", "dads.cli", "train", "--preset", preset, "--run-dir",
                    f"{d}/run", "--total-env-steps", "1", "--initial-collect-steps", "0",
                    "--eval-every", "0", "--no-progress"]  # fmt: skip
            before = resource.getrusage(resource.RUSAGE_CHILDREN).ru_maxrss
            r = subprocess.run(args, capture_output=True, text=True)
            peak = resource.getrusage(resource.RUSAGE_CHILDREN).ru_maxrss
            assert r.returncode == 0, r.stderr[-1000:]
        # ru_maxrss of children is the max over all children so far: report it only when it grew
        rows.append({"preset": preset, "peak_rss_mib": round(peak / 1024, 1),
                     "note": "" if peak > before else "<= previous preset"})  # fmt: skip
    save("memory", {"rows": rows})
