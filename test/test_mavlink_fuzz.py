"""Fuzz both MAVLink ends with malformed datagrams interleaved with valid traffic.

Exact accounting. Every datagram is also parsed here by an independent reference: a fresh
pymavlink parser per datagram (robust parsing, no signing key). The reference sorts what it
finds into

* ``bad``: BAD_DATA events (runs of bytes without a frame start, CRC or length errors), plus
  one for a frame cut off at the end of the datagram, plus one for an empty datagram;
* ``unknown``: frames whose message id is not in the common dialect;
* ``frames``: CRC-valid known frames, split by signed flag and source system/component.

Then, for the link under test, ``rx_bad == bad`` and ``rx_unknown == unknown`` exactly. Without
signing, ``rx_accepted`` / ``rx_foreign`` equal the reference frames from the peer / others.
With signing, unsigned frames must all land in ``rx_unsigned_rejected`` and signed ones in
``rx_accepted + rx_foreign + rx_bad_signature``. Each malformed datagram yields at least one
of rx_bad, rx_unknown, rx_unsigned_rejected, rx_bad_signature (checked per datagram on the
reference), and every valid message sent around them is accepted (count equality).
"""

import os
import random
import socket
import time

import pytest

from pymavlink.dialects.v20 import common as mavlink2

from slungload_ros.core.thrust_map import ThrustMap
from slungload_ros.links.mavlink_endpoint import MavlinkCodec, MavlinkConfig, MavlinkEndpoint
from slungload_ros.sim.mavlink_vehicle import MavlinkVehicle, MavlinkVehicleConfig

TM = ThrustMap(f_range_n=(0.4, 8.0))
N_BAD = 5000
N_VALID = 1500
MAX_UDP = 65507


def reference_parse(data):
    """Independent classification of one datagram with a fresh pymavlink parser."""
    out = {'bad': 0, 'unknown': 0, 'frames': []}
    if not data:
        out['bad'] = 1
        return out
    p = mavlink2.MAVLink(None)
    p.robust_parsing = True
    m = p.parse_char(data)
    while m is not None:
        if m.get_msgId() == mavlink2.MAVLINK_MSG_ID_BAD_DATA:
            out['bad'] += 1
        elif m.get_msgId() == mavlink2.MAVLINK_MSG_ID_UNKNOWN:
            out['unknown'] += 1
        else:
            hdr = m.get_header()
            signed = bool(hdr.incompat_flags & mavlink2.MAVLINK_IFLAG_SIGNED)
            out['frames'].append((m.get_type(), hdr.srcSystem, hdr.srcComponent, signed))
        m = p.parse_char(b'')
    if p.buf_len() > 0:
        out['bad'] += 1
    return out


