#!/usr/bin/env bash
# Benchmarks 1-4 on a GPU machine (JAX with CUDA), the same ratios as on CPU.
# From the repository root on a machine with an NVIDIA GPU:
#   bash bench/gpu.sh [NAME[:ARGS] ...]  # default: sac_throughput reward_throughput loop_throughput planner_latency
#   bash bench/gpu.sh "schedule_throughput:--suite humanoid-released"   # the released Humanoid config
# Python: $PYTHON (default python3) when its JAX already sees a GPU (the project's device image),
# else a new .venv-gpu with jax[cuda12] from the index. The packages that Python lacks go to
# $DADS_SITE (default /tmp/dads-site): from ./.whl when it exists (wheels put there beforehand,
# for a machine with no package index), else from the index. DADS_BENCH_ALLOW_CPU=1 runs the same
# steps on a CPU-only JAX (to check this script where there is no GPU).
set -euo pipefail
cd "$(dirname "$0")/.."
PY=${PYTHON:-python3}
SITE=${DADS_SITE:-/tmp/dads-site}
sees_gpu() { "$1" -c "import jax, sys; sys.exit(jax.default_backend() != 'gpu')" 2>/dev/null; }
if ! sees_gpu "$PY" && [ "${DADS_BENCH_ALLOW_CPU:-0}" != 1 ]; then
  if [ ! -x .venv-gpu/bin/python ]; then
    "$PY" -m venv .venv-gpu
    .venv-gpu/bin/pip install -q --upgrade pip
    .venv-gpu/bin/pip install -q -e . "jax[cuda12]==0.10.2"
  fi
  PY=.venv-gpu/bin/python
  sees_gpu "$PY" || { echo "gpu.sh: JAX sees no GPU here: $("$PY" -c 'import jax; print(jax.devices())')" >&2; exit 1; }
fi
export PYTHONPATH="$PWD/src:$SITE${PYTHONPATH:+:$PYTHONPATH}"
if ! "$PY" -c "import gymnasium, mujoco, tensorboardX, stable_baselines3" 2>/dev/null; then
  if [ -d .whl ]; then
    "$PY" -m pip install -q --no-index --no-deps --no-compile --no-cache-dir --upgrade --target "$SITE" .whl/*.whl
  else
    "$PY" -m pip install -q --target "$SITE" "gymnasium[mujoco]==1.4.0" tensorboardX==2.6.5 stable-baselines3==2.9.2
  fi
fi
"$PY" -c "import jax, dads; print('jax', jax.__version__, jax.devices())"
export XLA_PYTHON_CLIENT_PREALLOCATE=false MUJOCO_GL=${MUJOCO_GL:-egl}
OUTDIR=bench/results/gpu
mkdir -p "$OUTDIR"
BENCHES=("$@")
[ ${#BENCHES[@]} -gt 0 ] || BENCHES=(sac_throughput reward_throughput loop_throughput planner_latency)
for b in "${BENCHES[@]}"; do
  echo "== $b"
  args=()
  [[ $b == *:* ]] && read -r -a args <<< "${b#*:}"  # NAME:ARGS, the script's own arguments
  DADS_BENCH_RESULTS="$OUTDIR" "$PY" "bench/${b%%:*}.py" "${args[@]}"
done
echo "results in $OUTDIR (bench/check.py's floors are set for CPUs: not applied here)"
