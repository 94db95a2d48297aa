#!/bin/bash
# A tidemark sweep as a Slurm job array: each array task runs one shard of
# the sweep's cases and appends every finished case to its own JSON-lines
# file; a requeued or resubmitted task resumes where it stopped. Submit it
# with its merge through deploy/slurm/submit.sh, or by hand:
#
#   jid=$(sbatch --parsable --array=0-49 --export=ALL,SCENE=scenes/two_hop.ron deploy/slurm/sweep.sbatch)
#   sbatch --dependency=afterok:$jid --export=ALL deploy/slurm/merge.sbatch
#
# tidemark takes the shard from Slurm: I = SLURM_ARRAY_TASK_ID −
# SLURM_ARRAY_TASK_MIN and N = SLURM_ARRAY_TASK_COUNT, so an array numbered
# 0-49 or 1-50 is the same 50 shards (the step must be 1).
#
# Resources of one case, measured on a 2-core x86-64 machine (no GPU):
#   projected source: 1 core, 14 MB peak, about 6 s for the whole two_hop;
#   rendered source (lavapipe, 1440×1080): about 1.8 cores, 231 MB peak,
#   about 15 minutes for the whole two_hop (2.5× real time).
# A shard runs its cases one after another on its cores (rayon), so give
# it the cores and the memory of the cases it runs at once.
#SBATCH --job-name=tidemark-sweep
#SBATCH --array=0-9
#SBATCH --cpus-per-task=1
#SBATCH --mem=256M
#SBATCH --time=02:00:00
#SBATCH --output=tidemark-sweep-%A_%a.out
set -euo pipefail
: "${TIDEMARK:=tidemark}"           # the binary
: "${SCENE:?set SCENE to the scene file}"
: "${SWEEP_ARGS:=}"                 # e.g. --seeds 100 --control-noise "realistic;realistic*2"
: "${RESULTS:=tidemark-results}"    # a folder every node sees
mkdir -p "$RESULTS"
export RAYON_NUM_THREADS="${SLURM_CPUS_PER_TASK:-1}"
# shellcheck disable=SC2086
exec "$TIDEMARK" sweep "$SCENE" $SWEEP_ARGS \
  --cases "$RESULTS/shard-${SLURM_ARRAY_TASK_ID}.jsonl" --resume
