#!/bin/sh
# Regenerates the simulated logs in data/ (see data/README.md). Deterministic: the same
# seed writes the same bytes, and tests/synth.rs checks data/ is up to date.
set -eu
cd "$(dirname "$0")/.."
for world in office circle hall; do
    cargo run --release --quiet -- synth --world "$world" --seed 1 --out-dir data
done
