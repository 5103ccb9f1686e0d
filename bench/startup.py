"""Start-up of a tiny `dads train` (300 env steps: almost all of it is import, compilation,
initialisation and the final evaluation), cold (no compilation cache) and warm (the CLI's cache
filled by the run before), for this checkout and, with ``--baseline SRC``, for another checkout's
``src`` (e.g. a `git worktree` of an older commit) measured in the same call, alternating.

    python bench/startup.py [--preset ant-xy-offpolicy] [--repeats 2] [--baseline /tmp/base/src]
                            [--baseline-path DIR] [--load RUN]

``--baseline-path DIR`` puts DIR before the baseline's ``src`` on its PYTHONPATH, e.g. packages of
other versions (``pip install --target DIR --no-deps ml_dtypes==0.7.0``); ``--baseline`` defaults
to this checkout's ``src`` then. ``--load RUN`` times ``load_run(RUN)`` in a fresh process
instead of a training run (a training run's directory or an exported one, e.g. pretrained/ant-xy).
"""

from __future__ import annotations

import argparse
import os
import resource
import statistics
import subprocess
import sys
import tempfile
import time
from pathlib import Path

from _common import die, save

TINY = ["--total-env-steps", "300", "--collect-steps", "100", "--initial-collect-steps", "100",
        "--dynamics-steps", "2", "--agent-steps", "2", "--batch-size", "32", "--num-alt-skills", "8",
        "--eval-skills", "4", "--episode-length", "60", "--no-progress"]  # fmt: skip
HERE = Path(__file__).resolve().parents[1] / "src"


def _run(src: str, preset: str, cache: str, run_dir: Path, load: Path | None = None) -> tuple[float, float]:
    """(wall s, CPU s of the child) of one tiny training run with ``src`` (a PYTHONPATH) first,
    or of loading the run ``load``."""
    env = {k: v for k, v in os.environ.items() if not k.startswith("JAX_")}
    env.update(PYTHONPATH=src, DADS_JAX_CACHE=cache, MPLBACKEND="Agg")
    if load is not None:  # the CLI's cache, as a `dads plan` enables it
        code = ("from dads.jax_cache import enable; enable(); from dads.runs import load_run; "
                f"load_run({str(load)!r})")
        argv = [sys.executable, "-c", code]
    else:
        argv = [sys.executable, "-m", "dads.cli", "train", "--preset", preset, "--run-dir", str(run_dir),
                *TINY]  # fmt: skip
    before = resource.getrusage(resource.RUSAGE_CHILDREN)
    t0 = time.perf_counter()
    r = subprocess.run(argv, capture_output=True, text=True, env=env)
    wall = time.perf_counter() - t0
    after = resource.getrusage(resource.RUSAGE_CHILDREN)
    if r.returncode != 0:
        raise SystemExit(f"the run of {src} failed: {r.stderr[-2000:]}")
    return wall, (after.ru_utime - before.ru_utime) + (after.ru_stime - before.ru_stime)


def main() -> None:
    p = argparse.ArgumentParser()
    p.add_argument("--preset", default="ant-xy-offpolicy")
    p.add_argument("--repeats", type=int, default=2)
    p.add_argument("--baseline", type=Path, default=None, help="another checkout's src directory")
    p.add_argument("--baseline-path", type=Path, default=None,
                   help="a directory put before the baseline's src on its PYTHONPATH")
    p.add_argument("--load", type=Path, default=None, help="time load_run(RUN) instead of a training run")
    a = p.parse_args()
    if a.load is not None and not (a.load / "config.json").is_file():
        die("startup.py", f"--load {a.load}: not a run directory (no config.json)")
    if a.baseline_path is not None and a.baseline is None:
        a.baseline = HERE
    if a.baseline is not None and not (a.baseline / "dads" / "cli.py").is_file():
        die("startup.py", f"--baseline {a.baseline}: not a src directory with dads/cli.py")
    if a.baseline_path is not None and not a.baseline_path.is_dir():
        die("startup.py", f"--baseline-path {a.baseline_path}: not a directory")
    base = os.pathsep.join(str(x) for x in (a.baseline_path, a.baseline) if x is not None)
    srcs = {"this": str(HERE), **({"baseline": base} if a.baseline else {})}
    times: dict[str, dict[str, list]] = {n: {"cold": [], "warm": []} for n in srcs}
    with tempfile.TemporaryDirectory() as tmp:
        for i in range(a.repeats):
            for name, src in srcs.items():
                cache = str(Path(tmp) / f"cache-{name}-{i}")
                for kind, use, tag in (("cold", "off", "c"), (None, cache, "f"), ("warm", cache, "w")):
                    t = _run(src, a.preset, use, Path(tmp) / f"{name}-{tag}{i}", a.load)
                    if kind:  # (the "f" run only fills the cache)
                        times[name][kind].append(t)
    result = {"preset": a.preset, "repeats": a.repeats, "baseline": srcs.get("baseline"),
              "load": None if a.load is None else str(a.load)}
    for name in srcs:
        for kind in ("cold", "warm"):
            walls, cpus = zip(*times[name][kind], strict=True)
            result[f"{name}_{kind}_wall_s"] = statistics.median(walls)
            result[f"{name}_{kind}_cpu_s"] = statistics.median(cpus)
            wall, cpu = statistics.median(walls), statistics.median(cpus)
            print(f"{name:8s} {kind}: {wall:5.1f} s wall, {cpu:5.1f} s CPU (median of {a.repeats})")
    if a.baseline:
        for kind in ("cold", "warm"):
            result[f"{kind}_wall_ratio"] = result[f"baseline_{kind}_wall_s"] / result[f"this_{kind}_wall_s"]
            print(f"{kind}: {result[f'{kind}_wall_ratio']:.2f}x faster than the baseline")
    save("startup", result)


if __name__ == "__main__":
    main()
