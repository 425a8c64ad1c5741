#!/usr/bin/env bash
# Stop a graph started by scripts/start_graph.sh (msg_docs/bridges.md).
#
#   scripts/stop_graph.sh [--log-dir DIR | --pid-file FILE] [--ns NAME]
#
# Every process group in the pid file gets SIGINT (rclpy shuts down cleanly), then SIGTERM after
# 8 s, then SIGKILL after 3 more seconds. Exits 0 once no process of any group is left.
set -euo pipefail

NS=''
LOG_DIR=''
PID_FILE=''
while [ $# -gt 0 ]; do
  case "$1" in
    --ns) NS="${2:?--ns needs a name}"; shift 2 ;;
    --log-dir) LOG_DIR="${2:?--log-dir needs a directory}"; shift 2 ;;
    --pid-file) PID_FILE="${2:?--pid-file needs a file}"; shift 2 ;;
    -h|--help) sed -n '2,7p' "$0" | sed 's/^# \{0,1\}//'; exit 0 ;;
    *) echo "stop_graph.sh: unknown argument $1" >&2; exit 2 ;;
  esac
done
LOG_DIR="${LOG_DIR:-${TMPDIR:-/tmp}/slungload_graph${NS:+_$NS}}"
PID_FILE="${PID_FILE:-$LOG_DIR/graph.pids}"
if [ ! -f "$PID_FILE" ]; then
  echo "stop_graph.sh: no pid file $PID_FILE" >&2
  exit 1
fi
GROUPS_=()
while read -r name pid pgid; do
  [ -n "${pgid:-}" ] && GROUPS_+=("$pgid")
done < "$PID_FILE"

alive() {
  local left=()
  for g in "${GROUPS_[@]}"; do
    kill -0 -- "-$g" 2> /dev/null && left+=("$g")
  done
  echo "${left[@]+"${left[@]}"}"
}

for step in INT:8 TERM:3 KILL:3; do
  sig="${step%%:*}"
  grace="${step##*:}"
  left="$(alive)"
  [ -z "$left" ] && break
  for g in $left; do
    kill "-$sig" -- "-$g" 2> /dev/null || true
  done
  for _ in $(seq $((grace * 10))); do
    [ -z "$(alive)" ] && break
    sleep 0.1
  done
done
left="$(alive)"
if [ -n "$left" ]; then
  echo "stop_graph.sh: process groups still alive: $left" >&2
  exit 1
fi
: > "$PID_FILE"
echo "graph stopped"
