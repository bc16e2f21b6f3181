"""Fast CDR encoding and decoding of the messages every tick carries. Pure (struct only).

``nav_msgs/Odometry`` carries two 36-double covariance arrays; rclpy spends
about 50 us converting and serialising one message and as much again to
deserialise it in every subscriber, per tick. The odometry is the one
500 Hz message that every node reads, so the simulator publishes bytes made
here and the nodes subscribe with ``raw=True`` and decode only the fields
they use. The bytes are the CDR (XCDR1, little endian) that rclpy would
send, with zeroed padding and zero covariances, so any ROS subscriber (or a
bag reader) sees an ordinary ``nav_msgs/Odometry``; the test checks this
against rclpy's own (de)serialisation.

The other messages of every tick are made here too, for the same reason
(rclpy's conversion of a typed message costs more than the message's whole
trip through the middleware, measured in bench/NOTES.md): ``/clock``
(:func:`encode_clock`), ``/quad/rotor_speeds`` (:func:`encode_joint_state`)
and ``/quad/wrench_cmd`` (:func:`encode_wrench_stamped`, read back by the
simulator with :func:`decode_wrench_stamped`), and the 100 Hz outputs of the
position controller and the estimator (:func:`encode_vector3_stamped`,
:func:`encode_quaternion_stamped`, :func:`encode_inertia_stamped`), which
their readers decode into views with the typed message's attribute names
(:func:`decode_vector3_stamped` and the like; rclpy takes 12-29 us to build
one of these messages in Python here). Their bytes are the ones an
rclpy publisher of the typed message puts on the wire (zeroed padding, no
trailing alignment: a bag recorded before this codec and one after are
byte-identical); ``rclpy.serialization.serialize_message`` may leave
uninitialised padding bytes and 4 trailing ones, which readers ignore.

Odometry layout (offsets after the 4-byte encapsulation header): header.stamp (int32
sec, uint32 nanosec), header.frame_id (uint32 length incl. NUL, chars),
child_frame_id (aligned 4), then 8-aligned doubles: pose.position (3),
pose.orientation (4), pose.covariance (36), twist.linear (3), twist.angular
(3), twist.covariance (36).
"""

from __future__ import annotations

import struct
from typing import NamedTuple

_ENCAPSULATION = b'\x00\x01\x00\x00'      # CDR, little endian
_STAMP = struct.Struct('<iI')
_LENGTH = struct.Struct('<I')
_POSE = struct.Struct('<7d')
_TWIST = struct.Struct('<6d')
_COVARIANCE_BYTES = 36 * 8
_VECTOR3_PAIR = struct.Struct('<6d')
_VECTOR3 = struct.Struct('<3d')
_QUATERNION = struct.Struct('<4d')
_INERTIA = struct.Struct('<10d')     # m, com (3), ixx, ixy, ixz, iyy, iyz, izz


class CdrError(ValueError):
    """Bytes that are not a well-formed message of the expected type."""


# Views of decoded messages: the fields of the rclpy message under the same
# attribute names, so that one validator (quad_common.conversions) reads a
# typed message or these; tuples, about a tenth of a typed message's cost.
class Time(NamedTuple):
    """``builtin_interfaces/Time``."""
    sec: int
    nanosec: int


class Header(NamedTuple):
    """``std_msgs/Header``."""
    stamp: Time
    frame_id: str


class Vector3(NamedTuple):
    """``geometry_msgs/Vector3``."""
    x: float
    y: float
    z: float


class Quaternion(NamedTuple):
    """``geometry_msgs/Quaternion``."""
    x: float
    y: float
    z: float
    w: float


class Inertia(NamedTuple):
    """``geometry_msgs/Inertia``."""
    m: float
    com: Vector3
    ixx: float
    ixy: float
    ixz: float
    iyy: float
    iyz: float
    izz: float


class Vector3StampedView(NamedTuple):
    """``geometry_msgs/Vector3Stamped`` as decoded by :func:`decode_vector3_stamped`."""
    header: Header
    vector: Vector3


class QuaternionStampedView(NamedTuple):
    """``geometry_msgs/QuaternionStamped`` (:func:`decode_quaternion_stamped`)."""
    header: Header
    quaternion: Quaternion


