#!/usr/bin/env bash
# Extracts MediaPipe's canonical face mesh (geometry_pipeline_metadata_landmarks.binarypb: 468
# vertices with UVs, 898 triangles, the 33-landmark Procrustes basis) from the npm package
# @mediapipe/face_mesh@0.4.1657299874 (Apache-2.0), checking the tarball's sha1 (the registry's
# dist.shasum) and the slice's sha256. moodshift decodes the protobuf itself (src/face/canonical.rs).
set -euo pipefail
cd "$(dirname "$0")"
work=$(mktemp -d)
trap 'rm -rf "$work"' EXIT
(cd "$work" && npm pack --silent @mediapipe/face_mesh@0.4.1657299874 >/dev/null)
tgz="$work/mediapipe-face_mesh-0.4.1657299874.tgz"
echo "3e042d4e89771b28ae14eea10e077076894673ee  $tgz" | sha1sum -c -
tar -xzf "$tgz" -C "$work" package/face_mesh_solution_packed_assets.data package/package.json
grep -q '"license": "Apache-2.0"' "$work/package/package.json"
data="$work/package/face_mesh_solution_packed_assets.data"
# Byte range of modules/face_geometry/data/geometry_pipeline_metadata_landmarks.binarypb, from
# package/face_mesh_solution_packed_assets_loader.js: [3737848, 3757224).
dd if="$data" of=geometry_pipeline_metadata_landmarks.binarypb bs=65536 iflag=skip_bytes,count_bytes \
  skip=3737848 count=19376 status=none
echo "bdbcda96dfcb7da883da124aaa2c55dee49770d934f0fcc71747f8c21bdc75b4  geometry_pipeline_metadata_landmarks.binarypb" | sha256sum -c -
