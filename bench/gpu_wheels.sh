#!/usr/bin/env bash
# Fill ./.whl with the wheels bench/gpu.sh needs on a GPU machine that has no package index (the
# device image has Python 3.12 with CUDA JAX, flax, optax, torch, matplotlib; it lacks these).
# Run here, where pip reaches an index; then carry .whl to the GPU machine with the repository.
#   bash bench/gpu_wheels.sh [PYTHON_VERSION]     # default 3.12
set -euo pipefail
cd "$(dirname "$0")/.."
V=${1:-3.12}
PLAT=()
for p in manylinux_2_28_x86_64 manylinux_2_27_x86_64 manylinux_2_17_x86_64 manylinux2014_x86_64 \
         manylinux1_x86_64; do PLAT+=(--platform "$p"); done
python3 -m pip download -q --no-deps --only-binary=:all: --python-version "$V" --implementation cp \
  "${PLAT[@]}" -d .whl gymnasium==1.4.0 farama-notifications==0.0.4 mujoco==4.0.1 mujoco-core==4.0.1 \
  glfw==2.11.1 pyopengl==3.1.10 tensorboardX==2.6.5 stable-baselines3==2.9.2
ls -la .whl
