#!/bin/bash
# Merges the shards of trial-array.sbatch into one run directory ($TRIAL_OUT/merged).
# Queue it with --dependency=afterok:<array job id> (submit.sh does). A shard whose patients
# failed still exits 0 (failures are rows); this job exits 1 in that case, 2 if a shard is
# missing or damaged.
#SBATCH --job-name=trial-merge
#SBATCH --cpus-per-task=1
set -euo pipefail
: "${TRIAL_OUT:?set TRIAL_OUT}"
exec "${TRIAL:-trial}" merge "$TRIAL_OUT"/shard-* --out "$TRIAL_OUT/merged" --quiet
