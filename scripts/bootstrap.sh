#!/usr/bin/env bash
# Set up everything on a fresh Debian / Python 3.11 machine: a venv in .venv with ROS 2 Jazzy
# (rclpy and the message packages from PyPI wheels), this package installed non-editable (so
# share/slungload_ros/config and the ament index marker exist), and the test and benchmark
# extras. Safe to run again: it reinstalls the package from the working tree.
set -euo pipefail
cd "$(dirname "$0")/.."
VENV=${VENV:-.venv}
PY=${PYTHON:-python3}
if [ ! -x "$VENV/bin/python" ]; then
  echo "bootstrap: creating $VENV" >&2
  "$PY" -m venv "$VENV"
fi
pipq() { "$VENV/bin/python" -m pip install -q "$@" 2> >(grep -v '^WARNING: Location' >&2); }
pipq --upgrade pip 'setuptools<80' wheel
# The rmw wheel is not pulled in by rclpy, but `import rclpy` fails without it.
pipq ros-jazzy-rclpy ros-jazzy-rmw-fastrtps-cpp \
  ros-jazzy-common-interfaces ros-jazzy-std-srvs
pipq '.[test,bench]'
echo "bootstrap: ready ($("$VENV/bin/python" --version), $VENV/bin/slungload)" >&2
