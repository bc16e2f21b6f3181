"""Message <-> plain-number conversions for the contract topics.

The one module that touches message fields, so that node callbacks stay free
of field arithmetic and the pure cores never see a message. Every ``*_from_msg``
function validates what it reads and raises :class:`InvalidMessage`, whose
text names the field and value, so that a node can log one precise line and
refuse the message. A ``*_from_msg`` reads attributes only, so it takes the
rclpy message or its :mod:`quad_common.cdr` view alike (the 100 Hz inputs
arrive raw and are decoded there, ``TickedNode.add_input(decode=...)``).
"""

from __future__ import annotations

import math
from typing import Iterable, Sequence

from builtin_interfaces.msg import Time
from geometry_msgs.msg import (InertiaStamped, PoseStamped, QuaternionStamped,
                               Vector3Stamped, WrenchStamped)
from nav_msgs.msg import Odometry
from rosgraph_msgs.msg import Clock
from sensor_msgs.msg import JointState

from quad_common.cdr import (CdrError, decode_odometry, decode_wrench_stamped, encode_clock,
                             encode_inertia_stamped, encode_joint_state, encode_odometry,
                             encode_quaternion_stamped, encode_vector3_stamped,
                             encode_wrench_stamped)
from quad_common.limits import InputLimits, norm_beyond
from quad_common.rotations import NotUnitQuaternion, unit_quaternion
from quad_common import state
from quad_common.topics import BODY_FRAME, ROTOR_JOINT_NAMES, WORLD_FRAME


class InvalidMessage(ValueError):
    """A received message is malformed: non-finite, out of range, wrong frame."""


# -- time ------------------------------------------------------------------
def stamp_to_ns(stamp: Time) -> int:
    """builtin_interfaces/Time -> integer nanoseconds."""
    return stamp.sec * 1_000_000_000 + stamp.nanosec


def received_stamp_ns(stamp: Time, field: str = 'header.stamp') -> int:
    """Integer nanoseconds of a received stamp; InvalidMessage unless well-formed.

    builtin_interfaces/Time counts ``sec`` >= 0 here (simulation and ROS
    time both start at or after 0) and ``nanosec`` in [0, 1e9).
    """
    return stamp_fields_ns(stamp.sec, stamp.nanosec, field)


def stamp_fields_ns(sec: int, nanosec: int, field: str = 'header.stamp') -> int:
    """:func:`received_stamp_ns` of a stamp given as its two fields (decoded bytes)."""
    if sec < 0:
        raise InvalidMessage(f'{field}.sec is {sec} (must be >= 0)')
    if nanosec >= 1_000_000_000:
        raise InvalidMessage(f'{field}.nanosec is {nanosec} (must be < 1e9)')
    return sec * 1_000_000_000 + nanosec


def ns_to_stamp(time_ns: int) -> Time:
    """Integer nanoseconds (>= 0) -> builtin_interfaces/Time."""
    sec, nanosec = divmod(int(time_ns), 1_000_000_000)
    return Time(sec=sec, nanosec=nanosec)


def clock_msg(time_ns: int) -> Clock:
    """rosgraph_msgs/Clock at ``time_ns``."""
    return Clock(clock=ns_to_stamp(time_ns))


def clock_bytes(time_ns: int) -> bytes:
    """Serialized :func:`clock_msg` (published every tick), fast (:mod:`quad_common.cdr`)."""
    return encode_clock(time_ns)


# -- checks ----------------------------------------------------------------
def require_finite(field: str, values: Iterable[float]) -> tuple[float, ...]:
    """Return ``values`` as floats, or raise InvalidMessage naming the field."""
    values = tuple(float(v) for v in values)
    for i, v in enumerate(values):
        if not math.isfinite(v):
            suffix = f'[{i}]' if len(values) > 1 else ''
            raise InvalidMessage(f'{field}{suffix} is {v} (must be finite)')
    return values


