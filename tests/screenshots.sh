#!/usr/bin/env bash
# Starts the editor in a real window under Xvfb on a copy of the tracked carphone example project
# with two segments and saves screenshots into docs/screenshots/ (look at them by eye):
#   viewer.png   — split-screen wipe of a transformed frame, output mesh drawn
#   timeline.png — the timeline with two segments, the second selected in the inspector
#   curves.png   — the curves panel, tracked vs transformed smile and jaw
# then measures the window's frame rate while it tracks a 1280×720 clip (printed), and drives the
# real window with xdotool: a mouse drag on the segment lane makes a segment, Ctrl+S saves it.
# Needs: xvfb and xdotool (apt-get install xvfb xdotool) and Mesa's OpenGL (libgl1-mesa-dri,
# libegl1).
set -euo pipefail
cd "$(dirname "$0")/.."
out=${1:-docs/screenshots}
mkdir -p "$out"
cargo build --release -p moodshift -p moodshift-gui
work=$(mktemp -d)
trap 'rm -rf "$work"' EXIT
cp projects/carphone.ron "$work/carphone.ron"
# The example project points at ../samples; point the copy at the sample itself.
sed -i "s|path: \"../samples/carphone_pristine.mp4\"|path: \"$PWD/samples/carphone_pristine.mp4\"|" "$work/carphone.ron"
bin=target/release
$bin/moodshift segment add "$work/carphone.ron" --start 8 --end 58 --to happy --from neutral --ease-in 6 --ease-out 6
$bin/moodshift segment add "$work/carphone.ron" --start 70 --end 115 --to surprised --intensity 0.8 --ease-in 8
shot() {
  local name=$1
  shift
  XDG_CONFIG_HOME="$work/config" xvfb-run -a -s "-screen 0 1400x900x24" \
    $bin/moodshift-gui "$work/carphone.ron" --size 1280x800 --screenshot "$out/$name" "$@"
}
shot viewer.png --frame 40 --view split --wipe 0.47 --mesh
shot timeline.png --frame 90 --view result --select 2 --landmarks
shot curves.png --frame 30 --view result --curves mouthSmileLeft,mouthSmileRight,jawOpen,mouthStretchLeft
# Responsiveness: the UI's frame rate while tracking runs in the background, on a 720p clip.
ffmpeg -v error -y -i samples/carphone_pristine.mp4 -vf "scale=-2:720,pad=1280:720:-1:0" \
  -c:v libx264 -preset veryfast -c:a copy "$work/carphone720.mp4"
XDG_CONFIG_HOME="$work/config" xvfb-run -a -s "-screen 0 1400x900x24" \
  $bin/moodshift-gui "$work/carphone720.mp4" --size 1280x800 --measure-tracking

# Real input: drag on the (empty) segment lane of a fresh copy, Ctrl+S, and read the file.
cp projects/carphone.ron "$work/real.ron"
sed -i "s|path: \"../samples/carphone_pristine.mp4\"|path: \"$PWD/samples/carphone_pristine.mp4\"|" "$work/real.ron"
display=:$((90 + RANDOM % 100))
Xvfb "$display" -screen 0 1400x900x24 &
xvfb=$!
sleep 1
DISPLAY=$display XDG_CONFIG_HOME="$work/config" $bin/moodshift-gui "$work/real.ron" --size 1280x800 &
app=$!
sleep 5
export DISPLAY=$display
window=$(xdotool search --name moodshift | head -1)
xdotool windowfocus --sync "$window"
# The segment lane of a 1280×800 window is at y = 749 (see timeline.png); drag x 300 → 600.
xdotool mousemove 300 749 sleep 0.2 mousedown 1 sleep 0.1
for x in 350 400 450 500 550 600; do xdotool mousemove $x 749 sleep 0.05; done
xdotool mouseup 1 sleep 0.5 key ctrl+s sleep 1
kill "$app" "$xvfb"
if grep -q 'expression: "happy"' "$work/real.ron"; then
  echo "real window: a mouse drag made a segment and Ctrl+S saved it:"
  grep -A1 'segments: \[' "$work/real.ron"
else
  echo "real window: the dragged segment was not saved" >&2
  exit 1
fi
