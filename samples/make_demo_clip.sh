#!/usr/bin/env bash
# Rebuilds samples/astronaut_motion.mp4 from samples/astronaut.png with the ffmpeg CLI:
# 4 s at 30 fps, 480x480, gentle head motion (a slow sway, tilt and drift of the photo),
# and a synthetic speech track (FFmpeg's flite voice "slt"), H.264 + AAC.
# Reproducible with the same FFmpeg build (Debian 12: 7:5.1.x); single-threaded and bitexact.
set -euo pipefail
cd "$(dirname "$0")"
ffmpeg -y -v error \
  -loop 1 -framerate 30 -i astronaut.png \
  -f lavfi -i "flite=text='Hello. I am testing a new way to edit facial expressions in video.':voice=slt" \
  -filter_complex "\
[0:v]scale=600:600:flags=bicubic,\
rotate=a='0.035*sin(2*PI*t/2.7)':c=black:ow=600:oh=600,\
crop=480:480:x='60+22*sin(2*PI*t/3.3)':y='40+12*sin(2*PI*t/2.1)',\
format=yuv420p[v];\
[1:a]aresample=48000,apad[a]" \
  -map "[v]" -map "[a]" -t 4 \
  -c:v libx264 -preset medium -crf 20 -g 30 -threads 1 -pix_fmt yuv420p \
  -c:a aac -b:a 96k -ac 1 \
  -map_metadata -1 -fflags +bitexact -flags:v +bitexact -flags:a +bitexact \
  -movflags +faststart \
  astronaut_motion.mp4
sha256sum astronaut_motion.mp4