def require_frame(field: str, frame_id: str, expected: Sequence[str]) -> None:
    """Raise InvalidMessage unless ``frame_id`` is one of ``expected``.

    An empty frame_id is accepted as the contract's frame (a message typed in
    a terminal often leaves it out).
    """
    if frame_id and frame_id not in expected:
        raise InvalidMessage(f'{field} is {frame_id!r} (expected {" or ".join(expected)})')


def require_within(field: str, values: Sequence[float], limit: float, unit: str) -> None:
    """Raise InvalidMessage unless every |value| is at most ``limit`` (plausibility)."""
    for i, v in enumerate(values):
        if not abs(v) <= limit:
            suffix = f'[{i}]' if len(values) > 1 else ''
            raise InvalidMessage(f'{field}{suffix} is {v:g} {unit} (beyond the plausible '
                                 f'+-{limit:g} {unit})')


def require_norm_within(field: str, values: Sequence[float], limit: float, unit: str) -> None:
    """Raise InvalidMessage unless the Euclidean norm of ``values`` is at most ``limit``."""
    problem = norm_beyond(field, values, limit, unit)
    if problem is not None:
        raise InvalidMessage(problem)


def _xyz(v) -> tuple[float, float, float]:
    return (v.x, v.y, v.z)


def _xyzw(q) -> tuple[float, float, float, float]:
    return (q.x, q.y, q.z, q.w)


def _unit_quaternion(field: str, q) -> tuple[float, float, float, float]:
    try:
        return unit_quaternion(_xyzw(q), field)
    except NotUnitQuaternion as exc:
        raise InvalidMessage(str(exc)) from exc


# -- odometry --------------------------------------------------------------
def odometry_msg(time_ns: int, position_m, quaternion_xyzw, velocity_body_m_s,
                 body_rates_rad_s) -> Odometry:
    """nav_msgs/Odometry: pose in ``world``, twist in ``base_link`` (REP 105)."""
    msg = Odometry()
    msg.header.stamp = ns_to_stamp(time_ns)
    msg.header.frame_id = WORLD_FRAME
    msg.child_frame_id = BODY_FRAME
    p, q = msg.pose.pose.position, msg.pose.pose.orientation
    p.x, p.y, p.z = (float(c) for c in position_m)
    q.x, q.y, q.z, q.w = (float(c) for c in quaternion_xyzw)
    v, w = msg.twist.twist.linear, msg.twist.twist.angular
    v.x, v.y, v.z = (float(c) for c in velocity_body_m_s)
    w.x, w.y, w.z = (float(c) for c in body_rates_rad_s)
    return msg


def _validated_odometry(frame_id: str, child_frame_id: str, position, quaternion, velocity,
                        rates, limits: InputLimits | None) -> state.Odometry:
    require_frame('header.frame_id', frame_id, (WORLD_FRAME,))
    require_frame('child_frame_id', child_frame_id, (BODY_FRAME,))
    position = require_finite('pose.pose.position', position)
    try:
        quaternion = unit_quaternion(quaternion, 'pose.pose.orientation')
    except NotUnitQuaternion as exc:
        raise InvalidMessage(str(exc)) from exc
    velocity = require_finite('twist.twist.linear', velocity)
    rates = require_finite('twist.twist.angular', rates)
    if limits is not None:
        require_within('pose.pose.position', position, limits.max_abs_position_m, 'm')
        require_norm_within('twist.twist.linear', velocity, limits.max_speed_m_s, 'm/s')
        require_within('twist.twist.angular', rates, limits.max_body_rate_rad_s, 'rad/s')
    return state.Odometry(position, quaternion, velocity, rates)


def odometry_from_msg(msg: Odometry, limits: InputLimits | None = None) -> state.Odometry:
    """Validated :class:`~quad_common.state.Odometry` of a nav_msgs/Odometry.

    Position is in ``world``; velocity and body rates in ``base_link``. With
    ``limits`` (what a node passes), a state no flight can have (position,
    speed or body rate beyond :class:`~quad_common.limits.InputLimits`) is
    refused too; without, only finiteness, frames and the unit quaternion
    are checked (reading a recorded bag, whatever it holds).
    """
    return _validated_odometry(msg.header.frame_id, msg.child_frame_id,
                               _xyz(msg.pose.pose.position), _xyzw(msg.pose.pose.orientation),
                               _xyz(msg.twist.twist.linear), _xyz(msg.twist.twist.angular),
                               limits)


