#!/bin/bash
# One task of a linemap plan per array index: `linemap run-task "$PLAN"`, the index taken
# from SLURM_ARRAY_TASK_ID. Submitted by tools/slurm/submit.sh (see docs/cluster.md):
#
#   sbatch --array=0-$((N-1)) --export=ALL,PLAN=out/plan.json tools/slurm/linemap-array.sbatch
#
# PLAN     the plan.json written by `linemap plan` (required)
# LINEMAP  the linemap binary (default: linemap on PATH)
# LINEMAP_TASK_DELAY_S  seconds to sleep before the task (default 0; the CI test uses it
#          to cancel a task while it runs)
#
# A task rewrites the same files when retried or requeued (they are named by the plan's
# hash and the index), so `--requeue` and re-submitting a cancelled index are safe.
#SBATCH --job-name=linemap-task
#SBATCH --cpus-per-task=1
#SBATCH --time=02:00:00
#SBATCH --requeue
#SBATCH --output=linemap-task-%A_%a.out
set -euo pipefail
: "${PLAN:?set PLAN to the plan.json (sbatch --export=ALL,PLAN=...)}"
LINEMAP=${LINEMAP:-linemap}
if [ "${LINEMAP_TASK_DELAY_S:-0}" != 0 ]; then
  sleep "$LINEMAP_TASK_DELAY_S"
fi
# One worker thread per CPU Slurm gave the task (for a plan made with the default
# `threads: 0`; the thread count does not change the output).
export RAYON_NUM_THREADS=${RAYON_NUM_THREADS:-${SLURM_CPUS_PER_TASK:-1}}
exec "$LINEMAP" run-task "$PLAN"
