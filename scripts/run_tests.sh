#!/usr/bin/env bash
# Run the project's checks in the venv made by scripts/bootstrap.sh: flake8 the way
# ament_flake8 does it (99 columns), then the three pytest tiers, then the colcon workspace
# build check when colcon is available (scripts/check_colcon.sh).
set -uo pipefail
cd "$(dirname "$0")/.."
VENV=$(cd "${VENV:-.venv}" && pwd)
export PATH="$VENV/bin:$PATH"
export AMENT_PREFIX_PATH="$VENV${AMENT_PREFIX_PATH:+:$AMENT_PREFIX_PATH}"
status=0
echo "== flake8" >&2
python -m flake8 slungload_ros test setup.py || status=1
echo "== pytest" >&2
python -m pytest -q -p no:cacheprovider "$@" test
rc=$?
if [ $rc -eq 5 ]; then
  echo "run_tests: pytest collected no tests" >&2
  rc=1
fi
[ $rc -eq 0 ] || status=$rc
if [ -x scripts/check_colcon.sh ]; then
  echo "== colcon workspace build" >&2
  bash scripts/check_colcon.sh || status=1
fi
exit $status