def odometry_bytes(time_ns: int, position_m, quaternion_xyzw, velocity_body_m_s,
                   body_rates_rad_s) -> bytes:
    """Serialized ``/quad/odom`` (what :func:`odometry_msg` would publish), fast."""
    return encode_odometry(time_ns, WORLD_FRAME, BODY_FRAME, position_m, quaternion_xyzw,
                           velocity_body_m_s, body_rates_rad_s)


def odometry_from_bytes(data: bytes,
                        limits: InputLimits | None = None) -> tuple[int, state.Odometry]:
    """(stamp_ns, validated :class:`~quad_common.state.Odometry`) from ``/quad/odom`` bytes.

    The same checks and the same numbers as :func:`odometry_from_msg`.
    """
    try:
        stamp_ns, frame_id, child, position, quaternion, velocity, rates = \
            decode_odometry(data)
    except CdrError as exc:
        raise InvalidMessage(str(exc)) from exc
    return stamp_ns, _validated_odometry(frame_id, child, position, quaternion, velocity,
                                         rates, limits)


# -- wrench ----------------------------------------------------------------
def wrench_msg(time_ns: int, frame_id: str, force_n, torque_n_m) -> WrenchStamped:
    """geometry_msgs/WrenchStamped."""
    msg = WrenchStamped()
    msg.header.stamp = ns_to_stamp(time_ns)
    msg.header.frame_id = frame_id
    f, t = msg.wrench.force, msg.wrench.torque
    f.x, f.y, f.z = (float(c) for c in force_n)
    t.x, t.y, t.z = (float(c) for c in torque_n_m)
    return msg


def wrench_command_msg(time_ns: int, u) -> WrenchStamped:
    """Attitude controller output: force (0, 0, U1), torques (U2, U3, U4), ``base_link``."""
    return wrench_msg(time_ns, BODY_FRAME, (0.0, 0.0, u[0]), (u[1], u[2], u[3]))


def wrench_command_bytes(time_ns: int, u) -> bytes:
    """Serialized :func:`wrench_command_msg` (500 Hz), fast (:mod:`quad_common.cdr`)."""
    return encode_wrench_stamped(time_ns, BODY_FRAME, (0.0, 0.0, float(u[0])),
                                 (float(u[1]), float(u[2]), float(u[3])))


def wrench_command_from_bytes(data: bytes, limits: InputLimits | None = None
                              ) -> tuple[int, tuple[float, float, float, float]]:
    """(stamp_ns, command) from ``/quad/wrench_cmd`` bytes: the checks and numbers of
    :func:`received_stamp_ns` and :func:`wrench_command_from_msg`."""
    try:
        sec, nanosec, frame_id, force, torque = decode_wrench_stamped(data)
    except CdrError as exc:
        raise InvalidMessage(str(exc)) from exc
    return (stamp_fields_ns(sec, nanosec),
            _validated_wrench_command(frame_id, force, torque, limits))


def wrench_command_from_msg(msg: WrenchStamped, limits: InputLimits | None = None
                            ) -> tuple[float, float, float, float]:
    """Validated (U1 N, U2, U3, U4 N m) from a ``/quad/wrench_cmd`` message.

    The contract's force is (0, 0, U1) in ``base_link``: lateral force
    components cannot be produced by rotors and are refused, and so is a
    collective thrust outside [0, ``limits.max_thrust_n``] (N; the vehicle's
    4 b Omega_max^2) or a torque beyond what the rotors can produce
    (``limits.max_torque_n_m``). Within those, the mixer saturates per rotor
    (counted by the simulator as saturated ticks). Without ``limits`` only
    U1 >= 0 is required of the numbers (reading a bag).
    """
    return _validated_wrench_command(msg.header.frame_id, _xyz(msg.wrench.force),
                                     _xyz(msg.wrench.torque), limits)


