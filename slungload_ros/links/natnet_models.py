"""NatNet NAT_MODELDEF: the model definitions (rigid bodies and marker sets) of a server.

Pack and unpack, no sockets, no ROS. Layouts by bitstream version as described in
:mod:`slungload_ros.links.natnet_protocol`; descriptions this package does not use
(skeletons, force plates, devices, cameras, assets) are skipped by their declared size.
"""

from dataclasses import dataclass
from typing import Optional, Tuple

from .natnet_protocol import ByteReader, I32, MessageId, NatNetVersion, VEC3, cstring, pack_packet

__all__ = ['RigidBodyMarkerDescription', 'RigidBodyDescription', 'MarkerSetDescription',
           'ModelDefinitions', 'pack_model_definitions', 'unpack_model_definitions']

_DESC_MARKER_SET = 0
_DESC_RIGID_BODY = 1
_DESC_SKELETON = 2
_DESC_FORCE_PLATE = 3
_DESC_DEVICE = 4
_DESC_CAMERA = 5
_DESC_ASSET = 6


@dataclass(frozen=True)
class RigidBodyMarkerDescription:
    """One marker of a rigid body description.

    Attributes:
        position: Marker offset from the rigid body pivot, in m, in the streamed axes.
        active_label: Required active label (0 for passive markers).
        name: Marker name (NatNet 4.0+; empty before).
    """

    position: Tuple[float, float, float]
    active_label: int = 0
    name: str = ''


@dataclass(frozen=True)
class RigidBodyDescription:
    """A rigid body of NAT_MODELDEF.

    Attributes:
        name: Asset name in Motive.
        id: Streaming id (the id frames carry).
        parent_id: Parent id (-1 for none).
        offset: Pivot offset from the parent, in m.
        markers: Marker descriptions (NatNet 3.0+).
    """

    name: str
    id: int
    parent_id: int = -1
    offset: Tuple[float, float, float] = (0.0, 0.0, 0.0)
    markers: Tuple[RigidBodyMarkerDescription, ...] = ()


@dataclass(frozen=True)
class MarkerSetDescription:
    """A marker set of NAT_MODELDEF: its name and its marker names."""

    name: str
    marker_names: Tuple[str, ...] = ()


@dataclass(frozen=True)
class ModelDefinitions:
    """The parts of NAT_MODELDEF this package uses.

    Attributes:
        marker_sets: Marker set descriptions.
        rigid_bodies: Rigid body descriptions.
        skipped: Number of other descriptions (skeletons, force plates, devices, cameras,
            assets) that were parsed over and left out.
    """

    marker_sets: Tuple[MarkerSetDescription, ...] = ()
    rigid_bodies: Tuple[RigidBodyDescription, ...] = ()
    skipped: int = 0

    def rigid_body_by_name(self, name: str) -> Optional[RigidBodyDescription]:
        """The rigid body called ``name``, or None."""
        for body in self.rigid_bodies:
            if body.name == name:
                return body
        return None

    def rigid_body_by_id(self, body_id: int) -> Optional[RigidBodyDescription]:
        """The rigid body with streaming id ``body_id``, or None."""
        for body in self.rigid_bodies:
            if body.id == body_id:
                return body
        return None


def _pack_marker_set_description(desc: MarkerSetDescription) -> bytes:
    out = cstring(desc.name) + I32.pack(len(desc.marker_names))
    for name in desc.marker_names:
        out += cstring(name)
    return out


def _pack_rigid_body_description(desc: RigidBodyDescription, version: NatNetVersion) -> bytes:
    out = (cstring(desc.name) + I32.pack(int(desc.id)) + I32.pack(int(desc.parent_id))
           + VEC3.pack(*desc.offset))
    out += I32.pack(len(desc.markers))
    for marker in desc.markers:
        out += VEC3.pack(*marker.position)
    for marker in desc.markers:
        out += I32.pack(int(marker.active_label))
    if version.has_marker_names:
        for marker in desc.markers:
            out += cstring(marker.name)
    return out


