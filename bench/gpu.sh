#!/usr/bin/env bash
# Benchmarks 1-4 on a GPU machine (JAX with CUDA), the same ratios as on CPU.
# Usage, from the repository root on a machine with an NVIDIA GPU:
#   bash bench/gpu.sh            # creates .venv-gpu with jax[cuda12] and runs the four scripts
set -euo pipefail
cd "$(dirname "$0")/.."
PY=${PYTHON:-python3}
if [ ! -x .venv-gpu/bin/python ]; then
  $PY -m venv .venv-gpu
  .venv-gpu/bin/pip install -q --upgrade pip
  .venv-gpu/bin/pip install -q -e . "jax[cuda12]==0.10.2"
fi
.venv-gpu/bin/python -c "import jax; assert jax.default_backend() == 'gpu', jax.devices(); print(jax.devices())"
export XLA_PYTHON_CLIENT_PREALLOCATE=false
mkdir -p bench/results
for b in sac_throughput reward_throughput loop_throughput planner_latency; do
  .venv-gpu/bin/python bench/$b.py
  mv bench/results/$b.json bench/results/gpu_$b.json
done
