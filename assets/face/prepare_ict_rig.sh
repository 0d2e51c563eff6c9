#!/usr/bin/env bash
# Makes assets/face/ict_rig.bin and ict_teeth.bin from ICT-FaceKit's compact extract (default
# ../shared/face/ict-facekit; MIT, see NOTICE): the 53 scanned expressions transferred onto
# MediaPipe's canonical mesh by moodshift's own code (src/face/ict.rs, examples/prepare_ict_rig.rs),
# their weight scale set with MediaPipe's blendshape network (src/export/still.rs). Checks the
# inputs' sha256, prints the registration report and the output's sha256 (recorded in
# src/face/rig.rs as ICT_RIG_SHA256); then the teeth rows (examples/prepare_ict_teeth.rs,
# sha256 recorded in src/face/teeth.rs as ICT_TEETH_SHA256).
set -euo pipefail
cd "$(dirname "$0")/../.."
ict="${1:-../shared/face/ict-facekit}"
(cd "$ict" && sha256sum -c - <<'SUMS'
b20a78d8fc51657e14f3e00c8abb538d786ad00aa63210328c22565e583167e1  LICENSE
97987f5efe44cd106b277396a067f4803d043b90b9b8c5d789ba630074b39b43  expressions.bin.gz
72a5c7c6b87b07e4092bcfa3add2ffc6ed78c65de70468331f8b5f2c14f52d15  neutral.obj.gz
4f9b35306299980dd46bee4a6b79bb95dfae1953693b74b35a64f7febfd081a5  vertex_indices.json
SUMS
)
cmp -s "$ict/LICENSE" assets/face/LICENSE.ict-facekit
cargo run --release --quiet --example prepare_ict_rig -- "$ict" assets/face/ict_rig.bin
cargo run --release --quiet --example prepare_ict_teeth -- "$ict" assets/face/ict_teeth.bin