class InertiaStampedView(NamedTuple):
    """``geometry_msgs/InertiaStamped`` (:func:`decode_inertia_stamped`)."""
    header: Header
    inertia: Inertia


def _align(offset: int, size: int) -> int:
    return (offset + size - 1) // size * size


def _string(text: str) -> bytes:
    raw = text.encode('utf-8') + b'\x00'
    return _LENGTH.pack(len(raw)) + raw


def _check_encapsulation(data: bytes) -> None:
    if data[:2] != b'\x00\x01':
        raise CdrError(f'encapsulation {data[:4].hex()} is not little-endian CDR')


def _header(time_ns: int, frame_id: str) -> bytearray:
    """``std_msgs/Header`` (stamp, frame_id), the start of every stamped message's body."""
    sec, nanosec = divmod(int(time_ns), 1_000_000_000)
    return bytearray(_STAMP.pack(sec, nanosec)) + _string(frame_id)


def _pad(body: bytearray, size: int) -> None:
    body += b'\x00' * (_align(len(body), size) - len(body))


def stamp_ns_of(data: bytes) -> int:
    """``header.stamp`` (ns) of any serialized message whose first field is a Header."""
    if len(data) < 12:
        raise CdrError(f'{len(data)} bytes is too short for a stamped message')
    sec, nanosec = _STAMP.unpack_from(data, 4)
    return sec * 1_000_000_000 + nanosec


def encode_odometry(time_ns: int, frame_id: str, child_frame_id: str, position_m,
                    quaternion_xyzw, velocity_m_s, body_rates_rad_s) -> bytes:
    """Serialized ``nav_msgs/Odometry`` with zero covariances."""
    body = _header(time_ns, frame_id)
    _pad(body, 4)
    body += _string(child_frame_id)
    _pad(body, 8)
    body += _POSE.pack(*position_m, *quaternion_xyzw)
    body += bytes(_COVARIANCE_BYTES)
    body += _TWIST.pack(*velocity_m_s, *body_rates_rad_s)
    body += bytes(_COVARIANCE_BYTES)
    return _ENCAPSULATION + bytes(body)


def _read_string(data: bytes, offset: int) -> tuple[str, int]:
    offset = _align(offset, 4)
    (length,) = _LENGTH.unpack_from(data, 4 + offset)
    start = 4 + offset + 4
    if length == 0 or start + length > len(data):
        raise CdrError(f'string length {length} at offset {offset} runs past the end')
    return data[start:start + length - 1].decode('utf-8', 'replace'), offset + 4 + length


def decode_odometry(data: bytes):
    """(stamp_ns, frame_id, child_frame_id, position, quaternion, velocity, rates).

    Tuples of floats; the covariances are not read (nothing here uses them).
    Raises CdrError on bytes that are not an Odometry.
    """
    _check_encapsulation(data)
    try:
        sec, nanosec = _STAMP.unpack_from(data, 4)
        if sec < 0 or nanosec >= 1_000_000_000:
            raise CdrError(f'header.stamp is (sec {sec}, nanosec {nanosec}): sec must be >= 0 '
                           'and nanosec < 1e9')
        stamp_ns = sec * 1_000_000_000 + nanosec
        frame_id, offset = _read_string(data, 8)
        child_frame_id, offset = _read_string(data, offset)
        offset = _align(offset, 8)
        pose = _POSE.unpack_from(data, 4 + offset)
        twist = _TWIST.unpack_from(data, 4 + offset + _POSE.size + _COVARIANCE_BYTES)
    except struct.error as exc:
        raise CdrError(f'truncated Odometry ({len(data)} bytes): {exc}') from exc
    end = 4 + offset + _POSE.size + _TWIST.size + 2 * _COVARIANCE_BYTES
    if len(data) < end:
        raise CdrError(f'truncated Odometry: {len(data)} bytes, expected {end}')
    return (stamp_ns, frame_id, child_frame_id, pose[0:3], pose[3:7], twist[0:3],
            twist[3:6])


def encode_clock(time_ns: int) -> bytes:
    """Serialized ``rosgraph_msgs/Clock``."""
    sec, nanosec = divmod(int(time_ns), 1_000_000_000)
    return _ENCAPSULATION + _STAMP.pack(sec, nanosec)


