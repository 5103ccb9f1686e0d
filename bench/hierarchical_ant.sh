#!/usr/bin/env bash
# Paper fig. 8 (left) on the Ant: a meta-controller per paper goal on the frozen skills of each
# given run (DADS and/or DIAYN), the paper's 200,000 env steps per goal by default, then the figure
# (with zero-shot MPPI on the DADS runs for reference).
# Usage: bash bench/hierarchical_ant.sh OUT STEPS NAME=SKILLS_RUN [NAME=SKILLS_RUN ...]
#   e.g. bash bench/hierarchical_ant.sh runs/hier-ant 200000 dads=pretrained/ant-xy diayn=runs/ant-diayn
# Finished runs under OUT/meta are reused, interrupted ones resumed. GOALS="10,10 5,10" runs a
# subset (e.g. two processes on two cores); NO_FIGURE=1 skips the figure.
set -euo pipefail
OUT=${1:?usage: hierarchical_ant.sh OUT STEPS NAME=SKILLS_RUN ...}
STEPS=${2:?steps per goal}
shift 2
read -r -a GOALS <<< "${GOALS:-10,10 -10,10 -10,-10 10,-10 0,-10 5,10}"
mkdir -p "$OUT/meta"
for pair in "$@"; do
  name=${pair%%=*}; skills=${pair#*=}
  for g in "${GOALS[@]}"; do
    d="$OUT/meta/$name-goal${g/,/_}"
    if [ -f "$d/summary.json" ]; then continue; fi
    if [ -f "$d/config.json" ]; then
      dads hierarchical --resume "$d" --no-progress > /dev/null
    else
      dads hierarchical --run "$skills" --goal="$g" --total-env-steps "$STEPS" --run-dir "$d" \
        --eval-every 25 --no-progress > /dev/null
    fi
  done
done
[ -n "${NO_FIGURE:-}" ] || dads analyze --figure hierarchical --compare "$OUT"/meta/* --out "$OUT/figure"
