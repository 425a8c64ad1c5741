#!/usr/bin/env bash
# Start the simulator and every node of one vehicle as separate processes (msg_docs/bridges.md).
#
#   scripts/start_graph.sh [--ns NAME] [--controller KIND] [--log-dir DIR]
#                          [--port-offset N] [--no-sim] [--compose]
#                          [--set KEY=VALUE]... [--sim-set KEY=VALUE]...
#
# Each node runs in its own session/process group (setsid), so scripts/stop_graph.sh can stop
# it together with any child. Nodes start with `ros2 run slungload_ros <node>` when the ros2 CLI
# knows the package, else with the installed console scripts (<prefix>/lib/slungload_ros/<node>),
# else (a source checkout) with this Python importing the node module. Parameter files are
# generated into DIR/params from the installed share/slungload_ros/config (one file per node,
# under `/**`, so they apply in any namespace). PIDs go to DIR/graph.pids ("name pid pgid").
# The nodes, their start order and the controller kinds (lqi, mpc_i, mpc_du) come from the
# package (slungload_ros/core/registry.py, through `python -m slungload_ros.tools.graph`).
# --compose starts the `chain` executable in place of mocap_bridge, drone_bridge, estimator and
# controller: the same four nodes in one process (one fault domain; docs/design.md).
set -euo pipefail

NS=''
CONTROLLER=''
LOG_DIR=''
PORT_OFFSET=0
WITH_SIM=1
COMPOSE=()
SETS=()
SIM_SETS=()
usage() { sed -n '2,17p' "$0" | sed 's/^# \{0,1\}//'; }
while [ $# -gt 0 ]; do
  case "$1" in
    --ns) NS="${2:?--ns needs a name}"; shift 2 ;;
    --controller) CONTROLLER="${2:?--controller needs a controller kind}"; shift 2 ;;
    --log-dir) LOG_DIR="${2:?--log-dir needs a directory}"; shift 2 ;;
    --port-offset) PORT_OFFSET="${2:?--port-offset needs a number}"; shift 2 ;;
    --no-sim) WITH_SIM=0; shift ;;
    --compose) COMPOSE=(--compose); shift ;;
    --set) SETS+=(--set "${2:?--set needs KEY=VALUE}"); shift 2 ;;
    --sim-set) SIM_SETS+=(--sim-set "${2:?--sim-set needs KEY=VALUE}"); shift 2 ;;
    -h|--help) usage; exit 0 ;;
    *) echo "start_graph.sh: unknown argument $1" >&2; usage >&2; exit 2 ;;
  esac
done

# Every node of the graph runs on this machine (the wire links to Motive and the vehicle are
# UDP, not DDS), so DDS discovery stays on the loopback unless the caller opens it, e.g. for
# RViz on another computer (msg_docs/topics.md, "DDS on a lab network").
export ROS_AUTOMATIC_DISCOVERY_RANGE="${ROS_AUTOMATIC_DISCOVERY_RANGE:-LOCALHOST}"

HERE="$(cd "$(dirname "$0")" && pwd)"
PYTHON="${PYTHON:-$(command -v python3 || command -v python)}"
# A source checkout (scripts/ next to slungload_ros/) imports the package from the tree.
if [ -d "$HERE/../slungload_ros" ]; then
  export PYTHONPATH="$(cd "$HERE/.." && pwd)${PYTHONPATH:+:$PYTHONPATH}"
fi
if [ -n "$CONTROLLER" ]; then
  KINDS="$("$PYTHON" -m slungload_ros.tools.graph controllers)"
  if ! grep -qxF -- "$CONTROLLER" <<< "$KINDS"; then
    echo "start_graph.sh: --controller must be one of: $(echo $KINDS)" >&2
    exit 2
  fi
  SETS+=(--set "controller.type=$CONTROLLER")
fi
CONFIG_DIR="$("$PYTHON" -c 'from slungload_ros.core.params import default_config_dir; print(default_config_dir())')"
PREFIX="$(cd "$CONFIG_DIR/../../.." && pwd)"
LOG_DIR="${LOG_DIR:-${TMPDIR:-/tmp}/slungload_graph${NS:+_$NS}}"
mkdir -p "$LOG_DIR"
PID_FILE="$LOG_DIR/graph.pids"
if [ -s "$PID_FILE" ]; then
  while read -r _ _ pgid; do
    if kill -0 -- "-$pgid" 2>/dev/null; then
      echo "start_graph.sh: a graph from $PID_FILE is still running; run scripts/stop_graph.sh --log-dir $LOG_DIR first" >&2
      exit 1
    fi
  done < "$PID_FILE"
fi
: > "$PID_FILE"

"$PYTHON" -m slungload_ros.tools.graph write-params "$LOG_DIR/params" --config-dir "$CONFIG_DIR" \
  --port-offset "$PORT_OFFSET" ${COMPOSE[@]+"${COMPOSE[@]}"} ${SETS[@]+"${SETS[@]}"} \
  ${SIM_SETS[@]+"${SIM_SETS[@]}"} > /dev/null

declare -A MODULE=()
NODES=()
NO_SIM=()
[ "$WITH_SIM" = 1 ] || NO_SIM=(--no-sim)
while read -r name module; do
  NODES+=("$name")
  MODULE[$name]=$module
done < <("$PYTHON" -m slungload_ros.tools.graph nodes ${NO_SIM[@]+"${NO_SIM[@]}"} \
  ${COMPOSE[@]+"${COMPOSE[@]}"})
[ "${#NODES[@]}" -gt 0 ] || { echo "start_graph.sh: the package lists no nodes" >&2; exit 1; }

if command -v ros2 > /dev/null 2>&1 && ros2 pkg prefix slungload_ros > /dev/null 2>&1; then
  LAUNCH=ros2
elif [ -x "$PREFIX/lib/slungload_ros/mocap_bridge" ]; then
  LAUNCH=scripts
else
  LAUNCH=python
fi

ROS_ARGS_NS=()
[ -n "$NS" ] && ROS_ARGS_NS=(-r "__ns:=/${NS#/}")
for node in "${NODES[@]}"; do
  params="$LOG_DIR/params/$node.yaml"
  case "$LAUNCH" in
    ros2) cmd=(ros2 run slungload_ros "$node") ;;
    scripts) cmd=("$PREFIX/lib/slungload_ros/$node") ;;
    python) cmd=("$PYTHON" -c "import sys; from ${MODULE[$node]} import main; sys.exit(main())") ;;
  esac
  cmd+=(--ros-args --params-file "$params" ${ROS_ARGS_NS[@]+"${ROS_ARGS_NS[@]}"})
  echo "\$ ${cmd[*]}" > "$LOG_DIR/$node.log"
  # setsid: a new session, so the node leads its own process group (pgid = pid).
  PYTHONUNBUFFERED=1 RCUTILS_COLORIZED_OUTPUT=0 setsid "${cmd[@]}" >> "$LOG_DIR/$node.log" 2>&1 < /dev/null &
  pid=$!
  echo "$node $pid $pid" >> "$PID_FILE"
  echo "started $node (pid $pid, log $LOG_DIR/$node.log)"
done
echo "graph${NS:+ /$NS} started ($LAUNCH); PIDs in $PID_FILE; stop with: $HERE/stop_graph.sh --log-dir $LOG_DIR"
echo "DDS discovery: ROS_AUTOMATIC_DISCOVERY_RANGE=$ROS_AUTOMATIC_DISCOVERY_RANGE (clients on this machine find the graph either way)"