def _stamped(time_ns: int, frame_id: str, layout: struct.Struct, values) -> bytes:
    """A Header, then doubles (8-aligned): every ``*Stamped`` message of doubles."""
    body = _header(time_ns, frame_id)
    _pad(body, 8)
    body += layout.pack(*values)
    return _ENCAPSULATION + bytes(body)


def encode_wrench_stamped(time_ns: int, frame_id: str, force, torque) -> bytes:
    """Serialized ``geometry_msgs/WrenchStamped``."""
    return _stamped(time_ns, frame_id, _VECTOR3_PAIR, (*force, *torque))


def _decode_stamped(data: bytes, layout: struct.Struct, what: str) -> tuple[Header, tuple]:
    """The Header and the doubles of a ``*Stamped`` message of doubles."""
    _check_encapsulation(data)
    try:
        sec, nanosec = _STAMP.unpack_from(data, 4)
        frame_id, offset = _read_string(data, 8)
        values = layout.unpack_from(data, 4 + _align(offset, 8))
    except struct.error as exc:
        raise CdrError(f'truncated {what} ({len(data)} bytes): {exc}') from exc
    return Header(Time(sec, nanosec), frame_id), values


def decode_vector3_stamped(data: bytes) -> Vector3StampedView:
    """A serialized ``geometry_msgs/Vector3Stamped``; CdrError if it is not one."""
    header, values = _decode_stamped(data, _VECTOR3, 'Vector3Stamped')
    return Vector3StampedView(header, Vector3(*values))


def decode_quaternion_stamped(data: bytes) -> QuaternionStampedView:
    """A serialized ``geometry_msgs/QuaternionStamped``; CdrError if it is not one."""
    header, values = _decode_stamped(data, _QUATERNION, 'QuaternionStamped')
    return QuaternionStampedView(header, Quaternion(*values))


def decode_inertia_stamped(data: bytes) -> InertiaStampedView:
    """A serialized ``geometry_msgs/InertiaStamped``; CdrError if it is not one."""
    header, values = _decode_stamped(data, _INERTIA, 'InertiaStamped')
    return InertiaStampedView(header, Inertia(values[0], Vector3(*values[1:4]), *values[4:]))


def encode_vector3_stamped(time_ns: int, frame_id: str, xyz) -> bytes:
    """Serialized ``geometry_msgs/Vector3Stamped``."""
    return _stamped(time_ns, frame_id, _VECTOR3, xyz)


def encode_quaternion_stamped(time_ns: int, frame_id: str, xyzw) -> bytes:
    """Serialized ``geometry_msgs/QuaternionStamped`` ((x, y, z, w))."""
    return _stamped(time_ns, frame_id, _QUATERNION, xyzw)


def encode_inertia_stamped(time_ns: int, frame_id: str, mass_kg: float, com_m,
                           inertia_kg_m2) -> bytes:
    """Serialized ``geometry_msgs/InertiaStamped``; ``inertia_kg_m2`` is
    (ixx, ixy, ixz, iyy, iyz, izz)."""
    return _stamped(time_ns, frame_id, _INERTIA, (mass_kg, *com_m, *inertia_kg_m2))


def decode_wrench_stamped(data: bytes):
    """(sec, nanosec, frame_id, force, torque) of a serialized ``WrenchStamped``.

    The stamp is returned as its two fields, for the caller's own stamp
    check. Raises CdrError on bytes that are not a WrenchStamped.
    """
    header, values = _decode_stamped(data, _VECTOR3_PAIR, 'WrenchStamped')
    return header.stamp.sec, header.stamp.nanosec, header.frame_id, values[0:3], values[3:6]


def _double_sequence(body: bytearray, values) -> None:
    _pad(body, 4)
    body += _LENGTH.pack(len(values))
    if values:
        _pad(body, 8)
        body += struct.pack(f'<{len(values)}d', *values)


def encode_joint_state(time_ns: int, frame_id: str, names, position, velocity,
                       effort) -> bytes:
    """Serialized ``sensor_msgs/JointState``."""
    body = _header(time_ns, frame_id)
    _pad(body, 4)
    body += _LENGTH.pack(len(names))
    for name in names:
        _pad(body, 4)
        body += _string(name)
    for values in (position, velocity, effort):
        _double_sequence(body, values)
    return _ENCAPSULATION + bytes(body)
