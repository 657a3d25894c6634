#!/usr/bin/env bash
# A screenshot of RViz showing semloc's graph during a replay, for docs/ros.md.
#
#   scripts/rviz_screenshot.sh REC.mcap MAP.yaml OUT.png [SECONDS]
#
# Starts a roscore of its own on a free loopback port, replay.launch on the
# recording with the map (which must have node positions), then RViz with
# rviz/semloc.rviz in the robot's namespace under Xvfb (xvfb-run, software
# OpenGL), waits SECONDS (default 20) of replay and grabs the virtual screen
# with ImageMagick's `import -window root`. Everything it started is stopped
# on exit. Needs: rviz, xvfb, imagemagick (make setup installs them).
set -eo pipefail
if [ $# -lt 3 ]; then
  sed -n '2,12p' "$0" | sed 's/^# \{0,1\}//'
  exit 2
fi
rec=$(realpath "$1"); map=$(realpath "$2"); out=$(realpath -m "$3"); secs=${4:-20}
for f in "$rec" "$map"; do [ -f "$f" ] || { echo "rviz_screenshot: no such file: $f" >&2; exit 2; }; done
root="$(cd "$(dirname "${BASH_SOURCE[0]}")/.." && pwd)"
# shellcheck disable=SC1091
source "$root/scripts/semloc_env.sh"
set -u
for cmd in rviz xvfb-run import roscore roslaunch; do
  command -v "$cmd" >/dev/null || { echo "rviz_screenshot: $cmd is missing (make setup installs it)" >&2; exit 2; }
done
tmp=$(mktemp -d)
port=$("$root/.venv/bin/python" -c "from semloc.util import free_port; print(free_port())")
export ROS_MASTER_URI="http://127.0.0.1:$port" ROS_IP=127.0.0.1 ROS_LOG_DIR="$tmp/log" ROS_HOME="$tmp/home"
unset ROS_HOSTNAME
pids=()
cleanup() {
  for p in "${pids[@]}"; do kill -INT -- "-$p" 2>/dev/null || true; done
  sleep 2
  for p in "${pids[@]}"; do kill -KILL -- "-$p" 2>/dev/null || true; done
  rm -rf "$tmp"
}
trap cleanup EXIT
setsid roscore -p "$port" >"$tmp/roscore.log" 2>&1 & pids+=($!)
for _ in $(seq 100); do rostopic list >/dev/null 2>&1 && break; sleep 0.2; done
setsid roslaunch semloc replay.launch recording:="$rec" map:="$map" >"$tmp/replay.log" 2>&1 & pids+=($!)
echo "rviz_screenshot: replaying $rec for ${secs} s (logs in $tmp)"
# rviz/semloc.rviz with the top-down view centred on the map and scaled to fit it
"$root/.venv/bin/python" - "$map" "$root/rviz/semloc.rviz" "$tmp/semloc.rviz" <<'PY'
import re, sys
from semloc.core import load_map
pos = load_map(sys.argv[1]).positions()
if pos is None:
    sys.exit(f"rviz_screenshot: {sys.argv[1]} has no node positions (docs/map-format.md)")
lo, hi = pos.min(axis=0) - 1.5, pos.max(axis=0) + 1.5
scale = 0.9 * min(850 / (hi[0] - lo[0]), 700 / (hi[1] - lo[1]))  # pixels per metre in the 3D view
text = open(sys.argv[2]).read()
view = text[text.index("    Current:"):]
new = re.sub(r"\n      Scale: [-\d.e]+", f"\n      Scale: {scale:.3f}", view, count=1)
new = re.sub(r"\n      X: [-\d.e]+", f"\n      X: {(lo[0] + hi[0]) / 2:.3f}", new, count=1)
new = re.sub(r"\n      Y: [-\d.e]+", f"\n      Y: {(lo[1] + hi[1]) / 2:.3f}", new, count=1)
open(sys.argv[3], "w").write(text.replace(view, new))
PY
setsid xvfb-run -a -s "-screen 0 1200x800x24" bash -c "
  LIBGL_ALWAYS_SOFTWARE=1 rviz -d '$tmp/semloc.rviz' __ns:=/mobe >'$tmp/rviz.log' 2>&1 &
  sleep $secs
  import -window root '$out'
  kill %1" & pids+=($!)
wait "${pids[2]}" || true
[ -s "$out" ] || { echo "rviz_screenshot: no screenshot; see $tmp/rviz.log:" >&2; tail -20 "$tmp/rviz.log" >&2; exit 1; }
echo "rviz_screenshot: wrote $out"
