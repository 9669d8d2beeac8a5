#!/usr/bin/env bash
# CI: `linemap plan` / `run-task` / `stitch` on a real one-node Slurm cluster
# (tools/slurm/ci_cluster.sh, started here and stopped on exit).
#
#   tools/slurm/ci_test.sh            # as root, from anywhere; LINEMAP=path/to/linemap
#
# 1. Builds four bundled logs in one process (`linemap build A B C D`): the reference.
# 2. Run 1: tools/slurm/submit.sh plans them and submits the array (one task per log)
#    and the stitch job (--dependency=afterok, sbatch --wait): the stitched maps
#    (lines.json, SVG) must be byte-identical to the reference, batch.json must list no
#    failure.
# 3. Run 2: the array is submitted with a start delay and task 1 is cancelled (scancel)
#    while it runs; then stitch must refuse, naming task 1; the cancelled index is
#    submitted again with the stitch after it, and the maps must again be the
#    reference's bytes.
# 4. Run 3: one log planned in tiles (--tile-size: one task per tile), the array and the
#    stitch as real jobs: the stitched map must be byte-identical to
#    `linemap build --tile-size` in one process.
#
# Every wait is bounded; prints one PASS or FAIL line; exits non-zero on failure.
set -euo pipefail
cd "$(dirname "$0")/../.."
repo=$(pwd)
LINEMAP=${LINEMAP:-$repo/target/release/linemap}
case "$LINEMAP" in /*) ;; *) LINEMAP=$repo/$LINEMAP ;; esac
export LINEMAP
t0=$(date +%s)
work=$(mktemp -d "${TMPDIR:-/tmp}/linemap-slurm.XXXXXX")
status=FAIL
why="interrupted"

finish() {
  bash "$repo/tools/slurm/ci_cluster.sh" stop || true
  if [ "$status" = PASS ]; then
    rm -rf "$work"
    echo "slurm test: PASS ($(($(date +%s) - t0)) s)"
  else
    for f in "$work"/logs/*.out; do
      [ -f "$f" ] && { echo "----- $f -----"; tail -n 20 "$f"; }
    done
    echo "slurm test: FAIL: $why ($(($(date +%s) - t0)) s; files kept in $work)"
  fi
}
trap finish EXIT
fail() {
  why=$*
  exit 1
}
step() { echo "slurm test: $* ($(($(date +%s) - t0)) s)"; }

[ -x "$LINEMAP" ] || fail "no linemap binary at $LINEMAP (build it, or set LINEMAP)"
bash tools/slurm/ci_cluster.sh start || fail "the one-node cluster did not start"

inputs=(data/office.log.gz data/hall.log.gz data/circle.log.gz data/office-blur.log.gz)
flags=(--svg)
mkdir -p "$work/logs"
export SBATCH_FLAGS="--output=$work/logs/%x-%j.out"

step "reference: linemap build of ${#inputs[@]} logs in one process"
"$LINEMAP" build "${inputs[@]}" "${flags[@]}" --out-dir "$work/ref" --quiet ||
  fail "linemap build of the reference failed"

# The stitched maps of $1 are the reference's bytes, and batch.json lists no failure.
same_as_reference() {
  local n=0 f
  for f in "$work"/ref/*.lines.json "$work"/ref/*.svg; do
    cmp -s "$f" "$1/$(basename "$f")" || fail "$1/$(basename "$f") differs from linemap build's"
    n=$((n + 1))
  done
  [ "$n" -eq $((2 * ${#inputs[@]})) ] || fail "the reference has $n maps and SVGs, not $((2 * ${#inputs[@]}))"
  grep -q '"failed": 0' "$1/batch.json" || fail "$1/batch.json lists failures"
}

# The short hash naming the task folders of plan $1.
hash12() { sed -n 's/^ *"plan_hash": "\([0-9a-f]\{12\}\).*/\1/p' "$1"; }