def pack_model_definitions(defs: ModelDefinitions, version) -> bytes:
    """NAT_MODELDEF packet with the marker sets and rigid bodies of ``defs``."""
    version = NatNetVersion.parse(version).check_supported()
    entries = [(_DESC_MARKER_SET, _pack_marker_set_description(m)) for m in defs.marker_sets]
    entries += [(_DESC_RIGID_BODY, _pack_rigid_body_description(b, version))
                for b in defs.rigid_bodies]
    payload = I32.pack(len(entries))
    for kind, body in entries:
        payload += I32.pack(kind)
        if version.has_data_sizes:
            payload += I32.pack(len(body))
        payload += body
    return pack_packet(MessageId.NAT_MODELDEF, payload)


def _read_marker_set_description(r: ByteReader) -> MarkerSetDescription:
    name = r.cstring('marker set name')
    n = r.count('marker set marker count', 1)
    return MarkerSetDescription(name, tuple(r.cstring('marker name') for _ in range(n)))


def _read_rigid_body_description(r: ByteReader, version: NatNetVersion) -> RigidBodyDescription:
    name = r.cstring('rigid body name')
    body_id = r.i32('rigid body id')
    parent = r.i32('rigid body parent id')
    offset = r.vec3('rigid body offset')
    n = r.count('rigid body marker count', 16)
    positions = [r.vec3('marker offset') for _ in range(n)]
    labels = [r.i32('marker active label') for _ in range(n)]
    names = [r.cstring('marker name') for _ in range(n)] if version.has_marker_names \
        else [''] * n
    markers = tuple(RigidBodyMarkerDescription(p, a, m)
                    for p, a, m in zip(positions, labels, names))
    return RigidBodyDescription(name, body_id, parent, offset, markers)


def _skip_description(r: ByteReader, kind: int, version: NatNetVersion):
    """Parse over a description this package does not use (NatNet 3.x/4.0: no sizes)."""
    if kind == _DESC_SKELETON:
        r.cstring('skeleton name')
        r.i32('skeleton id')
        for _ in range(r.count('skeleton bone count', 28)):
            _read_rigid_body_description(r, version)
    elif kind == _DESC_FORCE_PLATE:
        r.i32('force plate id')
        r.cstring('force plate serial')
        r.skip(4 * (2 + 3 + 144 + 12), 'force plate geometry')
        r.skip(8, 'force plate types')
        for _ in range(r.count('force plate channel count', 1)):
            r.cstring('force plate channel name')
    elif kind == _DESC_DEVICE:
        r.i32('device id')
        r.cstring('device name')
        r.cstring('device serial')
        r.skip(8, 'device types')
        for _ in range(r.count('device channel count', 1)):
            r.cstring('device channel name')
    elif kind == _DESC_CAMERA:
        r.cstring('camera name')
        r.skip(28, 'camera pose')
    else:
        r.fail(f'unknown description type {kind}', r.pos - 4)


def unpack_model_definitions(payload: bytes, version) -> ModelDefinitions:
    """Parse a NAT_MODELDEF payload with the layout of ``version``.

    Marker sets and rigid bodies are returned; other description types are parsed over
    (3.x/4.0) or skipped by their byte size (4.1+) and counted in ``skipped``.
    """
    version = NatNetVersion.parse(version).check_supported()
    r = ByteReader(payload, what='NAT_MODELDEF')
    n = r.count('description count', 4 + (4 if version.has_data_sizes else 0))
    marker_sets, rigid_bodies, skipped = [], [], 0
    for _ in range(n):
        kind = r.i32('description type')
        if version.has_data_sizes:
            size = r.size('description size')
            start = r.pos
            if kind == _DESC_MARKER_SET:
                marker_sets.append(_read_marker_set_description(r))
            elif kind == _DESC_RIGID_BODY:
                rigid_bodies.append(_read_rigid_body_description(r, version))
            else:
                r.skip(size, f'description type {kind}')
                skipped += 1
            r.end_section(f'description type {kind}', start, size)
        elif kind == _DESC_MARKER_SET:
            marker_sets.append(_read_marker_set_description(r))
        elif kind == _DESC_RIGID_BODY:
            rigid_bodies.append(_read_rigid_body_description(r, version))
        else:
            _skip_description(r, kind, version)
            skipped += 1
    if r.remaining:
        r.fail(f'{r.remaining} trailing bytes after {n} descriptions')
    return ModelDefinitions(tuple(marker_sets), tuple(rigid_bodies), skipped)
