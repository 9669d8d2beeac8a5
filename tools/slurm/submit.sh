#!/usr/bin/env bash
# Plan a batch of logs and run it on Slurm: one array task per log, then a stitch job that
# waits for the whole array (--dependency=afterok). See docs/cluster.md.
#
#   tools/slurm/submit.sh OUT_DIR INPUT... [linemap plan flags: --method offline --png ...]
#
# Run it from a folder every node sees (the jobs start there, and relative inputs are
# read from there). Prints the two job ids. Environment:
#   LINEMAP          the linemap binary (default: linemap on PATH)
#   SBATCH_FLAGS     extra sbatch flags for both jobs (e.g. "--partition=batch --account=x")
#   ARRAY_THROTTLE   at most this many tasks at once (sbatch --array=0-N%T)
#   WAIT=1           wait for the stitch job to end; exit with its exit code
set -euo pipefail
here=$(cd "$(dirname "$0")" && pwd)
[ $# -ge 2 ] || { echo "usage: $0 OUT_DIR INPUT... [plan flags]" >&2; exit 2; }
out_dir=$1
shift
LINEMAP=${LINEMAP:-linemap}
"$LINEMAP" plan "$@" --out-dir "$out_dir" --quiet
plan=$out_dir/plan.json
# Every task has one "kind" key; nothing else in a plan does.
n=$(grep -c '"kind":' "$plan")
[ "$n" -ge 1 ] || { echo "submit: $plan has no tasks" >&2; exit 1; }
range=0-$((n - 1))${ARRAY_THROTTLE:+%$ARRAY_THROTTLE}
export PLAN=$plan LINEMAP
# shellcheck disable=SC2086 # SBATCH_FLAGS is a list of flags
array=$(sbatch --parsable ${SBATCH_FLAGS:-} --array="$range" --export=ALL \
  "$here/linemap-array.sbatch")
array=${array%%;*}
echo "submit: plan $plan, $n tasks: array job $array" >&2
wait_flag=()
[ "${WAIT:-0}" = 1 ] && wait_flag=(--wait)
# The stitch is cancelled, not left pending, when a task fails or is cancelled.
rc=0
# shellcheck disable=SC2086
stitch=$(sbatch --parsable ${SBATCH_FLAGS:-} "${wait_flag[@]}" \
  --dependency="afterok:$array" --kill-on-invalid-dep=yes --export=ALL \
  "$here/linemap-stitch.sbatch") || rc=$?
echo "$array ${stitch%%;*}"
exit "$rc"
