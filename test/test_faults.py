"""FaultyTransport: deterministic loss, delay, jitter, duplication and reordering."""

import select
import socket

import pytest

from slungload_ros.core.errors import ParameterError
from slungload_ros.links.faults import FaultConfig, FaultyTransport


class FakeClock:
    def __init__(self, t=100.0):
        self.t = t

    def __call__(self):
        return self.t


class Recorder:
    def __init__(self, clock):
        self.clock = clock
        self.items = []

    def __call__(self, data, addr):
        self.items.append((self.clock(), data, addr))

    @property
    def payloads(self):
        return [d for _, d, _ in self.items]


def make(clock=None, **kw):
    clock = clock or FakeClock()
    rec = Recorder(clock)
    return FaultyTransport(rec, FaultConfig(**kw), clock=clock), rec, clock


def check_invariant(ft):
    s = ft.stats()
    assert s.offered + s.duplicated == (s.dropped_loss + s.dropped_overflow + s.delivered
                                        + s.send_errors + s.queued)


def run_stream(ft, clock, n, period=0.01):
    for k in range(n):
        ft.send(k.to_bytes(4, 'big'), ('127.0.0.1', 9))
        ft.pump()
        clock.t += period
    clock.t += 10.0
    ft.pump()


def test_clean_config_passes_straight_through():
    ft, rec, _ = make()
    for k in range(5):
        ft.send(bytes([k]), 'a')
    assert rec.payloads == [bytes([k]) for k in range(5)]
    assert ft.stats().delivered == 5
    check_invariant(ft)


def test_loss_rate_matches_the_configuration():
    ft, rec, clock = make(loss_pct=30.0, seed=3)
    run_stream(ft, clock, 10000, period=0.0)
    s = ft.stats()
    assert 0.28 < s.dropped_loss / 10000 < 0.32
    assert s.delivered == len(rec.items) == 10000 - s.dropped_loss
    # Survivors keep their order when there is no jitter or reordering.
    values = [int.from_bytes(p, 'big') for p in rec.payloads]
    assert values == sorted(values)
    check_invariant(ft)


def test_same_seed_same_fate_other_seed_other_fate():
    kw = dict(loss_pct=20.0, delay_ms=5.0, jitter_ms=4.0, duplicate_pct=10.0, reorder_pct=10.0)
    runs = []
    for seed in (7, 7, 8):
        ft, rec, clock = make(seed=seed, **kw)
        run_stream(ft, clock, 500, period=0.002)
        runs.append(rec.items)
    assert runs[0] == runs[1]
    assert runs[0] != runs[2]


def test_fixed_delay_releases_exactly_when_due():
    ft, rec, clock = make(delay_ms=20.0)
    ft.send(b'x', 'a')
    clock.t += 0.0199
    assert ft.pump() == 0 and rec.items == []
    clock.t += 0.0002
    assert ft.pump() == 1 and rec.payloads == [b'x']


def test_jitter_stays_inside_its_bounds_and_varies():
    ft, rec, clock = make(delay_ms=10.0, jitter_ms=4.0, seed=1)
    sent_at = {}
    for k in range(440):
        if k < 400:
            sent_at[k] = clock.t
            ft.send(k.to_bytes(4, 'big'), 'a')
        clock.t += 0.0005
        ft.pump()
    # The fake clock advances in 0.5 ms steps, so a release is observed up to one step late.
    delays = [t - sent_at[int.from_bytes(d, 'big')] for t, d, _ in rec.items]
    assert len(delays) == 400
    assert min(delays) >= 0.006 - 1e-9
    assert max(delays) <= 0.014 + 0.0005 + 1e-9
    assert max(delays) - min(delays) > 0.006
    values = [int.from_bytes(p, 'big') for p in rec.payloads]
    assert values != sorted(values)  # 8 ms of jitter at 0.5 ms spacing must reorder


def test_duplicates_follow_their_original():
    ft, rec, clock = make(duplicate_pct=100.0)
    run_stream(ft, clock, 5)
    assert rec.payloads == [k.to_bytes(4, 'big') for k in range(5) for _ in range(2)]
    assert ft.stats().duplicated == 5
    check_invariant(ft)


def test_reorder_swaps_with_the_next_datagram():
    ft, rec, clock = make(reorder_pct=100.0)
    run_stream(ft, clock, 6)
    # Datagram 0 is held, 1 cannot be held while 0 is, so 1 leaves first, then 0; and so on.
    assert [int.from_bytes(p, 'big') for p in rec.payloads] == [1, 0, 3, 2, 5, 4]
    assert ft.stats().reordered == 3
    check_invariant(ft)


