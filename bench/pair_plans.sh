#!/usr/bin/env bash
# Paired comparison of two planner builds with the evaluators held fixed: for each registry
# version of a finished `skillbase demo --out DIR` and each design, plan with OLD and with NEW,
# then simulate both plans on the same seeds (BATCHES × 24 runs, run indices 0–23 as in a demo
# round) in OLD's simulator and print the successes. A demo sweep cannot separate planner changes this size: the
# next round's evaluators are fitted on the logs the changed plans produced, and a 24-run round
# is noisy; here only the plan differs.
#
# usage: bench/pair_plans.sh OLD_BIN NEW_BIN DEMO_DIR WORLD.json [BATCHES] [DESIGN...]
#   designs default to tower hanger (bundled); pass faucet fish_high with AIDF_PROJECT_ROOT set
set -euo pipefail
if [ $# -lt 4 ]; then
  sed -n '2,10p' "$0" | sed 's/^# \{0,1\}//'
  exit 2
fi
OLD=$1 NEW=$2 DEMO=$3 WORLD=$4
BATCHES=${5:-20}
shift $(($# < 5 ? $# : 5))
DESIGNS=("$@")
[ ${#DESIGNS[@]} -gt 0 ] || DESIGNS=(tower hanger)
tmp=$(mktemp -d)
trap 'rm -rf "$tmp"' EXIT
printf '%-10s %-8s %14s %14s\n' registry design old new
for reg in "$DEMO"/registry/v*/; do
  v=$(basename "$reg")
  for d in "${DESIGNS[@]}"; do
    "$OLD" plan --design "$d" --evaluators "$reg" --out "$tmp/old.json" > /dev/null 2>&1
    "$NEW" plan --design "$d" --evaluators "$reg" --out "$tmp/new.json" > /dev/null 2>&1
    if cmp -s <(grep -o '"skill": *"[A-Za-z-]*"' "$tmp/old.json") <(grep -o '"skill": *"[A-Za-z-]*"' "$tmp/new.json"); then
      printf '%-10s %-8s %29s\n' "$v" "$d" "same actions"
      continue
    fi
    row=()
    for p in old new; do
      ok=0 n=0
      for b in $(seq 1 "$BATCHES"); do
        rm -rf "$tmp/runs"
        s=$("$OLD" simulate --design "$d" --plan "$tmp/$p.json" --evaluators "$reg" --world "$WORLD" --runs 24 \
          --seed $((b * 1000 + 7)) --out "$tmp/runs" 2> /dev/null | sed -n 's/.*success rate [0-9]*% (\([0-9]*\)\/.*/\1/p')
        ok=$((ok + s)) n=$((n + 24))
      done
      row+=("$ok/$n")
    done
    printf '%-10s %-8s %14s %14s\n' "$v" "$d" "${row[0]}" "${row[1]}"
  done
done
