#!/usr/bin/env bash
# The memory benchmark (README "Speed"; issue 39): peak resident memory and wall time of
#   trial run scenarios/safety.toml --traces   (108 arms x 99 patients, 3-12 days)
#   trial safety and trial report on that run
# and of the same three on a cohort ten times larger (990 patients drawn by `trial cohort
# generate`), measured with GNU time (/usr/bin/time -v, "Maximum resident set size"). The last
# column is each 10x figure over its 1x one. The 10x run needs about 25 GB of disk in WORK
# (its part files and traces) and half an hour on 2 cores; --skip-10x leaves it out. `trial
# report` still holds every trace's minutes and glucose (531 MB on the 1x run), so on the 10x
# run it is left out unless --report-10x is given (it would need about 5 GB).
#
# Usage: contrib/memory_bench.sh [--trial BIN] [--work DIR] [--skip-10x] [--report-10x]
set -euo pipefail
trial=target/release/trial
work=$(mktemp -d -t trial-memory-XXXXXX)
tenfold=1
report_10x=0
while [ $# -gt 0 ]; do
  case "$1" in
    --trial) trial=$2; shift 2 ;;
    --work) work=$2; shift 2 ;;
    --skip-10x) tenfold=0; shift ;;
    --report-10x) report_10x=1; shift ;;
    *) echo "unknown argument $1" >&2; exit 2 ;;
  esac
done
command -v /usr/bin/time > /dev/null || { echo "needs GNU time (/usr/bin/time; Debian: apt install time)" >&2; exit 2; }
mkdir -p "$work"

# measure LABEL COMMAND...: one row "LABEL wall_s peak_MB".
measure() {
  local label=$1; shift
  local log="$work/$label.time"
  # Exit 1 is a run in which some patient failed (its tables are written): measured all the same.
  local status=0
  /usr/bin/time -v "$@" > /dev/null 2> "$log" || status=$?
  if [ "$status" -gt 1 ]; then cat "$log" >&2; exit 1; fi
  local wall kb
  wall=$(awk -F': ' '/Elapsed \(wall clock\)/ {print $2}' "$log" | awk -F: '{ if (NF == 3) print $1*3600 + $2*60 + $3; else print $1*60 + $2 }')
  kb=$(awk -F': ' '/Maximum resident set size/ {print $2}' "$log")
  echo "$label $wall $((kb / 1024))"
}

# run_set TAG REPORT [RUN ARGS...]: the run, trial safety, and trial report when REPORT is 1.
run_set() {
  local tag=$1 report=$2; shift 2
  rm -rf "$work/$tag"
  measure "run_$tag" "$trial" run scenarios/safety.toml --traces --out "$work/$tag" --quiet --restart "$@"
  measure "safety_$tag" "$trial" safety "$work/$tag"
  if [ "$report" = 1 ]; then measure "report_$tag" "$trial" report "$work/$tag"; fi
}

rows=$(run_set 1x 1)
if [ "$tenfold" = 1 ]; then
  "$trial" cohort generate --n 990 --seed 39 --out "$work/cohort_990.csv" > /dev/null
  rows="$rows
$(run_set 10x "$report_10x" --cohort "$work/cohort_990.csv")"
fi
echo "| job | wall, s | peak resident memory, MB | 10x / 1x |"
echo "|---|---|---|---|"
echo "$rows" | awk '
  { label[NR] = $1; wall[NR] = $2; mb[NR] = $3; split($1, p, "_"); key[NR] = p[1]; size[NR] = p[2];
    if (p[2] == "1x") base[p[1]] = $3 }
  END { for (i = 1; i <= NR; i++) {
          ratio = (size[i] == "10x" && base[key[i]] > 0) ? sprintf("%.2f", mb[i] / base[key[i]]) : "-";
          printf "| %s | %.1f | %d | %s |\n", label[i], wall[i], mb[i], ratio } }'
echo "(work directory: $work)"
