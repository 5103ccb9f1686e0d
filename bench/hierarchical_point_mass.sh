#!/usr/bin/env bash
# Paper fig. 8 (left) on the point-mass: meta-controllers on frozen DADS and DIAYN skills, 3 seeds
# of skills each, on the paper's six goals scaled by 0.6 (the arena is 10 m), then the figure.
# Usage: bash bench/hierarchical_point_mass.sh OUT [STEPS]   (OUT/skills is reused if present)
set -euo pipefail
OUT=${1:?usage: hierarchical_point_mass.sh OUT [STEPS]}
STEPS=${2:-30000}
mkdir -p "$OUT/skills" "$OUT/meta"
GOALS=("6,6" "-6,6" "-6,-6" "6,-6" "0,-6" "3,6")
for s in 0 1 2; do
  for m in dads diayn; do
    preset=point-mass; [ "$m" = diayn ] && preset=point-mass-diayn
    [ -f "$OUT/skills/$m-$s/summary.json" ] ||
      dads train --preset $preset --seed $s --run-dir "$OUT/skills/$m-$s" --no-progress > /dev/null
    for g in "${GOALS[@]}"; do
      d="$OUT/meta/$m-$s-goal${g/,/_}"
      [ -f "$d/summary.json" ] ||
        dads hierarchical --run "$OUT/skills/$m-$s" --goal="$g" --seed $s --total-env-steps "$STEPS" \
          --run-dir "$d" --no-progress > /dev/null
    done
  done
done
dads analyze --figure hierarchical --compare "$OUT"/meta/* --out "$OUT/figure"
