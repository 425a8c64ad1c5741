#!/usr/bin/env bash
# Fly the default mission on a running graph: init, takeoff, automatic, land, kill.
#
#   scripts/mission.sh [--ns NAME] [--timeout SECONDS]
#
# Each service call waits for the state (and phase) that should follow before the next one:
#   init -> Idle; takeoff -> Hover, phase hovering; automatic -> Auto, then phase holding (plan
#   done); land -> Idle, phase landed; kill -> Off.
# Uses `ros2 service call` / `ros2 topic echo --once` when the ros2 CLI exists, else
# `slungload call` / `slungload echo --once`.
set -euo pipefail

NS=''
TIMEOUT=120
while [ $# -gt 0 ]; do
  case "$1" in
    --ns) NS="/${2#/}"; shift 2 ;;
    --timeout) TIMEOUT="${2:?--timeout needs seconds}"; shift 2 ;;
    -h|--help) sed -n '2,10p' "$0" | sed 's/^# \{0,1\}//'; exit 0 ;;
    *) echo "mission.sh: unknown argument $1" >&2; exit 2 ;;
  esac
done

if command -v ros2 > /dev/null 2>&1; then
  call() { ros2 service call "$NS/mission/$1" std_srvs/srv/Trigger '{}'; }
  # mission/state and mission/phase are latched (reliable, transient local).
  latest() {
    ros2 topic echo --once --qos-reliability reliable --qos-durability transient_local \
      "$NS/mission/$1" std_msgs/msg/String 2> /dev/null | sed -n 's/^data: *//p' | head -n 1 \
      | tr -d "'\""
  }
elif command -v slungload > /dev/null 2>&1; then
  call() { slungload call "$NS/mission/$1"; }
  latest() {
    slungload echo "$NS/mission/$1" --once 2> /dev/null | sed -n 's/^data: *//p' | head -n 1 \
      | tr -d "'\""
  }
else
  echo "mission.sh: neither the ros2 CLI nor slungload is on PATH" >&2
  exit 2
fi

wait_for() {  # wait_for TOPIC VALUE...: until mission/TOPIC shows one of the values
  local topic="$1"; shift
  local deadline=$((SECONDS + TIMEOUT)) value=''
  while [ $SECONDS -lt $deadline ]; do
    value="$(latest "$topic" || true)"
    for want in "$@"; do
      [ "$value" = "$want" ] && { echo "  mission/$topic: $value"; return 0; }
    done
    sleep 0.5
  done
  echo "mission.sh: mission/$topic is '$value' after ${TIMEOUT} s, expected $*" >&2
  return 1
}

step() {  # step EVENT: call mission/EVENT and fail on success=false
  echo "mission/$1"
  local out
  if ! out="$(call "$1" 2>&1)"; then
    echo "$out" >&2
    echo "mission.sh: mission/$1 call failed" >&2
    exit 1
  fi
  if echo "$out" | grep -Eiq 'success[=:]? *(false|False)'; then
    echo "$out" >&2
    echo "mission.sh: mission/$1 refused" >&2
    exit 1
  fi
}

wait_for state Off Idle
step init;      wait_for state Idle
step takeoff;   wait_for state Hover; wait_for phase hovering
step automatic; wait_for state Auto;  wait_for phase holding
step land;      wait_for state Idle;  wait_for phase landed
step kill;      wait_for state Off
echo "mission complete"
