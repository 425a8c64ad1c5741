"""Seeded fuzz input for the wire parsers and the independent references that classify it.

Shared by ``slungload fuzz`` (:mod:`slungload_ros.tools.fuzz_cmd`) and the fuzz tests. Nothing
here opens a socket; the callers send the datagrams through the real links.

- NatNet: :class:`NatNetBadPackets` derives bad datagrams from a valid frame and says, for
  each, which :class:`~slungload_ros.links.natnet_client.NatNetStats` counter it must land in
  and from which server socket ('data' or 'command') it has to come to get that far.
- MAVLink: :class:`MavlinkTraffic` makes valid frames and malformed datagrams;
  :func:`mavlink_reference_parse` classifies a datagram with a fresh pymavlink parser, and
  :func:`mavlink_expected_counts` sums that over a schedule.
"""

import random
import struct
from dataclasses import dataclass, field
from typing import Dict, List, Optional, Sequence, Tuple

import numpy as np
from pymavlink.dialects.v20 import common as mavlink2

from slungload_ros.links import natnet_protocol as nn
from slungload_ros.links import natnet_frames as nf
from slungload_ros.links.mavlink_codec import MavlinkCodec

__all__ = ['MAX_UDP', 'f32', 'valid_natnet_frame', 'NatNetBadPackets', 'mutate',
           'mavlink_reference_parse', 'MavlinkTraffic', 'MavlinkExpected',
           'mavlink_expected_counts']

#: Largest UDP payload over IPv4, in bytes.
MAX_UDP = 65507


def f32(x: float) -> float:
    """``x`` rounded to float32, as NatNet carries it."""
    return struct.unpack('<f', struct.pack('<f', float(x)))[0]


def valid_natnet_frame(rng: np.random.Generator, number: int) -> nf.MocapFrame:
    """A frame with bodies 1 and 2 at random float32 positions, 80 % of them tracked."""
    bodies = tuple(
        nf.RigidBodySample(body_id, '', tuple(f32(v) for v in rng.uniform(-3, 3, 3)),
                           (0.0, 0.0, 0.0, 1.0), bool(rng.random() < 0.8), 0.001)
        for body_id in (1, 2))
    return nf.MocapFrame(number, number / 100.0, bodies, camera_mid_exposure_ticks=number * 10,
                         camera_data_received_ticks=number * 10 + 1,
                         transmit_ticks=number * 10 + 2)


