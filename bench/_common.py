"""Shared by the benchmarks: machine description, a robust timer, result files."""

from __future__ import annotations

import json
import os
import platform
import shlex
import statistics
import sys
import time
from pathlib import Path

RESULTS = Path(os.environ.get("DADS_BENCH_RESULTS", Path(__file__).parent / "results"))
"""Where results go: bench/results, or $DADS_BENCH_RESULTS (bench/gpu.sh uses bench/results/gpu)."""


def die(script: str, message: str) -> None:
    """Bad input to a bench script: one line on stderr ("SCRIPT: MESSAGE"), exit 2, as the CLI's."""
    print(f"{script}: {message}", file=sys.stderr)
    sys.exit(2)


def machine() -> dict:
    """CPU model, cores and library versions, recorded with every result."""
    cpu = platform.processor() or "?"
    try:
        for line in open("/proc/cpuinfo"):
            if line.startswith("model name"):
                cpu = line.split(":", 1)[1].strip()
                break
    except OSError:
        pass
    import jax

    return {
        "cpu": cpu, "cores": os.cpu_count(), "python": sys.version.split()[0],
        "jax": jax.__version__, "backend": jax.default_backend(),
        "devices": [str(d) for d in jax.devices()],
    }  # fmt: skip


def timeit(fn, repeats: int = 5, warmup: int = 1) -> float:
    """Median wall seconds of fn() over repeats, after warmup calls (compilation)."""
    for _ in range(warmup):
        fn()
    times = []
    for _ in range(repeats):
        t = time.perf_counter()
        fn()
        times.append(time.perf_counter() - t)
    return statistics.median(times)


def xla_flops(fn, *args) -> float:
    """FLOPs of one call fn(*args) by XLA's cost model. XLA counts the body of a scan once, not
    once per trip: pass one step's inputs (or multiply by the trip count)."""
    import jax

    cost = jax.jit(fn).lower(*args).compile().cost_analysis()
    cost = cost[0] if isinstance(cost, list) else cost
    return float(cost["flops"])


def matmul_roofline(width: int, dtype: str = "float32", rows: int = 256, chain: int = 100) -> float:
    """FLOP/s of dense (rows, width) x (width, width) matmuls alone, accumulating in float32: the
    better of one (rows * chain)-row product and a chain of `chain` dependent rows-row products
    (the shapes of the reward's and of SAC's layers), each the best of 24 timings. The most any
    dense-layer computation of that width reaches on this machine with XLA."""
    import jax
    import jax.numpy as jnp

    dt = jnp.dtype(dtype)
    dot = lambda x, w: jnp.dot(x.astype(dt), w, preferred_element_type=jnp.float32)  # noqa: E731
    w = jnp.full((width, width), 1.0 / width, dt)
    big = jax.jit(dot)
    step = lambda c, _: (jax.nn.relu(dot(c, w)), None)  # noqa: E731
    chained = jax.jit(lambda x: jax.lax.scan(step, x, None, length=chain)[0])
    x_big, x_small = jnp.ones((rows * chain, width), jnp.float32), jnp.ones((rows, width), jnp.float32)
    best = []
    for run in (lambda: big(x_big, w).block_until_ready(), lambda: chained(x_small).block_until_ready()):
        run()
        best.append(min(timeit(run, 3, 0) for _ in range(8)))
    return 2.0 * rows * chain * width * width / min(best)


def save(name: str, result: dict) -> None:
    RESULTS.mkdir(parents=True, exist_ok=True)
    out = {"benchmark": name, "machine": machine(), **result}
    (RESULTS / f"{name}.json").write_text(json.dumps(out, indent=2))
    print(json.dumps(out, indent=2))


DOCS_RESULTS = Path(__file__).parents[1] / "results"
"""The results files the documentation's tables are rendered from."""


def write_docs_results(script: str, name: str, argv: list[str] | None, record: dict) -> Path:
    """results/NAME.json ($DADS_BENCH_RESULTS/NAME.json when set): ``record`` after its command
    line (``python bench/SCRIPT ARGS``; ``script``: the bench script's ``__file__``, the arguments
    ``argv`` or sys.argv's) and where and when it ran."""
    script = Path(script).name
    given = sys.argv[1:] if argv is None else argv
    head = {"command": shlex.join(["python", f"bench/{script}", *given]), "date": time.strftime("%Y-%m-%d"),
            "cpu": platform.processor() or platform.machine(), "cores": os.cpu_count()}  # fmt: skip
    out = Path(os.environ.get("DADS_BENCH_RESULTS", DOCS_RESULTS)) / f"{name}.json"
    out.write_text(json.dumps({**head, **record}, indent=2, ensure_ascii=False) + "\n")
    return out


def point_mass_seeds(variants: dict[str, dict], seeds: int, keys: tuple[str, ...], after=None) -> list[dict]:
    """Train the point-mass preset once per (variant, seed) and summarise each key of the runs'
    summaries over the seeds (mean, std, min, max, values). ``after(run_dir, seed, summary)``
    may add keys to a summary while the run directory still exists."""
    import tempfile

    import numpy as np

    from dads.config import preset_config
    from dads.trainer import train

    rows = []
    for name, overrides in variants.items():
        runs = []
        for seed in range(seeds):
            with tempfile.TemporaryDirectory() as d:
                cfg = preset_config("point-mass", run_dir=f"{d}/run", seed=seed, progress=False, **overrides)
                summary = train(cfg)
                if after is not None:
                    after(f"{d}/run", seed, summary)
                runs.append(summary)
        row = {"variant": name, "seeds": seeds}
        for k in keys:
            vals = [r[k] for r in runs]
            row[k] = {"mean": round(float(np.mean(vals)), 3), "std": round(float(np.std(vals)), 3),
                      "min": round(float(np.min(vals)), 3), "max": round(float(np.max(vals)), 3),
                      "values": [round(float(v), 3) for v in vals]}  # fmt: skip
        rows.append(row)
        print(row, flush=True)
    return rows
