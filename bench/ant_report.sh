#!/usr/bin/env bash
# Everything the docs' Ant results (docs/methods/off-dads.md) show, from one trained (or exported) Ant x-y run:
#   bash bench/ant_report.sh RUN OUT [ARCHIVE]
# RUN: a run directory (e.g. pretrained/ant-xy); OUT: where the evaluations go; ARCHIVE: optional
# directory of checkpoints saved along the training run (for the Delta-vs-env-steps curve; needs
# RUN to be the training run itself, with its metrics.csv); give ARCHIVE=kept for the run's own
# kept checkpoints (dads train --keep-every).
set -euo pipefail
RUN=$1
OUT=$2
ARCHIVE=${3:-}
DADS=${DADS:-dads}
PY=${PYTHON:-python}
mkdir -p "$OUT"
t0=$(date +%s)
stamp() { echo "== $1 ($(( $(date +%s) - t0 )) s)"; }
stamp "paper goals, dense and sparse (released and unit rewards), planner and random skills, 3 seeds"
$DADS evaluate --run "$RUN" --protocol paper-goals --random-baseline --seeds 3 --sparse-reward both \
  --out "$OUT/paper-goals" > "$OUT/paper-goals.json"
stamp "distance sweep 5-30 m, dense, 2 seeds"
$DADS evaluate --run "$RUN" --protocol distance-sweep --reward dense --seeds 2 --random-baseline \
  --out "$OUT/distance-sweep" > "$OUT/distance-sweep.json"
stamp "analyze"
$DADS analyze --run "$RUN" --out "$OUT/analysis" > "$OUT/analysis.json"
stamp "video: dense planning to (10, 10)"
$DADS plan --run "$RUN" --goal 10,10 --video --out "$OUT/plans" > "$OUT/plan_10_10.json"
stamp "planning diagnostics (3 seeds)"
$PY "$(dirname "$0")/planning_diagnostics.py" "$RUN" --seeds 3 --out "$OUT/diagnostics.json" > /dev/null
if [ -n "$ARCHIVE" ]; then
  stamp "Delta along the run"
  if [ "$ARCHIVE" = kept ]; then ARCHIVE_ARG=(); else ARCHIVE_ARG=("$ARCHIVE"); fi
  $PY "$(dirname "$0")/navigation_curve.py" "$RUN" "${ARCHIVE_ARG[@]}" --seeds 3 --out "$OUT/curve" > /dev/null
fi
stamp "done"