class NatNetBadPackets:
    """Seeded generator of bad NatNet datagrams for a client on bitstream ``version``.

    :meth:`draw` returns ``(datagram, counter, channel)``: the NatNetStats counter the datagram
    must land in when it comes from the server's ``channel`` socket ('data' or 'command').
    """

    KINDS = ('random', 'truncated', 'oversized', 'bad_count', 'bad_section_size',
             'garbage_frame', 'wrong_layout', 'huge', 'unknown_id', 'unsolicited_reply')
    WEIGHTS = (18, 22, 14, 8, 8, 10, 5, 1, 8, 6)

    def __init__(self, rng: random.Random, version: str):
        self.rng = rng
        self.version = version
        self.other = '3.1' if version == '4.1' else '4.1'
        self.sized = nn.NatNetVersion.parse(version).has_data_sizes
        server_info = nn.ServerInfo('Motive', nn.NatNetVersion(3, 1), nn.NatNetVersion(4, 1))
        self.unsolicited = [nn.pack_server_info(server_info), nn.pack_response_code(0),
                            nn.pack_response_text('Bitstream,3.1')]

    def _bytes(self, n):
        return self.rng.randbytes(n)

    def random(self, template):
        data = bytearray(self._bytes(self.rng.randrange(0, 700)))
        if len(data) >= 4 and struct.unpack_from('<H', data, 2)[0] == len(data) - 4:
            data[2] ^= 1  # keep the declared size wrong: a random datagram, not a valid header
        return bytes(data), 'dropped_malformed', 'data'

    def truncated(self, template):
        return template[:self.rng.randrange(0, len(template))], 'dropped_malformed', 'data'

    def oversized(self, template):
        return template + self._bytes(self.rng.randrange(1, 65)), 'dropped_malformed', 'data'

    def bad_count(self, template):
        data = bytearray(template)
        # Rigid body count: after frame number and two (count[, size]) data sets.
        offset = 4 + 4 + (8 if self.sized else 4) * 2
        value = self.rng.choice([-1, -100000, 3, 7, 10 ** 6, 2 ** 31 - 1])
        data[offset:offset + 4] = struct.pack('<i', value)
        return bytes(data), 'dropped_malformed', 'data'

    def bad_section_size(self, template):
        if not self.sized:
            return self.bad_count(template)
        data = bytearray(template)
        offset = 4 + 4 + 8 * 2 + 4  # size of the rigid body data set
        declared = struct.unpack_from('<i', data, offset)[0]
        data[offset:offset + 4] = struct.pack('<i', declared + self.rng.choice([-2, -1, 1, 38]))
        return bytes(data), 'dropped_malformed', 'data'

    def garbage_frame(self, template):
        return (nn.pack_packet(nn.MessageId.NAT_FRAMEOFDATA,
                               self._bytes(self.rng.randrange(0, 400))), 'dropped_malformed',
                'data')

    def wrong_layout(self, template):
        number = struct.unpack_from('<i', template, 4)[0]
        frame = nf.MocapFrame(number + 100, 0.0, (nf.RigidBodySample(
            1, '', (1.0, 2.0, 3.0), (0.0, 0.0, 0.0, 1.0), True),) * 2)
        return nf.pack_frame(frame, self.other), 'dropped_malformed', 'data'

    def huge(self, template):
        data = bytearray(self._bytes(self.rng.choice([20000, 60000, MAX_UDP])))
        data[2:4] = struct.pack('<H', 7)  # declared size far below the datagram size
        return bytes(data), 'dropped_malformed', 'data'

    def unknown_id(self, template):
        message_id = self.rng.choice([15, 42, 99, 101, 999, 30000, 65535])
        return (nn.pack_packet(message_id, self._bytes(self.rng.randrange(0, 50))),
                'dropped_unknown_message', 'data')

    def unsolicited_reply(self, template):
        return self.rng.choice(self.unsolicited), 'dropped_unsolicited', 'command'

    def header_bitflip(self, template):
        data = bytearray(template)
        # A flipped bit in the declared size: the header no longer matches the datagram.
        data[2 + self.rng.randrange(2)] ^= 1 << self.rng.randrange(8)
        return bytes(data), 'dropped_malformed', 'data'

    def control_on_data(self, template):
        # A frame's bytes under a reply's id, from the data port: replies come from the
        # command port only.
        message_id = self.rng.choice([nn.MessageId.NAT_SERVERINFO, nn.MessageId.NAT_MODELDEF,
                                      nn.MessageId.NAT_RESPONSE])
        return (nn.pack_packet(message_id, nn.unpack_packet(template)[1]),
                'dropped_wrong_port', 'data')

    #: Every kind, with the weights ``slungload fuzz`` draws them with.
    ALL_KINDS = KINDS + ('header_bitflip', 'control_on_data')
    ALL_WEIGHTS = WEIGHTS + (8, 4)

    def draw(self, template: bytes, every_kind: bool = False) -> Tuple[bytes, str, str]:
        """One bad datagram derived from the valid frame ``template``.

        Args:
            template: A valid NAT_FRAMEOFDATA datagram in ``version``.
            every_kind: Also draw :attr:`ALL_KINDS` beyond the original :attr:`KINDS`.
        """
        kinds, weights = ((self.ALL_KINDS, self.ALL_WEIGHTS) if every_kind
                          else (self.KINDS, self.WEIGHTS))
        kind = self.rng.choices(kinds, weights)[0]
        return getattr(self, kind)(template)


def mutate(rng: random.Random, data: bytes) -> bytes:
    """One to three random edits: byte set, cut, insert, int32 overwrite, truncation."""
    data = bytearray(data)
    for _ in range(rng.randrange(1, 4)):
        choice = rng.randrange(5)
        if choice == 0 and data:
            data[rng.randrange(len(data))] = rng.randrange(256)
        elif choice == 1 and data:
            i = rng.randrange(len(data))
            del data[i:i + rng.randrange(1, 9)]
        elif choice == 2:
            i = rng.randrange(len(data) + 1)
            data[i:i] = rng.randbytes(rng.randrange(1, 9))
        elif choice == 3 and len(data) >= 4:
            i = rng.randrange(len(data) - 3)
            data[i:i + 4] = struct.pack('<i', rng.choice([-1, 0, 1, 255, 2 ** 31 - 1, -2 ** 31]))
        else:
            data = data[:rng.randrange(len(data) + 1)]
    return bytes(data)


def mavlink_reference_parse(data: bytes) -> dict:
    """Independent classification of one datagram with a fresh pymavlink parser.

    Returns:
        ``{'bad': n, 'unknown': n, 'frames': [(type, sysid, compid, signed), ...]}``: BAD_DATA
        events (plus one for a frame cut off at the end, or for an empty datagram), frames
        with a message id outside the common dialect, and CRC-valid known frames.
    """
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


