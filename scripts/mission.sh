#!/usr/bin/env bash
# Fly the default mission on a running graph: init, takeoff, automatic, land, kill.
#
#   scripts/mission.sh [--ns NAME] [--timeout SECONDS] [--ready-timeout SECONDS]
#
# Each service call waits for the state (and phase) that should follow before the next one:
#   init -> Idle; takeoff -> Hover, phase hovering; automatic -> Auto, then phase holding (plan
#   done); land -> Idle, phase landed; kill -> Off.
# Uses `ros2 service call` / `ros2 topic echo` when the ros2 CLI exists, else `slungload call` /
# `slungload echo` (one subscriber per latched topic for the whole mission). Exits 1 as soon as
# a call is refused or the mission lands on its own (link loss, geofence, take-off timeout,
# station stall) or goes Off on its own (a disarm, a pilot or failsafe taking the vehicle out of
# offboard control), and then prints the mission's reason (its last_landing_reason or
# last_off_reason on /diagnostics). An init refused because the mission has not yet heard from a
# link at all ("never received": DDS discovery on a loaded station takes seconds after
# start_graph.sh) is asked again every second for --ready-timeout (60 s), as `slungload fly`
# does; a link that was up and went quiet fails at once. An automatic refused because the load
# is still being identified ("has not converged": Auto waits for estimator/load) is asked again
# every second for --timeout, as `slungload fly` waits for it.
set -euo pipefail

NS=''
TIMEOUT=120
READY_TIMEOUT=60
while [ $# -gt 0 ]; do
  case "$1" in
    --ns) NS="/${2#/}"; shift 2 ;;
    --timeout) TIMEOUT="${2:?--timeout needs seconds}"; shift 2 ;;
    --ready-timeout) READY_TIMEOUT="${2:?--ready-timeout needs seconds}"; shift 2 ;;
    -h|--help) sed -n '2,17p' "$0" | sed 's/^# \{0,1\}//'; exit 0 ;;
    *) echo "mission.sh: unknown argument $1" >&2; exit 2 ;;
  esac
done

WORK="$(mktemp -d "${TMPDIR:-/tmp}/mission_sh.XXXXXX")"
WATCHERS=()
cleanup() {
  for pid in ${WATCHERS[@]+"${WATCHERS[@]}"}; do kill "$pid" 2> /dev/null || true; done
  wait 2> /dev/null || true
  rm -rf "$WORK"
}
trap cleanup EXIT

# One long-running echo per latched topic; latest() reads the newest value from its output,
# so polling costs nothing (a CLI start per poll takes seconds on a loaded machine).
if command -v ros2 > /dev/null 2>&1; then
  call() { ros2 service call "$NS/mission/$1" std_srvs/srv/Trigger '{}'; }
  watch() {
    PYTHONUNBUFFERED=1 ros2 topic echo --qos-reliability reliable --qos-durability transient_local \
      "$NS/mission/$1" std_msgs/msg/String > "$WORK/$1" 2> /dev/null &
    WATCHERS+=($!)
  }
elif command -v slungload > /dev/null 2>&1; then
  call() { slungload call "$NS/mission/$1" --timeout 10; }
  watch() {
    PYTHONUNBUFFERED=1 slungload echo "$NS/mission/$1" --qos latched --count 0 > "$WORK/$1" 2> /dev/null &
    WATCHERS+=($!)
  }
else
  echo "mission.sh: neither the ros2 CLI nor slungload is on PATH" >&2
  exit 2
fi
latest() { sed -n 's/^data: *//p' "$WORK/$1" 2> /dev/null | tail -n 1 | tr -d "'\""; }
# A value of the mission's /diagnostics status "<ns>/mission: state" (published every
# diagnostics.period_s, 1 s): last_landing_reason (why it landed on its own) or last_off_reason
# (why it went Off on its own: a disarm, or the vehicle leaving offboard control).
# A new participant may take seconds to discover the mission on a loaded station (one echo
# of 3 s saw no mission status in CI), so up to three echoes are tried, stopping at the first
# that holds the key; an empty answer still says "see the mission log".
state_value() {
  local key="$1" out reason attempt
  for attempt in 1 2 3; do
    if command -v ros2 > /dev/null 2>&1; then
      out="$(timeout 4 ros2 topic echo --full-length /diagnostics diagnostic_msgs/msg/DiagnosticArray 2> /dev/null || true)"
    else
      out="$(slungload echo /diagnostics --duration 4 --truncate-length 0 2> /dev/null || true)"
    fi
    reason="$(printf '%s\n' "$out" | awk -v want="$NS/mission: state" -v key="$key" '
      /^ *(- )?name:/ { v = $0; sub(/^ *(- )?name: */, "", v); gsub(/^['"'"'"]|['"'"'"]$/, "", v); cur = v }
      cur == want && $0 ~ ("key: *" key) { grab = 1; next }
      grab && /value:/ { v = $0; sub(/^ *value: */, "", v); gsub(/^['"'"'"]|['"'"'"]$/, "", v); reason = v; grab = 0 }
      END { if (reason != "") print reason }')"
    if [ -n "$reason" ]; then
      printf '%s\n' "$reason"; return 0
    fi
  done
}
watch state
watch phase