def _validated_wrench_command(frame_id: str, force, torque, limits: InputLimits | None
                              ) -> tuple[float, float, float, float]:
    max_thrust_n = math.inf if limits is None else limits.max_thrust_n
    max_torque_n_m = (math.inf,) * 3 if limits is None else limits.max_torque_n_m
    require_frame('header.frame_id', frame_id, (BODY_FRAME,))
    fx, fy, fz = require_finite('wrench.force', force)
    torque = require_finite('wrench.torque', torque)
    if fx != 0.0 or fy != 0.0:
        raise InvalidMessage(f'wrench.force is ({fx}, {fy}, {fz}): rotors give thrust along '
                             'base_link z only, x and y must be 0')
    if not 0.0 <= fz <= max_thrust_n:
        raise InvalidMessage(f'wrench.force.z is {fz} N (collective thrust must be in '
                             f'[0, {max_thrust_n:.1f}])')
    for axis, value, limit in zip('xyz', torque, max_torque_n_m):
        if not abs(value) <= limit:
            raise InvalidMessage(f'wrench.torque.{axis} is {value:g} N m (the rotors produce '
                                 f'at most +-{limit:.3g})')
    return (fz,) + torque


def force_from_msg(msg: WrenchStamped, max_norm_n: float) -> tuple[float, float, float]:
    """Validated world-frame force (N) of a disturbance event."""
    require_frame('header.frame_id', msg.header.frame_id, (WORLD_FRAME,))
    force = require_finite('wrench.force', _xyz(msg.wrench.force))
    norm = math.sqrt(sum(c * c for c in force))
    if norm > max_norm_n:
        raise InvalidMessage(f'wrench.force has magnitude {norm:.6g} N '
                             f'(limit {max_norm_n:g} N)')
    torque = require_finite('wrench.torque', _xyz(msg.wrench.torque))
    if any(torque):
        raise InvalidMessage(f'wrench.torque is {torque}: only force disturbances '
                             'are modelled, torque must be 0')
    return force


# -- mass ------------------------------------------------------------------
def inertia_msg(time_ns: int, frame_id: str, mass_kg: float, com_m=(0.0, 0.0, 0.0),
                inertia_kg_m2=(0.0, 0.0, 0.0)) -> InertiaStamped:
    """geometry_msgs/InertiaStamped carrying a mass (and principal inertia)."""
    msg = InertiaStamped()
    msg.header.stamp = ns_to_stamp(time_ns)
    msg.header.frame_id = frame_id
    msg.inertia.m = float(mass_kg)
    msg.inertia.com.x, msg.inertia.com.y, msg.inertia.com.z = (float(c) for c in com_m)
    msg.inertia.ixx, msg.inertia.iyy, msg.inertia.izz = (float(c) for c in inertia_kg_m2)
    return msg


def inertia_bytes(time_ns: int, frame_id: str, mass_kg: float) -> bytes:
    """Serialized :func:`inertia_msg` of a point mass (100 Hz), fast (:mod:`quad_common.cdr`)."""
    return encode_inertia_stamped(time_ns, frame_id, float(mass_kg), (0.0, 0.0, 0.0),
                                  (0.0,) * 6)


def mass_in_range(field: str, mass_kg: float, low_kg: float, high_kg: float) -> float:
    """Return ``mass_kg`` or raise InvalidMessage unless it lies in [low_kg, high_kg]."""
    if not low_kg <= mass_kg <= high_kg:
        raise InvalidMessage(f'{field} is {mass_kg} kg (must be in [{low_kg:g}, {high_kg:g}])')
    return mass_kg