# Waits (at most $2 s) until job $1 is in state $3.
wait_state() {
  local i s
  for ((i = 0; i < $2 * 4; i++)); do
    s=$(squeue -h -j "$1" -o %T 2>/dev/null || true)
    [ "$s" = "$3" ] && return 0
    sleep 0.25
  done
  fail "job $1 not $3 within $2 s (state: ${s:-gone})"
}

# Waits (at most $2 s) until no task of job $1 is queued or running.
wait_gone() {
  local i
  for ((i = 0; i < $2 * 4; i++)); do
    [ -z "$(squeue -h -j "$1" -o %i 2>/dev/null || true)" ] && return 0
    sleep 0.25
  done
  fail "job $1 still queued or running after $2 s"
}

step "run 1: submit.sh (plan, array, dependent stitch; sbatch --wait)"
WAIT=1 timeout 300 tools/slurm/submit.sh "$work/run1" "${inputs[@]}" "${flags[@]}" ||
  fail "run 1: the array or the stitch job failed (or took over 300 s)"
same_as_reference "$work/run1"

step "run 2: the array with a start delay; task 1 cancelled while it runs"
plan=$work/run2/plan.json
"$LINEMAP" plan "${inputs[@]}" "${flags[@]}" --out-dir "$work/run2" --quiet || fail "run 2: plan failed"
n=${#inputs[@]}
# shellcheck disable=SC2086
array=$(sbatch --parsable $SBATCH_FLAGS --array=0-$((n - 1)) \
  --export=ALL,PLAN="$plan",LINEMAP_TASK_DELAY_S=8 tools/slurm/linemap-array.sbatch)
array=${array%%;*}
wait_state "${array}_1" 60 RUNNING
scancel "${array}_1"
wait_gone "$array" 120
tasks=$work/run2/tasks/$(hash12 "$plan")
[ ! -e "$tasks-1/task.json" ] || fail "run 2: the cancelled task 1 wrote its result"
for k in 0 2 3; do
  [ -f "$tasks-$k/task.json" ] || fail "run 2: task $k has no result"
done
if "$LINEMAP" stitch "$plan" --quiet 2>"$work/stitch.err"; then
  fail "run 2: stitch with task 1 missing succeeded"
fi
grep -q "task 1 (data/hall.log.gz)" "$work/stitch.err" ||
  fail "run 2: stitch's error does not name task 1: $(cat "$work/stitch.err")"
[ ! -e "$work/run2/batch.json" ] || fail "run 2: the refused stitch wrote batch.json"

step "run 2: task 1 submitted again, then the stitch after it"
# shellcheck disable=SC2086
again=$(sbatch --parsable $SBATCH_FLAGS --array=1 --export=ALL,PLAN="$plan" \
  tools/slurm/linemap-array.sbatch)
again=${again%%;*}
# shellcheck disable=SC2086
timeout 300 sbatch --wait --quiet $SBATCH_FLAGS --dependency="afterok:$again" \
  --kill-on-invalid-dep=yes --export=ALL,PLAN="$plan" tools/slurm/linemap-stitch.sbatch ||
  fail "run 2: the re-submitted task or the stitch failed (or took over 300 s)"
same_as_reference "$work/run2"

step "run 3: one log in tiles (plan --tile-size: one task per tile, stitch merges them)"
tiled=data/hall-blur.log.gz
"$LINEMAP" build "$tiled" --tile-size 10 --svg --out-dir "$work/ref3" --quiet ||
  fail "run 3: linemap build --tile-size of the reference failed"
WAIT=1 timeout 300 tools/slurm/submit.sh "$work/run3" "$tiled" --tile-size 10 --svg ||
  fail "run 3: the tile array or the stitch job failed (or took over 300 s)"
n3=$(grep -c '"kind": "tile"' "$work/run3/plan.json")
[ "$n3" -ge 4 ] || fail "run 3: the plan has $n3 tile tasks, expected at least 4"
for f in "$work"/ref3/*.lines.json "$work"/ref3/*.svg; do
  cmp -s "$f" "$work/run3/$(basename "$f")" ||
    fail "run 3: the stitched $(basename "$f") differs from linemap build --tile-size's"
done
status=PASS