wait_for() {  # wait_for STATE [PHASE]: until mission/state is STATE (and mission/phase PHASE)
  local want="$1" want_phase="${2:-}" why=""
  local deadline=$((SECONDS + TIMEOUT)) start=$SECONDS state='' phase='' seen=0
  while [ $SECONDS -lt $deadline ]; do
    state="$(latest state || true)"
    phase="$(latest phase || true)"
    if [ "$state" = "$want" ]; then
      seen=1
      if [ -z "$want_phase" ]; then
        echo "  mission/state: $state"; return 0
      fi
      if [ "$phase" = "$want_phase" ]; then
        echo "  mission/state: $state, mission/phase: $phase"; return 0
      fi
    fi
    # Landing while waiting for anything but the landing (or Off): the mission gave up on its
    # own, possibly before this loop ever saw the state the call led to.
    if [ "$want" != Off ] && [ "$want_phase" != landed ]; then
      case "$phase" in
        landing|landed)
          why="$(state_value last_landing_reason)"
          echo "mission.sh: the mission is $phase on its own: ${why:-no reason on /diagnostics; see the mission log}" >&2
          return 1 ;;
      esac
    fi
    if [ "$seen" = 1 ] && [ -n "$state" ] && [ "$state" != "$want" ]; then
      why=''
      [ "$state" = Off ] && why="$(state_value last_off_reason)"
      echo "mission.sh: mission/state left $want on its own: now $state${why:+: $why}" >&2
      return 1
    fi
    # Off while waiting for a flight state, longer than the latched echo takes to catch up
    # with the call: the mission went Off on its own, maybe before this loop saw $want.
    if [ "$want" != Off ] && [ "$state" = Off ] && [ $((SECONDS - start)) -ge 3 ]; then
      why="$(state_value last_off_reason)"
      echo "mission.sh: mission/state is Off on its own, expected $want${why:+: $why}" >&2
      return 1
    fi
    sleep 0.5
  done
  echo "mission.sh: mission/state '$state', phase '$phase' after ${TIMEOUT} s; expected $want $want_phase" >&2
  return 1
}

explain_landing() {  # a refusal while the mission lands on its own: say why it lands
  local phase why
  phase="$(latest phase || true)"
  case "$phase" in
    landing|landed)
      why="$(state_value last_landing_reason)"
      echo "mission.sh: the mission is $phase on its own: ${why:-no reason on /diagnostics; see the mission log}" >&2 ;;
  esac
}

step() {  # step EVENT: call mission/EVENT and fail on success=false
  echo "mission/$1"
  local out rc ready_by=$((SECONDS + ${READY_TIMEOUT%.*})) start=$SECONDS
  while true; do
    rc=0
    out="$(call "$1" 2>&1)" || rc=$?
    if [ "$1" = init ] && [ $SECONDS -lt $ready_by ] && printf '%s' "$out" | grep -q 'never received'; then
      echo "  not ready yet ($(printf '%s\n' "$out" | grep -o '[a-z ]*: never received ([^)]*)' | tail -n 1 | sed 's/^ *//')); asking again"
      sleep 1
      continue
    fi
    # Auto waits for the load's identification (estimator/load), which may need a few more
    # seconds of hover than the take-off: ask again until it converges or TIMEOUT passes.
    if [ "$1" = automatic ] && [ $SECONDS -lt $((start + TIMEOUT)) ] && printf '%s' "$out" | grep -q 'has not converged'; then
      echo "  the load is being identified ($(printf '%s\n' "$out" | grep -o 'cable [^)]*' | tail -n 1)); asking again"
      sleep 1
      continue
    fi
    break
  done
  if [ $rc -ne 0 ]; then
    echo "$out" >&2
    echo "mission.sh: mission/$1 call failed" >&2
    explain_landing
    exit 1
  fi
  if echo "$out" | grep -Eiq 'success[=:]? *(false|False)'; then
    echo "$out" >&2
    echo "mission.sh: mission/$1 refused" >&2
    explain_landing
    exit 1
  fi
}

wait_for Off    # the graph is up and the mission has not started
step init;      wait_for Idle
step takeoff;   wait_for Hover hovering
step automatic; wait_for Auto holding
step land;      wait_for Idle landed
step kill;      wait_for Off
echo "mission complete"