def mass_from_msg(msg: InertiaStamped) -> float:
    """Validated mass (kg) of an InertiaStamped; finite and > 0 is checked here."""
    (mass,) = require_finite('inertia.m', (msg.inertia.m,))
    if mass < 0.0:
        raise InvalidMessage(f'inertia.m is {mass} (must be >= 0)')
    require_finite('inertia.com', _xyz(msg.inertia.com))
    require_finite('inertia.i*', (msg.inertia.ixx, msg.inertia.ixy, msg.inertia.ixz,
                                  msg.inertia.iyy, msg.inertia.iyz, msg.inertia.izz))
    return mass


def mass_estimate_from_msg(msg: InertiaStamped, low_kg: float, high_kg: float) -> float:
    """Validated m_hat (kg) of a ``/quad/mass_estimate`` in ``base_link``.

    The estimate must lie in [``low_kg``, ``high_kg``]: the vehicle's airframe
    and maximum take-off mass, the bounds the estimator projects onto.
    """
    require_frame('header.frame_id', msg.header.frame_id, (BODY_FRAME,))
    return mass_in_range('inertia.m', mass_from_msg(msg), low_kg, high_kg)


# -- vectors and attitude --------------------------------------------------
def vector3_msg(time_ns: int, frame_id: str, xyz) -> Vector3Stamped:
    """geometry_msgs/Vector3Stamped."""
    msg = Vector3Stamped()
    msg.header.stamp = ns_to_stamp(time_ns)
    msg.header.frame_id = frame_id
    msg.vector.x, msg.vector.y, msg.vector.z = (float(c) for c in xyz)
    return msg


def vector3_bytes(time_ns: int, frame_id: str, xyz) -> bytes:
    """Serialized :func:`vector3_msg` (100 Hz outputs), fast (:mod:`quad_common.cdr`)."""
    return encode_vector3_stamped(time_ns, frame_id, xyz)   # struct packs any number


def vector3_from_msg(msg: Vector3Stamped, frames: Sequence[str]) -> tuple[float, float, float]:
    """Validated vector of a Vector3Stamped in one of ``frames``."""
    require_frame('header.frame_id', msg.header.frame_id, frames)
    return require_finite('vector', _xyz(msg.vector))


def quaternion_msg(time_ns: int, frame_id: str, quaternion_xyzw) -> QuaternionStamped:
    """geometry_msgs/QuaternionStamped."""
    msg = QuaternionStamped()
    msg.header.stamp = ns_to_stamp(time_ns)
    msg.header.frame_id = frame_id
    q = msg.quaternion
    q.x, q.y, q.z, q.w = (float(c) for c in quaternion_xyzw)
    return msg


def quaternion_bytes(time_ns: int, frame_id: str, quaternion_xyzw) -> bytes:
    """Serialized :func:`quaternion_msg` (100 Hz), fast (:mod:`quad_common.cdr`)."""
    return encode_quaternion_stamped(time_ns, frame_id, quaternion_xyzw)


def quaternion_from_msg(msg: QuaternionStamped) -> tuple[float, float, float, float]:
    """Validated unit quaternion (x, y, z, w) of an attitude setpoint in ``world``.

    A zero or non-unit quaternion (norm off by more than 1e-3) is refused.
    """
    require_frame('header.frame_id', msg.header.frame_id, (WORLD_FRAME,))
    return _unit_quaternion('quaternion', msg.quaternion)


def thrust_setpoint_from_msg(msg: Vector3Stamped, max_thrust_n: float) -> float:
    """Validated collective thrust U1 (N) of a ``/quad/thrust_setpoint`` in ``base_link``.

    The vector must be (0, 0, U1) with U1 in [0, ``max_thrust_n``] (N).
    """
    x, y, thrust = vector3_from_msg(msg, (BODY_FRAME,))
    if x != 0.0 or y != 0.0:
        raise InvalidMessage(f'vector is ({x}, {y}, {thrust}): thrust is along '
                             'base_link z, x and y must be 0')
    if not 0.0 <= thrust <= max_thrust_n:
        raise InvalidMessage(f'vector.z is {thrust} N (must be in [0, {max_thrust_n:.1f}])')
    return thrust


