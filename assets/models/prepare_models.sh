#!/usr/bin/env bash
# Reproduces the ONNX face models in this folder from the PyPI wheel mediapipe==0.10.14.
#   1. downloads the wheel (pip), extracts the three .tflite files and checks their sha256
#      against the wheel's RECORD values listed below;
#   2. converts each with tf2onnx 1.17.0 (needs tensorflow-cpu 2.21.0, onnx 1.23.2) at opset 13.
# The attention model keeps MediaPipe's three custom ops as TFL_* nodes; moodshift implements them
# (src/track/ops.rs). Conversion is an offline step: neither TensorFlow nor Python is needed to
# build or run moodshift. Usage: assets/models/prepare_models.sh [python-with-tf2onnx]
set -euo pipefail
cd "$(dirname "$0")"
py=${1:-python3}
work=$(mktemp -d)
trap 'rm -rf "$work"' EXIT
"$py" -m pip download --quiet --no-deps --only-binary=:all: --python-version 3.11 \
  --platform manylinux_2_17_x86_64 -d "$work" mediapipe==0.10.14
wheel=$(ls "$work"/mediapipe-0.10.14-*.whl)
unzip -q -o -j "$wheel" \
  mediapipe/modules/face_detection/face_detection_short_range.tflite \
  mediapipe/modules/face_landmark/face_landmark.tflite \
  mediapipe/modules/face_landmark/face_landmark_with_attention.tflite -d "$work"
(cd "$work" && sha256sum -c <<'SUMS'
bbff11cebd1eb27a1e004cae0b0e63ec8c551cbf34a4451148b4908b8db3eca8  face_detection_short_range.tflite
1055cb9d4a9ca8b8c688902a3a5194311138ba256bcc94e336d8373a5f30c814  face_landmark.tflite
e06a804e0144f9929eda782122916b35d60c697c3c9344013ca2bbe76a6ce2b4  face_landmark_with_attention.tflite
SUMS
)
here=$(pwd)
for m in face_detection_short_range face_landmark face_landmark_with_attention; do
  # Relative names from inside the scratch folder keep its random path out of the ONNX file.
  (cd "$work" && "$py" -m tf2onnx.convert --tflite "$m.tflite" --output "$m.onnx" --opset 13 \
    >"$m.log" 2>&1) || { cat "$work/$m.log"; exit 1; }
  cp "$work/$m.onnx" "$here/$m.onnx"
done
sha256sum ./*.onnx | sed "s|  ./|  |" > SHA256SUMS
cat SHA256SUMS
