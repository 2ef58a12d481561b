#!/bin/sh
# dgkf batch as a Slurm job array (docs/usage.md, "Past one machine"): task I of N processes
# shard I/N of the logs in $LOGS into $OUT and writes $OUT/shard-I.json; afterwards
#   dgkf batch merge $OUT/shard-*.json --summary summary.json --junit junit.xml
# gives the summary, JUnit XML and exit status of the whole batch.
#   LOGS=/data/logs OUT=/data/out sbatch --array=0-2 slurm-array.sbatch
#SBATCH --job-name=dgkf-batch
set -u
"${DGKF:-dgkf}" batch "$LOGS" --recursive --out-dir "$OUT" \
  --shard "$SLURM_ARRAY_TASK_ID/$SLURM_ARRAY_TASK_COUNT" \
  --summary "$OUT/shard-$SLURM_ARRAY_TASK_ID.json"
status=$?
# 1 (a gate failed) and 2 (a log could not be processed) are results, kept in the summary
# for the merge to report; anything else is a failed task.
[ "$status" -le 2 ]
