#!/usr/bin/env bash
# The twin's check against a truth it does not share (docs/twin.md, "Checked against a
# truth"): simulate OHSU patients for a week in the free-living world on pump therapy and on
# the hybrid closed loop (scenarios/twin/cross_family_truth.toml), fit a UVA/Padova twin to
# the first DAYS days of each patient's pump-therapy week, then report per patient
#   (a) the twin's error on the held-out days' CGM (trial twin replay --from-min), and
#   (b) the twin's predicted change of time in range from pump therapy to the hybrid loop
#       on the same week's meals (its median and 90 % credible interval across draws),
#       against the true patient's change.
#
# Usage: contrib/twin_check.sh [--trial BIN] [--work DIR] [--patients "vp001 vp002 ..."] [--days 3]
set -euo pipefail
trial=target/release/trial
work=$(mktemp -d -t trial-twin-check-XXXXXX)
patients="vp001 vp002 vp003 vp004 vp005"
days=3
while [ $# -gt 0 ]; do
  case "$1" in
    --trial) trial=$2; shift 2 ;;
    --work) work=$2; shift 2 ;;
    --patients) patients=$2; shift 2 ;;
    --days) days=$2; shift 2 ;;
    *) echo "unknown argument $1" >&2; exit 2 ;;
  esac
done
root=$(cd "$(dirname "$0")/.." && pwd)
mkdir -p "$work"
"$trial" run "$root/scenarios/twin/cross_family_truth.toml" --out "$work/truth" --traces --quiet --restart \
  --patients "$(tr ' ' ',' <<< "$patients")"
tir_col=$(head -1 "$work/truth/patients.csv" | tr ',' '\n' | grep -n '^pct_70_180$' | cut -d: -f1)
tir() { awk -F, -v a="$1" -v p="$2" -v c="$tir_col" '$1 == a && $2 == p { print $c }' "$work/truth/patients.csv"; }
weight_col=$(head -1 "$root/cohorts/ohsu99.csv" | tr ',' '\n' | grep -n '^weight_kg$' | cut -d: -f1)
held_out_min=$(awk -v d="$days" 'BEGIN { print d * 1440 }')
echo "| patient | held-out MARD, % | held-out RMSE, mg/dL | readings in the 5-95 % band, % | predicted TIR change, points (90 % CrI) | true TIR change, points |"
echo "|---|---|---|---|---|---|"
for p in $patients; do
  d="$work/$p"
  mkdir -p "$d"
  w=$(awk -F, -v p="$p" -v c="$weight_col" '$1 == p { print $c }' "$root/cohorts/ohsu99.csv")
  "$trial" twin record "$work/truth" --arm standard_announced --patient "$p" --out "$d/record.csv" > /dev/null
  "$trial" twin fit "$d/record.csv" --weight "$w" --days "$days" --draws 200 --burn-in 500 --iterations 1000 \
    --out "$d/fit" > /dev/null
  replay=$("$trial" twin replay "$d/record.csv" --cohort "$d/fit/cohort.csv" --from-min "$held_out_min")
  mard=$(sed -E 's/.*MARD ([0-9.]+) %.*/\1/' <<< "$replay")
  rmse=$(sed -E 's/.*RMSE ([0-9.]+) mg.*/\1/' <<< "$replay")
  inside=$(sed -E 's/.*; ([0-9.]+) % of readings inside.*/\1/' <<< "$replay")
  # The same week's meals and arms on the twin's draws.
  sed -e "0,/^name = .*/s//name = \"twin_$p\"/" \
      -e "s|^cohort = .*|cohort = \"fit/cohort.csv\"|" \
      -e "s|^source = \"generate\"|source = \"csv\"\npath = \"fit/meals.csv\"\ndays = 7|" \
      -e '/^min_days/d' -e '/^max_days/d' \
      "$root/scenarios/twin/cross_family_truth.toml" > "$d/twin.toml"
  # Exit 1 is a run in which some draw failed (its tables are written, the failure is a row).
  "$trial" run "$d/twin.toml" --out "$d/run" --quiet --restart || [ $? -eq 1 ]
  "$trial" twin bands "$d/run" --baseline standard_announced --out "$d/bands.csv" > /dev/null
  predicted=$(awk -F, '$1 == "hybrid" && $2 == "pct_70_180" && $3 ~ /^change/ { printf "%.1f (%.1f to %.1f)", $6, $5, $7 }' "$d/bands.csv")
  truth=$(awk -v a="$(tir hybrid "$p")" -v b="$(tir standard_announced "$p")" 'BEGIN { printf "%.1f", a - b }')
  echo "| $p | $mard | $rmse | $inside | $predicted | $truth |"
done
