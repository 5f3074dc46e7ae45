#!/bin/bash
# Usage: contrib/slurm/submit.sh SCENARIO.toml OUT_DIR [SHARDS] [extra sbatch options...]
# Queues SHARDS (default 4) array tasks of trial-array.sbatch and trial-merge.sbatch after
# them (afterok). Prints "<array job id> <merge job id>". OUT_DIR must be on a filesystem
# every node sees; the merged tables land in OUT_DIR/merged.
set -euo pipefail
here="$(cd "$(dirname "${BASH_SOURCE[0]}")" && pwd)"
scenario="$(realpath "${1:?usage: submit.sh SCENARIO OUT_DIR [SHARDS]}")"
out="$(realpath -m "${2:?usage: submit.sh SCENARIO OUT_DIR [SHARDS]}")"
shards="${3:-4}"
shift $(( $# < 3 ? $# : 3 ))
mkdir -p "$out/logs"
export TRIAL_SCENARIO="$scenario" TRIAL_OUT="$out"
array=$(sbatch --parsable --export=ALL --array="1-$shards" \
    --output="$out/logs/shard-%a.out" "$@" "$here/trial-array.sbatch")
array="${array%%;*}"
merge=$(sbatch --parsable --export=ALL --dependency="afterok:$array" \
    --output="$out/logs/merge.out" "$@" "$here/trial-merge.sbatch")
echo "${array} ${merge%%;*}"
