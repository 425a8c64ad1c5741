"""`slungload mavlink-key`: a key both link ends load, mode 0600, never overwritten silently."""

import os
import stat
import subprocess
import sys

from conftest import ROOT

from slungload_ros.links.mavlink_codec import MavlinkCodec, load_signing_key
from slungload_ros.tools.cli import SUBCOMMAND_MODULES


def run(*args):
    env = dict(os.environ)
    env['PYTHONPATH'] = ROOT + os.pathsep + env.get('PYTHONPATH', '')
    return subprocess.run([sys.executable, '-m', 'slungload_ros.tools.cli', 'mavlink-key',
                           *args], cwd=ROOT, env=env, capture_output=True, text=True,
                          timeout=120)


def test_key_round_trip_mode_0600_and_instructions(tmp_path):
    path = tmp_path / 'link.key'
    p = run('-o', str(path))
    assert p.returncode == 0, p.stderr
    text = path.read_text()
    assert len(text) == 65 and text.endswith('\n')
    int(text[:64], 16)
    assert stat.S_IMODE(os.stat(path).st_mode) == 0o600
    key = load_signing_key(str(path))
    assert key == bytes.fromhex(text[:64])
    assert f'mavlink.signing_key_file: {path}' in p.stdout
    assert f'sim.mavlink.signing_key_file: {path}' in p.stdout
    assert 'SETUP_SIGNING' in p.stdout
    # Both ends built with it speak to each other.
    a, b = MavlinkCodec(1, 1, key, 2), MavlinkCodec(255, 191, key, 1)
    frame = a.encode(a.mav.heartbeat_encode(2, 12, 0, 0, 3))
    assert len(b.decode_datagram(frame).messages) == 1
    assert 'slungload_ros.tools.mavlink_key_cmd' in SUBCOMMAND_MODULES


def test_refuses_to_overwrite_without_force(tmp_path):
    path = tmp_path / 'link.key'
    assert run('-o', str(path)).returncode == 0
    before = path.read_text()
    p = run('-o', str(path))
    assert p.returncode != 0
    assert 'exists' in p.stderr and '--force' in p.stderr
    assert path.read_text() == before
    os.chmod(path, 0o644)
    p = run('-o', str(path), '--force')
    assert p.returncode == 0, p.stderr
    assert path.read_text() != before
    assert stat.S_IMODE(os.stat(path).st_mode) == 0o600


def test_unwritable_place_is_a_clear_error(tmp_path):
    p = run('-o', str(tmp_path / 'missing' / 'link.key'))
    assert p.returncode != 0 and 'cannot write' in p.stderr
