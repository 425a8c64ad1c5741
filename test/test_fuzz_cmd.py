"""`slungload fuzz` as a subprocess: exit 0, every datagram accounted for, all parsers covered."""

import json
import os
import subprocess
import sys

REPO = os.path.dirname(os.path.dirname(os.path.abspath(__file__)))


def test_fuzz_2000_accounts_for_every_datagram():
    proc = subprocess.run([sys.executable, '-m', 'slungload_ros.tools.cli', 'fuzz', '--count',
                           '2000', '--json'], cwd=REPO, capture_output=True, text=True,
                          timeout=300)
    assert proc.returncode == 0, proc.stderr[-3000:]
    out = json.loads(proc.stdout)
    assert out['ok'] and out['count'] == 2000
    parsers = out['parsers']
    assert set(parsers) == {'natnet_client', 'mavlink_endpoint', 'mavlink_vehicle'}
    assert sum(r['sent'] for r in parsers.values()) == 2000
    for name, r in parsers.items():
        assert r['problems'] == [], name
        assert r['accounted_ok'] and r['accounted'] == r['sent'] > 600, name
        assert r['thread_alive'] and r['handler_errors'] == 0, name
        assert r['valid_sent'] > 50, name
        assert r['datagrams_per_s'] > 0, name
    natnet = parsers['natnet_client']
    assert natnet['valid_delivered'] == natnet['valid_sent']
    drops = natnet['drops']
    assert drops == natnet['expected_drops']
    # Every rejection path was exercised, the new ones included.
    for reason in ('dropped_malformed', 'dropped_unknown_message', 'dropped_foreign',
                   'dropped_wrong_port', 'dropped_stale', 'dropped_unconfirmed',
                   'dropped_unsolicited'):
        assert drops[reason] > 0, reason
    assert natnet['valid_delivered'] + natnet['control_messages'] + sum(drops.values()) \
        == natnet['sent']
    for name in ('mavlink_endpoint', 'mavlink_vehicle'):
        r = parsers[name]
        assert r['valid_delivered'] == r['valid_expected'] >= r['valid_sent']
        assert r['drops']['rx_bad'] == r['reference']['rx_bad'] > 0
        assert r['drops']['rx_unknown'] == r['reference']['rx_unknown']
