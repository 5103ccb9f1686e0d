import os
import shutil
import tempfile

os.environ.setdefault("MPLBACKEND", "Agg")
os.environ.setdefault("JAX_PLATFORMS", "cpu")
# imageio's ffmpeg reader, used by the video tests, would otherwise start ffmpeg with preexec_fn,
# which forks this (JAX) process and makes JAX warn "os.fork() was called ... deadlock"
os.environ.setdefault("IMAGEIO_FFMPEG_NO_PREVENT_SIGINT", "1")
# Ray starts its workers at nice 15 (its `worker_niceness`), so a `dads sweep` trial in the suite
# would wait behind every process of the other pytest workers: the local sweep test took 52 s
# alone, 86 s beside one other worker and 366 s beside two. Here trials run at the suite's priority.
os.environ.setdefault("RAY_worker_niceness", "0")

# XLA's CPU backend at LLVM optimisation level 1 instead of its default 2, in every JAX process of
# the suite (the workers, the CLI processes they start and Ray's trial workers inherit it): most of
# the suite's CPU time is the compilation of small programs that then run for seconds. Measured
# (the whole suite, 3 workers on 2 cores): level 2 1,068 s (user 31:04), level 1 874 s (user
# 25:00), level 0 893 s (user 25:12; its slower programs cost the learning tests more, e.g. the
# point-mass training fixture 78 s -> 124 s). Every test passes at each of the three levels; a
# user's `dads` keeps XLA's default.
if "xla_backend_optimization_level" not in os.environ.get("XLA_FLAGS", ""):
    os.environ["XLA_FLAGS"] = f"{os.environ.get('XLA_FLAGS', '')} --xla_backend_optimization_level=1".strip()

# JAX's persistent compilation cache, one fresh directory per test run: made by the process that
# loads this file first (xdist's controller, before it starts the workers, which inherit it) and
# removed by it at the end. Most subprocess tests compile the same small programs: a 3,000-step
# run takes 20 s cold and 7 s warm. The workers share it, so one may read an entry another is
# still writing: JAX then finds the stream truncated, warns and compiles instead (nothing wrong is
# loaded). Tests that SIGKILL a process start it without this cache (`cli_helpers.no_jax_cache_env`),
# so no torn entry is left behind (a process stopped by SIGINT/SIGTERM finishes the entry it writes).
_JAX_CACHE = None
if "JAX_COMPILATION_CACHE_DIR" not in os.environ:
    _worker = os.environ.get("PYTEST_XDIST_WORKER", "main")
    _JAX_CACHE = tempfile.mkdtemp(prefix=f"dads-test-jax-cache-{_worker}-")
    os.environ["JAX_COMPILATION_CACHE_DIR"] = _JAX_CACHE
    os.environ["JAX_PERSISTENT_CACHE_MIN_COMPILE_TIME_SECS"] = "0"
    os.environ["JAX_PERSISTENT_CACHE_MIN_ENTRY_SIZE_BYTES"] = "0"


def pytest_unconfigure(config):
    if _JAX_CACHE is not None:
        shutil.rmtree(_JAX_CACHE, ignore_errors=True)

# The longest test files first: `pytest -n 2 --dist loadfile --no-loadscope-reorder` hands files to
# the workers in collection order, so a long file collected last would run alone at the end while
# the other worker idles (without --no-loadscope-reorder, xdist >= 3.7 orders files by their number
# of tests instead, and this order is not used). Measured per-file wall times (the sum of each
# file's tests' times under `make test`), longest first. Two workers on two cores: measured one
# after the other in one checkout, three workers spent 1,683 s of CPU (user + sys) and 915 s of
# wall time on the suite, two 1,364 s and 791 s (a third worker fills the cores while one waits on
# Ray or a subprocess, but each process then runs slower than the time it fills).
# A file not named here runs after these, in collection order.
LONG_FILES = ("test_cli_planning", "test_diayn", "test_sweep", "test_reliability_round3",
              "test_cli_presets", "test_reliability", "test_hierarchical", "test_api",
              "test_evaluation", "test_reliability_windows", "test_training", "test_sac", "test_mbrl",
              "test_ensemble", "test_reward_schedule", "test_reproduce", "test_intrinsic_reward",
              "test_cli", "test_pretrained", "test_early_stop", "test_outputs",
              "test_reliability_round2", "test_reliability_files", "test_gcrl", "test_checkpoint",
              "test_ant_schedules", "test_halfcheetah", "test_architecture", "test_skill_dynamics",
              "test_jax_cache", "test_envs", "test_planning", "test_examples", "test_method_configs",
              "test_bench_results", "test_cli_fuzz")  # fmt: skip


def pytest_collection_modifyitems(session, config, items):
    def rank(item):
        name = item.path.stem
        return LONG_FILES.index(name) if name in LONG_FILES else len(LONG_FILES)

    items.sort(key=rank)  # stable: the order inside a file is kept