def test_held_datagram_is_released_after_the_hold_time():
    ft, rec, clock = make(reorder_pct=100.0, reorder_hold_ms=30.0)
    ft.send(b'lonely', 'a')
    clock.t += 0.029
    ft.pump()
    assert rec.items == [] and ft.pending() == 1
    clock.t += 0.002
    ft.pump()
    assert rec.payloads == [b'lonely'] and ft.pending() == 0


def test_queue_overflow_is_counted():
    ft, rec, clock = make(delay_ms=100.0, max_queue=10)
    for k in range(15):
        ft.send(bytes([k]), 'a')
    s = ft.stats()
    assert s.dropped_overflow == 5 and s.queued == 10
    check_invariant(ft)
    assert ft.flush() == 10 and len(rec.items) == 10


def test_flush_sends_the_held_datagram_last():
    ft, rec, _ = make(delay_ms=100.0, reorder_pct=100.0)
    ft.send(b'a', 1)
    ft.send(b'b', 1)
    ft.send(b'c', 1)
    assert ft.flush() == 3
    # a is held and leaves after b; c is held again and, with no successor, leaves last.
    assert rec.payloads == [b'b', b'a', b'c']


def test_on_real_udp_sockets_with_send_errors_counted():
    rx = socket.socket(socket.AF_INET, socket.SOCK_DGRAM)
    tx = socket.socket(socket.AF_INET, socket.SOCK_DGRAM)
    try:
        rx.bind(('127.0.0.1', 0))
        rx.setblocking(False)
        clock = FakeClock()
        ft = FaultyTransport(tx.sendto, FaultConfig(loss_pct=50.0, seed=11), clock=clock)
        for k in range(200):
            ft.send(k.to_bytes(2, 'big'), rx.getsockname())
        ft.send(b'\0' * 70000, rx.getsockname())  # larger than any UDP datagram: EMSGSIZE
        ft.pump()
        got = []
        while select.select([rx], [], [], 0.2)[0]:
            got.append(rx.recv(65535))
        s = ft.stats()
        expected = s.delivered
        assert len(got) == expected and 60 < expected < 140
        assert s.send_errors + s.dropped_loss + s.delivered == 201
        values = [int.from_bytes(g, 'big') for g in got]
        assert values == sorted(values)
    finally:
        rx.close()
        tx.close()


def test_from_params_reads_prefixed_keys():
    cfg = FaultConfig.from_params({'sim.mavlink_faults.loss_pct': 5, 'sim.mavlink_faults.seed': 3,
                                   'sim.mavlink_faults.delay_ms': 2.5, 'other.loss_pct': 99},
                                  prefix='sim.mavlink_faults.')
    assert cfg == FaultConfig(loss_pct=5.0, delay_ms=2.5, seed=3)


@pytest.mark.parametrize('params, name', [
    ({'faults.loss_pct': 120.0}, 'faults.loss_pct'),
    ({'faults.delay_ms': -1.0}, 'faults.delay_ms'),
    ({'faults.jitter_ms': 'lots'}, 'faults.jitter_ms'),
    ({'faults.seed': 1.5}, 'faults.seed'),
    ({'faults.seed': True}, 'faults.seed'),
    ({'faults.reorder_hold_ms': 0.0}, 'faults.reorder_hold_ms'),
    ({'faults.los_pct': 1.0}, 'faults.los_pct'),
])
def test_from_params_names_the_bad_parameter(params, name):
    with pytest.raises(ParameterError, match=name):
        FaultConfig.from_params(params)


def test_prefix_is_used_in_validation_messages():
    with pytest.raises(ParameterError, match='link.duplicate_pct'):
        FaultConfig.from_params({'link.duplicate_pct': -3}, prefix='link.')


def test_a_copy_of_the_counters_taken_while_datagrams_move_is_consistent():
    """The simulator's thread sends and pumps while diagnostics read the counters."""
    import threading as th
    t = FaultyTransport(lambda data, addr: None, FaultConfig(loss_pct=20.0, seed=3))
    stop = th.Event()

    def sender():
        while not stop.is_set():
            t.send(b'x')
            t.pump()
    worker = th.Thread(target=sender)
    worker.start()
    try:
        bad = []
        for _ in range(20000):
            s = t.stats()
            if s.offered + s.duplicated != (s.dropped_loss + s.dropped_overflow + s.delivered
                                            + s.send_errors + s.queued):
                bad.append(s)
    finally:
        stop.set()
        worker.join()
    assert t.stats().offered > 1000 and bad == []
