#!/usr/bin/env bash
# Scale benchmark of issue 30: whole-process wall time and peak memory (GNU time's
# maximum resident set) of `linemap build` on fr079, the Freiburg campus and a "campus"
# of copies of fr079 side by side (tools/make_campus.py), every method, one run each.
# Prints a Markdown table; ratios are to fr079's time with the same method in the same
# run (the machines are shared: quote ratios, not seconds).
#
#   tools/scale_bench.sh [COPIES...]     # default: 10
#
# Needs ../shared/data (fr079-gfs, fr-campus-gfs), a release build (cargo build
# --release) and /usr/bin/time. Logs and outputs go to a temporary folder.
set -euo pipefail
cd "$(dirname "$0")/.."
bin=target/release/linemap
data=../shared/data
fr079=$data/fr079-gfs/freiburg-079-corrected.log.gz
campus=$data/fr-campus-gfs/freiburg-campus-corrected.log.gz
for f in "$bin" "$fr079" "$campus" /usr/bin/time; do
  [ -e "$f" ] || { echo "scale_bench: $f is missing" >&2; exit 1; }
done
work=$(mktemp -d "${TMPDIR:-/tmp}/linemap-scale.XXXXXX")
trap 'rm -rf "$work"' EXIT
copies=("${@:-10}")
for n in "${copies[@]}"; do
  python3 tools/make_campus.py "$fr079" "$work/campus$n.log.gz" --copies "$n" --per-row 10 >&2
done

# run LOG METHOD -> "seconds peak_MB points segments" (flags after METHOD are passed on)
run() {
  local log=$1 method=$2
  shift 2
  /usr/bin/time -f "%e %M" -o "$work/time" "$bin" build "$log" --method "$method" "$@" \
    --out-dir "$work/out" >"$work/summary" 2>/dev/null
  local t m
  read -r t m <"$work/time"
  local pts segs
  pts=$(sed -n 's/^[^:]*: \([0-9]*\) points.*/\1/p' "$work/summary")
  segs=$(sed -n 's/.* \([0-9]*\) segments (.*/\1/p' "$work/summary")
  echo "$t $((m / 1024)) $pts $segs"
}

echo "| log | method | points | segments | time, s | x fr079 | peak, MB |"
echo "|---|---|---:|---:|---:|---:|---:|"
for method in incremental offline em; do
  read -r t0 m0 p0 s0 < <(run "$fr079" "$method")
  echo "| fr079 | $method | $p0 | $s0 | $t0 | 1.0 | $m0 |"
  read -r t m p s < <(run "$campus" "$method")
  echo "| fr-campus | $method | $p | $s | $t | $(python3 -c "print(f'{$t/$t0:.1f}')") | $m |"
  for n in "${copies[@]}"; do
    read -r t m p s < <(run "$work/campus$n.log.gz" "$method")
    echo "| $n x fr079 | $method | $p | $s | $t | $(python3 -c "print(f'{$t/$t0:.1f}')") | $m |"
  done
done
