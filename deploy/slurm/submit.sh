#!/usr/bin/env bash
# Submits a tidemark sweep as a Slurm array of SHARDS tasks and its merge as
# a job that runs when every task has succeeded (afterok). Usage:
#   SCENE=scenes/two_hop.ron SWEEP_ARGS='--seeds 100' deploy/slurm/submit.sh 50
# Prints the two job ids. TIDEMARK, RESULTS and MERGED pass through to the
# jobs (see sweep.sbatch and merge.sbatch).
set -euo pipefail
here="$(cd "$(dirname "$0")" && pwd)"
shards="${1:?usage: submit.sh SHARDS}"
: "${SCENE:?set SCENE to the scene file}"
export SCENE SWEEP_ARGS="${SWEEP_ARGS:-}" TIDEMARK="${TIDEMARK:-tidemark}" \
  RESULTS="${RESULTS:-tidemark-results}"
array=$(sbatch --parsable --array="0-$((shards - 1))" --export=ALL "$here/sweep.sbatch")
merge=$(sbatch --parsable --dependency="afterok:${array%%;*}" --export=ALL "$here/merge.sbatch")
echo "$array $merge"
