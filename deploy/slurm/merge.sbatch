#!/bin/bash
# The merge of a tidemark sweep's shards (see sweep.sbatch): run after the
# array with --dependency=afterok:JOBID. Writes the table that the
# unsharded sweep writes, and exits non-zero if a case is missing.
#SBATCH --job-name=tidemark-merge
#SBATCH --cpus-per-task=1
#SBATCH --mem=64M
#SBATCH --time=00:10:00
#SBATCH --output=tidemark-merge-%j.out
set -euo pipefail
: "${TIDEMARK:=tidemark}"
: "${RESULTS:=tidemark-results}"
: "${MERGED:=$RESULTS/sweep.csv}"   # .csv or .json
"$TIDEMARK" sweep merge "$RESULTS"/shard-*.jsonl --out "$MERGED"
