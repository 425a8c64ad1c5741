"""Fuzz both MAVLink ends with malformed datagrams interleaved with valid traffic.

Exact accounting. Every datagram is also parsed by an independent reference
(:func:`slungload_ros.links.fuzz_corpus.mavlink_reference_parse`, shared with ``slungload
fuzz``): a fresh pymavlink parser per datagram (robust parsing, no signing key). It sorts what it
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
import socket
import time

import pytest

from slungload_ros.core.thrust_map import ThrustMap
from slungload_ros.links.fuzz_corpus import MavlinkTraffic, mavlink_expected_counts
from slungload_ros.links.mavlink_endpoint import MavlinkConfig, MavlinkEndpoint
from slungload_ros.sim.mavlink_vehicle import MavlinkVehicle, MavlinkVehicleConfig

TM = ThrustMap(f_range_n=(0.4, 8.0))
N_BAD = 5000
N_VALID = 1500


def expected_counts(schedule, peer, signing):
    exp = mavlink_expected_counts(schedule, peer, signing)
    # A malformed datagram always costs at least one error event.
    assert exp.bad_without_error == 0
    return {'bad': exp.bad, 'unknown': exp.unknown, 'accepted': exp.accepted,
            'foreign': exp.foreign, 'unsigned': exp.unsigned, 'signed': exp.signed,
            'n_bad': exp.n_bad, 'valid': exp.valid}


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
    traffic = MavlinkTraffic(seed=1234 + signing, system=1, component=1, key=key,
                             kinds=('HEARTBEAT', 'ATTITUDE'))
    schedule = traffic.schedule(not signing, N_BAD, N_VALID)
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
    traffic = MavlinkTraffic(seed=99 + signing, system=255, component=191, key=key,
                             kinds=('HEARTBEAT', 'ATTITUDE', 'SET_ATTITUDE_TARGET'))
    schedule = traffic.schedule(not signing, N_BAD, N_VALID)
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
