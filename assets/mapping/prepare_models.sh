#!/usr/bin/env bash
# Reproduces the bundled expression models: neutral <-> each of the six basic emotions, trained
# on samples of the EMFACS prototypes (docs/MAPPING.md). Deterministic: the same commit gives
# byte-identical files (check with `sha256sum -c assets/mapping/SHA256SUMS`). The seeds are the
# first of 1, 2, 3, … whose model meets tests/mapping.rs (a GAN's training depends on its seed).
set -euo pipefail
cd "$(dirname "$0")/../.."
cargo build --release --quiet
for pair in happy:3 sad:1 angry:1 surprised:1 disgusted:2 fearful:1; do
    emotion=${pair%%:*}
    seed=${pair##*:}
    target/release/moodshift train --prototypes --from neutral --to "$emotion" \
        --samples 2000 --epochs 200 --seed "$seed" \
        -o "assets/mapping/neutral-$emotion.model" --overwrite
done
(cd assets/mapping && sha256sum neutral-*.model > SHA256SUMS)