def pose_from_msg(msg: PoseStamped):
    """Validated (position_m, quaternion_xyzw) of a pose setpoint in ``world``."""
    require_frame('header.frame_id', msg.header.frame_id, (WORLD_FRAME,))
    position = require_finite('pose.position', _xyz(msg.pose.position))
    q = msg.pose.orientation
    if (q.x, q.y, q.z, q.w) == (0.0, 0.0, 0.0, 0.0):
        quaternion = (0.0, 0.0, 0.0, 1.0)   # an all-zero orientation means "yaw 0"
    else:
        quaternion = _unit_quaternion('pose.orientation', q)
    return position, quaternion


# -- rotors ----------------------------------------------------------------
def rotor_speeds_msg(time_ns: int, speeds_rad_s) -> JointState:
    """sensor_msgs/JointState with Omega_1..4 in the velocity field, rad/s."""
    msg = JointState()
    msg.header.stamp = ns_to_stamp(time_ns)
    msg.header.frame_id = BODY_FRAME
    msg.name = list(ROTOR_JOINT_NAMES)
    msg.velocity = [float(s) for s in speeds_rad_s]
    return msg


def rotor_speeds_bytes(time_ns: int, speeds_rad_s) -> bytes:
    """Serialized :func:`rotor_speeds_msg`, fast (:mod:`quad_common.cdr`)."""
    return encode_joint_state(time_ns, BODY_FRAME, ROTOR_JOINT_NAMES, (),
                              [float(s) for s in speeds_rad_s], ())


# -- payload events --------------------------------------------------------
def payload_drop_msg(time_ns: int, mass_kg: float) -> InertiaStamped:
    """``/quad/payload/drop``: release ``mass_kg`` at ``time_ns`` (point mass at the CoM)."""
    return inertia_msg(time_ns, BODY_FRAME, mass_kg)


def payload_drop_from_msg(msg: InertiaStamped, max_mass_kg: float = math.inf) -> float:
    """Validated released mass (kg) of a drop event in ``base_link``.

    The mass must be in (0, ``max_mass_kg``] (kg; the vehicle's largest
    payload); a drop larger than the payload still on board is refused when
    it is applied (the simulator knows what is left then).
    """
    require_frame('header.frame_id', msg.header.frame_id, (BODY_FRAME,))
    mass = mass_from_msg(msg)
    if mass <= 0.0:
        raise InvalidMessage(f'inertia.m is {mass} (a drop must release > 0 kg)')
    if mass > max_mass_kg:
        raise InvalidMessage(f'inertia.m is {mass} kg (more than the vehicle\'s whole '
                             f'payload, {max_mass_kg:g} kg)')
    return mass


def payload_flow_msg(time_ns: int, points_s_kg_s: Sequence[tuple[float, float]]):
    """``/quad/payload/flow``: rate profile [(time_from_start_s, rate_kg_s), ...].

    Joint ``payload_flow``; each point's ``positions[0]`` is the release rate
    in kg/s, linear between points, held after the last.
    """
    from builtin_interfaces.msg import Duration
    from trajectory_msgs.msg import JointTrajectory, JointTrajectoryPoint

    from quad_common.topics import PAYLOAD_FLOW_JOINT
    msg = JointTrajectory()
    msg.header.stamp = ns_to_stamp(time_ns)
    msg.joint_names = [PAYLOAD_FLOW_JOINT]
    for time_s, rate in points_s_kg_s:
        sec, nanosec = divmod(int(round(time_s * 1e9)), 1_000_000_000)
        msg.points.append(JointTrajectoryPoint(
            positions=[float(rate)], time_from_start=Duration(sec=sec, nanosec=nanosec)))
    return msg