class Traffic:
    """Seeded generator of valid frames and of malformed datagrams made from them."""

    def __init__(self, seed, system, component, key, kinds):
        self.rng = random.Random(seed)
        self.codec = MavlinkCodec(system, component, key, link_id=3)
        self.kinds = kinds
        self.templates = [self.valid() for _ in range(40)]

    def valid(self, kind=None):
        mav = self.codec.mav
        r = self.rng
        kind = kind or r.choice(self.kinds)
        if kind == 'HEARTBEAT':
            msg = mav.heartbeat_encode(2, 12, r.randrange(256), r.randrange(2 ** 32), 3)
        elif kind == 'ATTITUDE':
            msg = mav.attitude_encode(r.randrange(2 ** 32), *(r.uniform(-3, 3) for _ in range(6)))
        else:
            q = [r.uniform(-1, 1) for _ in range(4)]
            msg = mav.set_attitude_target_encode(r.randrange(2 ** 32), 1, 1, 7, q, 0, 0, 0,
                                                 r.uniform(0, 1))
        return kind, self.codec.encode(msg)

    def bad(self, allow_intact):
        r = self.rng
        _, frame = r.choice(self.templates)
        # Without intact frames (signed runs) a replayed template cannot sneak in as valid.
        kind = r.choice([0, 1, 2, 3, 4, 5, 6] if allow_intact else [0, 1, 2, 3, 4, 5])
        cut = len(frame) if allow_intact else len(frame) - 1
        if kind == 0:  # random bytes
            return r.randbytes(r.randint(1, 280))
        if kind == 1:  # truncated frame
            return frame[:r.randint(1, len(frame) - 1)]
        if kind == 2:  # bit flips
            b = bytearray(frame)
            for _ in range(r.randint(1, 4)):
                b[r.randrange(len(b))] ^= 1 << r.randrange(8)
            return bytes(b)
        if kind == 3:  # oversized random, log-uniform 281 B .. 64 KiB
            return r.randbytes(int(281 * (MAX_UDP / 281) ** r.random()))
        if kind == 4:  # a frame start with a huge junk tail
            return frame[:r.randint(1, cut)] + r.randbytes(r.randint(300, 4000))
        if kind == 5:  # empty datagram or a lone magic byte
            return r.choice([b'', b'\xfd', b'\xfe'])
        return frame + frame[:r.randint(1, len(frame) - 1)]  # a frame and a truncated one

    def schedule(self, allow_intact):
        items = [('bad', self.bad(allow_intact)) for _ in range(N_BAD)]
        items += [('valid', None)] * N_VALID
        self.rng.shuffle(items)
        # Valid frames are encoded in send order so signed timestamps keep increasing.
        out = []
        for tag, data in items:
            out.append((tag, self.valid() if tag == 'valid' else (None, data)))
        # A few guaranteed 64 KiB datagrams, whatever the draw.
        for k in range(5):
            out.insert(len(out) * k // 5, ('bad', (None, self.rng.randbytes(MAX_UDP))))
        return out


def expected_counts(schedule, peer, signing):
    exp = {'bad': 0, 'unknown': 0, 'accepted': 0, 'foreign': 0, 'unsigned': 0, 'signed': 0,
           'n_bad': 0, 'valid': {}}
    for tag, (kind, data) in schedule:
        ref = reference_parse(data)
        exp['bad'] += ref['bad']
        exp['unknown'] += ref['unknown']
        if tag == 'valid':
            exp['valid'][kind] = exp['valid'].get(kind, 0) + 1
        else:
            exp['n_bad'] += 1
        errors = ref['bad'] + ref['unknown']
        for _, sysid, compid, is_signed in ref['frames']:
            if signing:
                if is_signed:
                    exp['signed'] += 1
                else:
                    exp['unsigned'] += 1
                    errors += 1
            elif (sysid, compid) == peer:
                exp['accepted'] += 1
            else:
                exp['foreign'] += 1
        if tag == 'bad' and not signing:
            # A malformed datagram always costs at least one error event.
            assert errors >= 1, data.hex()
        if tag == 'bad' and signing and not ref['frames']:
            assert errors >= 1, data.hex()
    return exp


def send_paced(sock, addr, schedule, received, settle):
    """Send everything without overrunning the receiver's socket buffer.

    The kernel charges a datagram's buffer size (payload plus ~1-2 KiB of overhead) against
    the default 208 KiB receive buffer, so at most ~96 KiB is left in flight before waiting
    for the receiver to catch up; a dropped datagram would break the exact accounting.
    """
    in_flight = 0
    sent = 0
    for _, (_, data) in schedule:
        cost = len(data) + 2048
        if in_flight + cost > 96 * 1024:
            settle(sent)
            in_flight = 0
        sock.sendto(data, addr)
        sent += 1
        in_flight += cost
    settle(sent)
    assert received() == sent


def write_key(tmp_path, key):
    path = tmp_path / 'key.hex'
    path.write_text(key.hex())
    return str(path)


def check_signed_totals(st, exp, n_valid):
    assert st.rx_unsigned_rejected == exp['unsigned']
    assert st.rx_accepted + st.rx_foreign + st.rx_bad_signature == exp['signed']
    # Valid traffic is the only correctly signed traffic: bad datagrams never get in.
    assert st.rx_accepted == n_valid


@pytest.mark.parametrize('signing', [False, True], ids=['unsigned', 'signed'])
def test_endpoint_survives_fuzz_and_keeps_every_valid_message(tmp_path, signing):
    key = os.urandom(32) if signing else None
    kwargs = {'signing_key_file': write_key(tmp_path, key)} if signing else {}
    traffic = Traffic(seed=1234 + signing, system=1, component=1, key=key,
                      kinds=('HEARTBEAT', 'ATTITUDE'))
    schedule = traffic.schedule(allow_intact=not signing)
    exp = expected_counts(schedule, (1, 1), signing)
    ep = MavlinkEndpoint(MavlinkConfig(url='udpin:127.0.0.1:0', **kwargs), TM)
    tx = socket.socket(socket.AF_INET, socket.SOCK_DGRAM)
    try:
        ep.start()

        def settle(n):
            deadline = time.monotonic() + 5.0
            while ep.stats().rx_datagrams < n and time.monotonic() < deadline:
                time.sleep(0.0005)

        send_paced(tx, ep.local_address, schedule, lambda: ep.stats().rx_datagrams, settle)
        st = ep.stats()
        assert ep.threads_alive()
        assert st.rx_handler_errors == 0
        assert st.rx_bad == exp['bad'] and st.rx_unknown == exp['unknown']
        assert st.rx_bad >= exp['n_bad'] // 2  # sanity: the fuzz really was mostly garbage
        if signing:
            check_signed_totals(st, exp, N_VALID)
            assert st.heartbeats_received == exp['valid']['HEARTBEAT']
            assert st.attitude_received + st.rx_invalid == exp['valid']['ATTITUDE']
        else:
            assert st.rx_accepted == exp['accepted'] and st.rx_foreign == exp['foreign']
            assert st.rx_accepted >= N_VALID
        assert st.attitude_received >= exp['valid']['ATTITUDE']
        assert st.heartbeats_received >= exp['valid']['HEARTBEAT']
    finally:
        ep.close()
        tx.close()
    assert not ep.threads_alive()


@pytest.mark.parametrize('signing', [False, True], ids=['unsigned', 'signed'])
def test_vehicle_survives_fuzz_and_keeps_every_valid_message(tmp_path, signing):
    key = os.urandom(32) if signing else None
    kwargs = {'signing_key_file': write_key(tmp_path, key)} if signing else {}
    traffic = Traffic(seed=99 + signing, system=255, component=191, key=key,
                      kinds=('HEARTBEAT', 'ATTITUDE', 'SET_ATTITUDE_TARGET'))
    schedule = traffic.schedule(allow_intact=not signing)
    exp = expected_counts(schedule, (255, 191), signing)
    veh = MavlinkVehicle(MavlinkVehicleConfig(bind='127.0.0.1:0', remote='127.0.0.1:9',
                                              **kwargs), TM)
    tx = socket.socket(socket.AF_INET, socket.SOCK_DGRAM)
    try:
        def settle(n):
            deadline = time.monotonic() + 5.0
            while veh.stats().rx_datagrams < n and time.monotonic() < deadline:
                veh.poll(time.monotonic())

        send_paced(tx, veh.address, schedule, lambda: veh.stats().rx_datagrams, settle)
        st = veh.stats()
        assert st.rx_handler_errors == 0
        assert st.rx_bad == exp['bad'] and st.rx_unknown == exp['unknown']
        if signing:
            check_signed_totals(st, exp, N_VALID)
            assert st.heartbeats_received == exp['valid']['HEARTBEAT']
            # Random quaternions/thrusts are valid frames; out-of-range ones are rx_invalid.
            assert (st.setpoints_received + st.rx_invalid
                    == exp['valid']['SET_ATTITUDE_TARGET'])
        else:
            assert st.rx_accepted == exp['accepted'] and st.rx_foreign == exp['foreign']
        assert st.heartbeats_received >= exp['valid']['HEARTBEAT']
    finally:
        veh.close()
        tx.close()
