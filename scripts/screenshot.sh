#!/usr/bin/env bash
# Make docs/viewer.png, the README's screenshot of the viewer, on a machine without a screen:
# Xvfb provides a display, Mesa's llvmpipe renders Vulkan in software, and the Rerun viewer's own
# --screenshot-to writes the picture and quits.
# Needs Debian's xvfb and mesa-vulkan-drivers and xdotool (apt-get install xvfb mesa-vulkan-drivers xdotool).
set -euo pipefail
cd "$(dirname "$0")/.."
python=${PYTHON:-.venv/bin/python}
tmp=$(mktemp -d)
trap 'rm -rf "$tmp"; kill "${xvfb_pid:-0}" 2>/dev/null || true' EXIT
"$python" -m qcsim.cli run --method A,B,C,D --road sine --out "$tmp/runs" --rrd "$tmp/abc.rrd"
Xvfb :97 -screen 0 1920x1080x24 >/dev/null 2>&1 &
xvfb_pid=$!
sleep 2
DISPLAY=:97 xdotool mousemove 1919 1079 2>/dev/null || true  # the pointer off the window: no hover tooltip
DISPLAY=:97 "$python" -m rerun "$tmp/abc.rrd" --window-size 1600x900 --renderer vulkan \
  --screenshot-to "$tmp/shot.png" >/dev/null 2>&1
"$python" - "$tmp/shot.png" docs/viewer.png <<'PY'
import sys
from PIL import Image
image = Image.open(sys.argv[1])
image.thumbnail((1600, 900))
image.save(sys.argv[2], optimize=True)
PY
echo "wrote docs/viewer.png"
