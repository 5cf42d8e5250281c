#!/usr/bin/env bash
# The run's movie: without ffmpeg on PATH the run says so and leaves the
# frames; with ffmpeg, DIR/movie.mp4 is an H.264 film holding every frame, at
# the frames' size, whose last picture is the last PNG frame.
# Exit 77 (skipped) after the first part when ffmpeg is not installed.
# Usage: movie.sh DRUMSEG SOURCE_DIR WORK_DIR
set -euo pipefail
drumseg=$1 src=$2 work=$3
rm -rf "$work" && mkdir -p "$work"
cfg="$src/configs/triangle_fill70_small50.toml"
args=(--set numerics.cells_across=24 --set run.end_time=1 --set output.frame_interval=0.1)

# Without ffmpeg (an empty PATH for the shell drumseg starts it from).
mkdir -p "$work/empty_path"
PATH="$work/empty_path" OMP_NUM_THREADS=1 "$drumseg" run "$cfg" --out "$work/none" "${args[@]}" \
  > "$work/none.log" 2>&1 || { cat "$work/none.log"; exit 1; }
grep -q "movie: ffmpeg is not installed" "$work/none.log" || { cat "$work/none.log"; exit 1; }
[ ! -e "$work/none/movie.mp4" ]
[ "$(ls "$work/none/frames" | wc -l)" -eq 11 ]

if ! command -v ffmpeg > /dev/null 2>&1 || ! command -v ffprobe > /dev/null 2>&1; then
  echo "ffmpeg is not installed: the encoding part is skipped"
  exit 77
fi
if ! /usr/bin/python3 -c "import numpy, PIL" > /dev/null 2>&1; then
  echo "python3-numpy / python3-pil missing: the encoding part is skipped"
  exit 77
fi
OMP_NUM_THREADS=1 "$drumseg" run "$cfg" --out "$work/mp4" "${args[@]}" > "$work/mp4.log" 2>&1 ||
  { cat "$work/mp4.log"; exit 1; }
grep -q "wrote $work/mp4/movie.mp4 (11 frames at 12 per second)" "$work/mp4.log" ||
  { cat "$work/mp4.log"; exit 1; }
probe=$(ffprobe -v error -select_streams v:0 -count_frames \
  -show_entries stream=codec_name,width,height,nb_read_frames,r_frame_rate -of csv=p=0 \
  "$work/mp4/movie.mp4")
echo "movie: $probe"
size=$(/usr/bin/python3 -c "from PIL import Image; im = Image.open('$work/mp4/frames/frame_00010.png'); print(f'{im.width},{im.height}')")
[ "$probe" = "h264,$size,12/1,11" ] || { echo "expected h264,$size,12/1,11"; exit 1; }
# The film's last picture is the last frame (to the loss of the encoding).
ffmpeg -v error -y -i "$work/mp4/movie.mp4" -vf "select=eq(n\,10)" -frames:v 1 "$work/last.png"
/usr/bin/python3 - "$work/last.png" "$work/mp4/frames/frame_00010.png" "$work/mp4/frames/frame_00000.png" <<'PY'
import sys
import numpy as np
from PIL import Image
film, last, first = (np.asarray(Image.open(p).convert("RGB"), dtype=float) for p in sys.argv[1:])
d_last, d_first = np.abs(film - last).mean(), np.abs(film - first).mean()
print(f"mean |film - last frame| = {d_last:.2f}, |film - first frame| = {d_first:.2f} (of 255)")
sys.exit(0 if d_last < 2 and d_last < 0.5 * d_first else 1)
PY
echo "movie: OK"
