#!/usr/bin/env bash
# Build the package in a ROS 2 workspace with colcon (from PyPI, inside the venv) and check
# what `ros2 run` needs on a real Jazzy install:
#   - install/slungload_ros/lib/slungload_ros/ holds every node executable;
#   - the ament resource index lists the package;
#   - share/slungload_ros/config holds the YAML files, launch/ and rviz/ their files;
#   - a node started from lib/slungload_ros/ finds its default config through
#     ament_index_python.
set -euo pipefail
cd "$(dirname "$0")/.."
SRC=$PWD
VENV=$(cd "${VENV:-.venv}" && pwd)
PY="$VENV/bin/python"
if ! "$PY" -c 'import colcon_core' 2>/dev/null; then
  echo "check_colcon: installing colcon from PyPI into $VENV" >&2
  "$PY" -m pip install -q colcon-common-extensions ros-jazzy-ament-package 'setuptools<80' \
    2> >(grep -v '^WARNING: Location' >&2)
fi
WS=$(mktemp -d)
trap 'rm -rf "$WS"' EXIT
mkdir -p "$WS/src"
# A copy, not a link: colcon must build from the package files alone.
git ls-files -z | (cd "$SRC" && xargs -0 tar cf -) | (mkdir -p "$WS/src/slungload_ros" && \
  tar xf - -C "$WS/src/slungload_ros")
(cd "$WS" && PATH="$VENV/bin:$PATH" "$VENV/bin/colcon" build \
   --event-handlers console_cohesion- summary+ > "$WS/build.log" 2>&1) || {
  cat "$WS/build.log" >&2; echo "check_colcon: colcon build failed" >&2; exit 1; }
INST="$WS/install/slungload_ros"
fail=0
# The node registry (slungload_ros/core/registry.py, plain data) is what setup.py exports.
nodes=$("$PY" - <<'PYEOF'
import runpy
reg = runpy.run_path('slungload_ros/core/registry.py')['NODES']
print(' '.join(f"{name}={spec['entry'].split(':')[0]}" for name, spec in reg.items()))
PYEOF
)
for pair in $nodes; do
  exe="${pair%%=*}"
  module="${pair#*=}"
  path="${module//.//}.py"
  if [ -f "$path" ]; then
    if [ -x "$INST/lib/slungload_ros/$exe" ]; then
      echo "ok   lib/slungload_ros/$exe"
    else
      echo "FAIL lib/slungload_ros/$exe missing" >&2; fail=1
    fi
  fi
done
[ -x "$INST/lib/slungload_ros/slungload" ] && echo "ok   lib/slungload_ros/slungload" || {
  echo "FAIL lib/slungload_ros/slungload missing" >&2; fail=1; }
if [ -f "$INST/share/ament_index/resource_index/packages/slungload_ros" ]; then
  echo "ok   ament resource index lists slungload_ros"
else
  echo "FAIL ament resource index marker missing" >&2; fail=1
fi
for f in launch/flight.launch.py rviz/slungload.rviz; do
  if [ -f "$INST/share/slungload_ros/$f" ]; then
    echo "ok   share/slungload_ros/$f"
  else
    echo "FAIL share/slungload_ros/$f missing" >&2; fail=1
  fi
done
for y in "$SRC"/config/*.yaml; do
  if [ -f "$INST/share/slungload_ros/config/$(basename "$y")" ]; then
    echo "ok   share/slungload_ros/config/$(basename "$y")"
  else
    echo "FAIL share/slungload_ros/config/$(basename "$y") missing" >&2; fail=1
  fi
done
# What `ros2 run` does: source the workspace, exec lib/<pkg>/<exe>. The venv prefix is added
# for rclpy's own share/ (environment.md). Run from / so the source tree cannot be found.
found=$(cd / && env -u PYTHONPATH bash -c "source '$WS/install/setup.bash' && \
  export AMENT_PREFIX_PATH=\"\$AMENT_PREFIX_PATH:$VENV\" && \
  '$INST/lib/slungload_ros/slungload' paths --json" | "$PY" -c \
  'import json,sys; print(json.load(sys.stdin)["config_dir"])')
if [ "$found" = "$INST/share/slungload_ros/config" ]; then
  echo "ok   lib/slungload_ros/slungload finds its config via ament_index_python: $found"
else
  echo "FAIL config found at '$found', expected $INST/share/slungload_ros/config" >&2; fail=1
fi
if [ -x "$INST/lib/slungload_ros/estimator" ]; then
  # Started with no parameter file, the node takes its defaults from the installed config,
  # found through ament_index_python; it logs where at start-up.
  log=$(cd / && env -u PYTHONPATH timeout 10 bash -c "source '$WS/install/setup.bash' && \
    export AMENT_PREFIX_PATH=\"\$AMENT_PREFIX_PATH:$VENV\" ROS_DOMAIN_ID=97 && \
    '$INST/lib/slungload_ros/estimator'" 2>&1 || true)
  if grep -q "defaults from $INST/share/slungload_ros/config" <<<"$log"; then
    echo "ok   lib/slungload_ros/estimator finds its default config via ament_index_python"
  else
    echo "FAIL estimator node did not report $INST/share/slungload_ros/config:" >&2
    echo "$log" | tail -5 >&2; fail=1
  fi
else
  echo "FAIL lib/slungload_ros/estimator missing" >&2; fail=1
fi
exit $fail
