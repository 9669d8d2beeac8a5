#!/bin/bash
# Gathers a linemap plan's tasks into the maps and batch.json: `linemap stitch "$PLAN"`.
# Submitted after the array, with --dependency=afterok:<array job> (tools/slurm/submit.sh).
#
# PLAN     the plan.json written by `linemap plan` (required)
# OUT_DIR  where the maps and batch.json go (default: the plan's folder)
# LINEMAP  the linemap binary (default: linemap on PATH)
#
# Exit code 1 when an input failed to build (batch.json says which), as `linemap build`.
#SBATCH --job-name=linemap-stitch
#SBATCH --cpus-per-task=1
#SBATCH --time=00:30:00
#SBATCH --output=linemap-stitch-%j.out
set -euo pipefail
: "${PLAN:?set PLAN to the plan.json (sbatch --export=ALL,PLAN=...)}"
LINEMAP=${LINEMAP:-linemap}
if [ -n "${OUT_DIR:-}" ]; then
  exec "$LINEMAP" stitch "$PLAN" --out-dir "$OUT_DIR"
fi
exec "$LINEMAP" stitch "$PLAN"
