#!/usr/bin/env bash
# Peak resident memory of tracking and exporting a 1-minute and a 10-minute 1280x720 clip of a
# talking face (the bundled demo clip scaled to 720x720, padded to 720p and looped; its audio
# copied), each step
# a separate process: the export's memory must not grow with the clip's length (issue 20: the
# 10-minute export within 10 % of the 1-minute one). About 25 minutes on two cores.
# Usage: benches/export_memory.sh [minutes...]   (default: 1 10; needs /usr/bin/time)
set -euo pipefail
cd "$(dirname "$0")/.."
minutes=("$@")
[ $# -eq 0 ] && minutes=(1 10)
work=$(mktemp -d)
trap 'rm -rf "$work"' EXIT
cargo build --release --quiet
bin=target/release/moodshift
measure() {
  /usr/bin/time -f "%M %e" "$@" 2>&1 >/dev/null | tail -1
}
printf '%8s %8s %14s %10s %15s %11s\n' minutes frames "track RSS MB" "track s" "export RSS MB" "export s"
for m in "${minutes[@]}"; do
  clip="$work/talk_${m}min.mp4"
  ffmpeg -y -v error -stream_loop -1 -i samples/astronaut_motion.mp4 -t $((m * 60)) \
    -vf "scale=720:720,pad=1280:720:(ow-iw)/2:0" -c:v libx264 -preset ultrafast -crf 20 -pix_fmt yuv420p \
    -c:a copy "$clip"
  project="$work/talk_${m}min.ron"
  "$bin" new "$clip" -o "$project" >/dev/null
  read -r track_kb track_s < <(measure "$bin" track "$project")
  frames=$("$bin" probe "$clip" | awk '/frames:/ {print $2; exit}')
  "$bin" segment add "$project" --start 0 --end "$frames" --to happy --from neutral >/dev/null
  read -r export_kb export_s < <(measure "$bin" export "$project" -o "$work/out_${m}min.mp4" --no-check)
  if [ ! -s "$work/out_${m}min.mp4" ]; then
    echo "the ${m}-minute export failed:" >&2
    "$bin" export "$project" -o "$work/out_${m}min.mp4" --no-check >&2 || true
    exit 1
  fi
  printf '%8s %8s %14d %10.1f %15d %11.1f\n' "$m" "$frames" $((track_kb / 1024)) "$track_s" $((export_kb / 1024)) "$export_s"
done
