#!/usr/bin/env bash
# Peak resident memory and wall time of a 2-minute 1280x720 transcode (testsrc2 + AAC), moodshift
# beside the ffmpeg CLI at the same preset and CRF. Usage: benches/peak_memory.sh [preset]
set -euo pipefail
cd "$(dirname "$0")/.."
preset=${1:-medium}
work=$(mktemp -d)
trap 'rm -rf "$work"' EXIT
cargo build --release --quiet
ffmpeg -y -v error -f lavfi -i testsrc2=size=1280x720:rate=30 -f lavfi -i sine=frequency=440:sample_rate=48000 \
  -t 120 -c:v libx264 -preset ultrafast -g 60 -pix_fmt yuv420p -c:a aac -b:a 128k "$work/in.mp4"
measure() {
  /usr/bin/time -f "%M %e" "$@" 2>&1 >/dev/null | tail -1
}
read -r ours_kb ours_s < <(measure target/release/moodshift transcode "$work/in.mp4" "$work/ours.mp4" --preset "$preset" --crf 18)
read -r ff_kb ff_s < <(measure ffmpeg -y -v error -i "$work/in.mp4" -c:v libx264 -preset "$preset" -crf 18 -c:a copy "$work/ffmpeg.mp4")
printf 'preset %s, 3600 frames 1280x720\n' "$preset"
printf 'moodshift transcode: peak RSS %d MB, %.1f s\n' $((ours_kb / 1024)) "$ours_s"
printf 'ffmpeg CLI:          peak RSS %d MB, %.1f s\n' $((ff_kb / 1024)) "$ff_s"
