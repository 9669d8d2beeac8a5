#!/bin/sh
# Regenerates the simulated logs in data/ (see data/README.md). Deterministic: the same
# seed writes the same bytes, and tests/synth.rs checks data/ is up to date. The list
# matches linemap::synth::BUNDLED.
set -eu
cd "$(dirname "$0")/.."
for world in office circle hall; do
    cargo run --release --quiet -- synth --world "$world" --seed 1 --out-dir data
done
# Registration blur of real SLAM-corrected logs (2 cm, 0.3 degrees) and 15 cm walls.
for world in office hall; do
    cargo run --release --quiet -- synth --world "$world" --seed 1 \
        --pose-noise 0.02 0.3 --wall-thickness 0.15 --name "$world-blur" --out-dir data
done