class MavlinkTraffic:
    """Seeded generator of valid MAVLink frames and of malformed datagrams made from them.

    Args:
        seed: Random seed.
        system, component: Source ids of the frames (the receiver's configured peer).
        key: 32-byte signing key, or None.
        kinds: Message types of the valid frames ('HEARTBEAT', 'ATTITUDE',
            'SET_ATTITUDE_TARGET').
    """

    def __init__(self, seed: int, system: int, component: int, key: Optional[bytes],
                 kinds: Sequence[str]):
        self.rng = random.Random(seed)
        self.codec = MavlinkCodec(system, component, key, link_id=3)
        self.kinds = tuple(kinds)
        self.templates = [self.valid() for _ in range(40)]

    def valid(self, kind: Optional[str] = None) -> Tuple[str, bytes]:
        """``(type, frame)``: a valid frame with random field values."""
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

    def bad(self, allow_intact: bool) -> bytes:
        """A malformed datagram: random bytes, truncated, bit-flipped, oversized, junk tail,
        empty, or (if ``allow_intact``) a frame followed by a truncated one."""
        r = self.rng
        _, frame = r.choice(self.templates)
        # Without intact frames (signed runs) a replayed template cannot sneak in as valid.
        kind = r.choice([0, 1, 2, 3, 4, 5, 6] if allow_intact else [0, 1, 2, 3, 4, 5])
        cut = len(frame) if allow_intact else len(frame) - 1
        if kind == 0:  # random bytes
            return r.randbytes(r.randint(1, 280))
        if kind == 1:  # truncated frame
            return frame[:r.randint(1, len(frame) - 1)]
        if kind == 2:  # bit flips, at distinct bits (a bit flipped twice would be intact)
            b = bytearray(frame)
            for bit in r.sample(range(len(b) * 8), r.randint(1, 4)):
                b[bit // 8] ^= 1 << (bit % 8)
            return bytes(b)
        if kind == 3:  # oversized random, log-uniform 281 B .. 64 KiB
            return r.randbytes(int(281 * (MAX_UDP / 281) ** r.random()))
        if kind == 4:  # a frame start with a huge junk tail
            return frame[:r.randint(1, cut)] + r.randbytes(r.randint(300, 4000))
        if kind == 5:  # empty datagram or a lone magic byte
            return r.choice([b'', b'\xfd', b'\xfe'])
        return frame + frame[:r.randint(1, len(frame) - 1)]  # a frame and a truncated one

    def schedule(self, allow_intact: bool, n_bad: int, n_valid: int, n_huge: int = 5
                 ) -> List[Tuple[str, Tuple[Optional[str], bytes]]]:
        """``[(tag, (kind, datagram)), ...]`` with tag 'bad' or 'valid', shuffled; ``n_huge``
        extra 64 KiB random datagrams are spread over it."""
        items = [('bad', self.bad(allow_intact)) for _ in range(n_bad)]
        items += [('valid', None)] * n_valid
        self.rng.shuffle(items)
        # Valid frames are encoded in send order so signed timestamps keep increasing.
        out = []
        for tag, data in items:
            out.append((tag, self.valid() if tag == 'valid' else (None, data)))
        for k in range(n_huge):
            huge = self.rng.randbytes(MAX_UDP)
            out.insert(len(out) * k // max(n_huge, 1), ('bad', (None, huge)))
        return out


@dataclass
class MavlinkExpected:
    """What the reference found in a schedule (see :func:`mavlink_expected_counts`).

    Attributes:
        bad, unknown: Reference BAD_DATA and unknown-id events.
        accepted, foreign: Well-formed frames from the peer / from other ids (no signing).
        unsigned, signed: Unsigned / signed well-formed frames (signing on).
        n_bad, n_valid: Bad / valid datagrams.
        valid: Valid datagrams by message type.
        peer_types: Well-formed frames from the peer by type, over all datagrams.
        bad_without_error: Bad datagrams the reference found no error in (must stay 0).
    """

    bad: int = 0
    unknown: int = 0
    accepted: int = 0
    foreign: int = 0
    unsigned: int = 0
    signed: int = 0
    n_bad: int = 0
    n_valid: int = 0
    valid: Dict[str, int] = field(default_factory=dict)
    peer_types: Dict[str, int] = field(default_factory=dict)
    bad_without_error: int = 0


def mavlink_expected_counts(schedule, peer: Tuple[int, int], signing: bool) -> MavlinkExpected:
    """Sum :func:`mavlink_reference_parse` over a :meth:`MavlinkTraffic.schedule`."""
    exp = MavlinkExpected()
    for tag, (kind, data) in schedule:
        ref = mavlink_reference_parse(data)
        exp.bad += ref['bad']
        exp.unknown += ref['unknown']
        if tag == 'valid':
            exp.valid[kind] = exp.valid.get(kind, 0) + 1
            exp.n_valid += 1
        else:
            exp.n_bad += 1
        errors = ref['bad'] + ref['unknown']
        for mtype, sysid, compid, is_signed in ref['frames']:
            if signing:
                if is_signed:
                    exp.signed += 1
                else:
                    exp.unsigned += 1
                    errors += 1
            elif (sysid, compid) == peer:
                exp.accepted += 1
                exp.peer_types[mtype] = exp.peer_types.get(mtype, 0) + 1
            else:
                exp.foreign += 1
        # A malformed datagram always costs at least one error event (signed runs: unless it
        # held a well-formed frame, whose signature then decides).
        if tag == 'bad' and errors < 1 and (not signing or not ref['frames']):
            exp.bad_without_error += 1
    return exp