def payload_flow_from_msg(msg, max_rate_kg_s: float) -> list[tuple[float, float]]:
    """Validated flow profile [(time_from_start_s, rate_kg_s), ...] of a flow event."""
    from quad_common.topics import PAYLOAD_FLOW_JOINT
    if list(msg.joint_names) != [PAYLOAD_FLOW_JOINT]:
        raise InvalidMessage(f'joint_names is {list(msg.joint_names)} '
                             f'(expected [{PAYLOAD_FLOW_JOINT!r}])')
    if not msg.points:
        raise InvalidMessage('points is empty (need at least one rate point)')
    profile = []
    for i, point in enumerate(msg.points):
        if len(point.positions) != 1:
            raise InvalidMessage(f'points[{i}].positions has {len(point.positions)} values '
                                 '(expected 1: the rate in kg/s)')
        (rate,) = require_finite(f'points[{i}].positions[0]', point.positions)
        if not 0.0 <= rate <= max_rate_kg_s:
            raise InvalidMessage(f'points[{i}].positions[0] is {rate} kg/s '
                                 f'(must be in [0, {max_rate_kg_s:g}])')
        time_s = point.time_from_start.sec + point.time_from_start.nanosec * 1e-9
        if time_s < 0.0:
            raise InvalidMessage(f'points[{i}].time_from_start is {time_s} s (must be >= 0)')
        if profile and time_s <= profile[-1][0]:
            raise InvalidMessage(f'points[{i}].time_from_start is {time_s} s '
                                 '(times must increase)')
        profile.append((time_s, rate))
    return profile


# -- setpoints -------------------------------------------------------------
def pose_setpoint_msg(time_ns: int, position_m, yaw_rad: float = 0.0) -> PoseStamped:
    """``/quad/setpoint/pose``: go to ``position_m`` (world) with ``yaw_rad`` from ``time_ns``."""
    from quad_common.rotations import euler_to_quaternion
    msg = PoseStamped()
    msg.header.stamp = ns_to_stamp(time_ns)
    msg.header.frame_id = WORLD_FRAME
    p, q = msg.pose.position, msg.pose.orientation
    p.x, p.y, p.z = (float(c) for c in position_m)
    q.x, q.y, q.z, q.w = euler_to_quaternion(0.0, 0.0, yaw_rad)
    return msg


def trajectory_setpoint_msg(time_ns: int, points):
    """``/quad/setpoint/trajectory`` starting at ``time_ns``.

    ``points`` have ``time_from_start_s``, ``position_m``, ``velocity_m_s``,
    ``acceleration_m_s2`` and ``yaw_rad`` (world frame); each becomes one
    MultiDOFJointTrajectoryPoint of the single joint ``base_link`` with
    transforms[0] (translation, yaw rotation), velocities[0].linear and
    accelerations[0].linear.
    """
    from builtin_interfaces.msg import Duration
    from geometry_msgs.msg import Transform, Twist
    from trajectory_msgs.msg import MultiDOFJointTrajectory, MultiDOFJointTrajectoryPoint

    from quad_common.rotations import euler_to_quaternion
    msg = MultiDOFJointTrajectory()
    msg.header.stamp = ns_to_stamp(time_ns)
    msg.header.frame_id = WORLD_FRAME
    msg.joint_names = [BODY_FRAME]
    for point in points:
        transform, velocity, acceleration = Transform(), Twist(), Twist()
        t = transform.translation
        t.x, t.y, t.z = (float(c) for c in point.position_m)
        r = transform.rotation
        r.x, r.y, r.z, r.w = euler_to_quaternion(0.0, 0.0, point.yaw_rad)
        velocity.linear.x, velocity.linear.y, velocity.linear.z = (
            float(c) for c in point.velocity_m_s)
        acceleration.linear.x, acceleration.linear.y, acceleration.linear.z = (
            float(c) for c in point.acceleration_m_s2)
        sec, nanosec = divmod(int(round(point.time_from_start_s * 1e9)), 1_000_000_000)
        msg.points.append(MultiDOFJointTrajectoryPoint(
            transforms=[transform], velocities=[velocity], accelerations=[acceleration],
            time_from_start=Duration(sec=sec, nanosec=nanosec)))
    return msg
