#!/usr/bin/env bash
# Same seed, same numbers: short runs of every method (and four plans) with two source trees,
# then their metrics.csv rows compared column by column (the timing columns env_steps_per_s and
# plan_ms excluded; columns only one side has are listed, not compared). For refactors that must
# not change behaviour.
#   bench/behaviour_check.sh BEFORE_SRC AFTER_SRC OUT     e.g. a `git worktree` of main's src/
set -euo pipefail
BEFORE=$1; AFTER=$2; OUT=$3
PY=${PYTHON:-$(dirname "$0")/../.venv/bin/python}
PRE=$(cd "$(dirname "$0")/.." && pwd)/pretrained
run_all() {  # SRC DIR
  local src=$1 dir=$2; rm -rf "$dir"; mkdir -p "$dir"
  local dads="env PYTHONPATH=$src JAX_PLATFORMS=cpu $PY -m dads.cli"
  local t="--total-env-steps 3000 --eval-every 2 --checkpoint-every 3 --no-progress"
  $dads train --preset point-mass $t --run-dir "$dir/dads" > /dev/null
  $dads train --preset point-mass-diayn $t --run-dir "$dir/diayn" > /dev/null
  $dads train --preset point-mass $t --on-policy --collect-steps 400 --run-dir "$dir/dads-onpolicy" > /dev/null
  $dads hierarchical --run "$PRE/point-mass-dads" --goal 3,3 --total-env-steps 2000 --no-progress \
    --run-dir "$dir/hier" > /dev/null
  $dads gcrl --env point-mass --total-env-steps 2000 --no-progress --run-dir "$dir/gcrl" > /dev/null
  $dads mbrl --env point-mass --variant weak-oracle --total-env-steps 1500 --no-progress \
    --run-dir "$dir/mbrl" > /dev/null
  for r in dads gcrl mbrl; do
    $dads plan --run "$dir/$r" --goal 3,3 --steps 30 --out "$dir/plan-$r" > "$dir/plan-$r.json"
  done
  $dads plan --run "$PRE/point-mass-discrete" --goal 3,3 --steps 30 --out "$dir/plan-disc" > "$dir/plan-disc.json"
}
run_all "$BEFORE" "$OUT/before"
run_all "$AFTER" "$OUT/after"
"$PY" - "$OUT" <<'PY'
import csv, json, math, sys
out = sys.argv[1]
ok = True
for r in ["dads", "diayn", "dads-onpolicy", "hier", "gcrl", "mbrl"]:
    a = list(csv.DictReader(open(f"{out}/before/{r}/metrics.csv")))
    b = list(csv.DictReader(open(f"{out}/after/{r}/metrics.csv")))
    common = [k for k in a[0] if k in b[0] and k not in ("env_steps_per_s", "plan_ms")]
    same = len(a) == len(b) and all(x[k] == y[k] for x, y in zip(a, b, strict=True) for k in common)
    ok &= same
    print(f"{r:14s} {len(a)} rows, {len(common)} columns: {'identical' if same else 'DIFFERENT'}"
          f"; only after: {[k for k in b[0] if k not in a[0]]}")
for p in ["plan-dads", "plan-gcrl", "plan-mbrl", "plan-disc"]:
    a = json.load(open(f"{out}/before/{p}.json", encoding="utf-8"))
    b = json.load(open(f"{out}/after/{p}.json", encoding="utf-8"))
    nan = lambda v: v is None or (isinstance(v, float) and math.isnan(v))  # noqa: E731
    same = all(a[k] == b[k] or (nan(a[k]) and nan(b[k])) for k in a if k in b and k != "figure")
    ok &= same
    print(f"{p:14s} {'identical' if same else 'DIFFERENT'}; only after: {sorted(set(b) - set(a))}")
sys.exit(0 if ok else 1)
PY
