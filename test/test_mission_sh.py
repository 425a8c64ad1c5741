"""scripts/mission.sh against a scripted stand-in for `slungload` (no graph, no DDS).

The stand-in plays the mission: `call` moves a state file the way the mission's events do,
`echo` prints each new value of it as `slungload echo` prints a latched topic. That checks
the script's own logic (what it retries, when it gives up), which the graph test exercises
only when the machine happens to be slow.
"""

import os
import subprocess

ROOT = os.path.dirname(os.path.dirname(os.path.abspath(__file__)))

FAKE = r'''#!/usr/bin/env bash
d="$FAKE_DIR"
case "$1" in
  call)
    ev="${2##*/}"
    n=$(cat "$d/n_$ev" 2> /dev/null || echo 0)
    echo $((n + 1)) > "$d/n_$ev"
    if [ "$ev" = init ] && [ "$n" -lt "$INIT_REFUSALS" ]; then
      echo "slungload call: /mission/init refused: init refused: $INIT_REASON"
      exit 1
    fi
    case "$ev" in
      init) s=Idle; p=idle ;; takeoff) s=Hover; p=hovering ;; automatic) s=Auto; p=holding ;;
      land) s=Idle; p=landed ;; kill) s=Off; p=off ;;
    esac
    echo "$p" > "$d/phase"; echo "$s" > "$d/state"
    echo "response: success=True message='ok'"
    ;;
  echo)
    topic="${2##*/}"; last=''
    while true; do
      v=$(cat "$d/$topic" 2> /dev/null || true)
      if [ -n "$v" ] && [ "$v" != "$last" ]; then echo "data: $v"; echo '---'; last="$v"; fi
      sleep 0.05
    done
    ;;
  *) exit 0 ;;
esac
'''


def _mission_sh(tmp_path, refusals, reason, *args):
    bin_dir = tmp_path / 'bin'
    bin_dir.mkdir()
    fake = bin_dir / 'slungload'
    fake.write_text(FAKE)
    fake.chmod(0o755)
    state = tmp_path / 'state'
    state.mkdir()
    (state / 'state').write_text('Off\n')
    (state / 'phase').write_text('off\n')
    # No ros2 on this PATH: the script takes the slungload path, i.e. the stand-in.
    env = dict(os.environ, PATH=f'{bin_dir}:/usr/bin:/bin', FAKE_DIR=str(state),
               INIT_REFUSALS=str(refusals), INIT_REASON=reason)
    proc = subprocess.run(['bash', os.path.join(ROOT, 'scripts', 'mission.sh'), '--timeout',
                           '20', *args], capture_output=True, text=True, timeout=60, env=env,
                          start_new_session=True)
    inits = int((state / 'n_init').read_text()) if (state / 'n_init').exists() else 0
    return proc, inits


def test_an_init_before_the_links_are_heard_is_asked_again(tmp_path):
    proc, inits = _mission_sh(tmp_path, 2, 'attitude telemetry: never received (timeout '
                              '1.00 s)')
    assert proc.returncode == 0, proc.stdout + proc.stderr
    assert inits == 3
    assert proc.stdout.count('not ready yet (attitude telemetry: never received (timeout '
                             '1.00 s)); asking again') == 2
    assert 'mission complete' in proc.stdout


def test_a_link_that_went_quiet_fails_at_once(tmp_path):
    proc, inits = _mission_sh(tmp_path, 5, 'attitude telemetry: none for 0.62 s (timeout '
                              '0.50 s)')
    assert proc.returncode == 1
    assert inits == 1
    assert 'mission.sh: mission/init call failed' in proc.stderr
    assert 'none for 0.62 s' in proc.stderr


def test_the_ready_wait_ends(tmp_path):
    proc, inits = _mission_sh(tmp_path, 100, 'mocap: never received (timeout 0.50 s)',
                              '--ready-timeout', '2')
    assert proc.returncode == 1
    assert 2 <= inits <= 4
    assert 'mission.sh: mission/init call failed' in proc.stderr
