"""Hostile input: seeded messages that every node must refuse.

:class:`HostileMessages` makes, for each input topic of each node, messages
in which one field or several at once are invalid (NaN, +-inf, huge finite
values, wrong frames, empty or duplicated joint names, zero and non-unit
quaternions, masses, forces, torques and rates beyond the vehicle's limits,
setpoints outside the flight box), the other fields plausible (subnormals
included), stamped at, just before or just after the current tick, at zero
or far in the future; or valid but for a malformed stamp, or (streams)
stamped seconds to days ahead. Every message it makes is invalid by construction:
a lockstep run that refuses all of them flies exactly as a clean one (the
fuzz system test's oracle, ``test/test_fuzz.py``).

The limits the invalid values exceed are the nodes' own
(:class:`quad_common.limits.InputLimits`, the vehicle, the simulator's event
limits, the position controller's flight box), so the fuzzer tracks them
when they change. Pure apart from the message classes: no rclpy.
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from typing import Callable

import numpy as np
from builtin_interfaces.msg import Duration, Time
from geometry_msgs.msg import (InertiaStamped, PoseStamped, QuaternionStamped, Transform,
                               Twist, Vector3Stamped, WrenchStamped)
from nav_msgs.msg import Odometry
from trajectory_msgs.msg import (JointTrajectory, JointTrajectoryPoint, MultiDOFJointTrajectory,
                                 MultiDOFJointTrajectoryPoint)

from quad_common import topics
from quad_common.config import VehicleParams
from quad_common.limits import MAX_ACCELERATION_M_S2, InputLimits

NAN, INF = math.nan, math.inf
#: Values no bounded field accepts.
NON_FINITE = (NAN, INF, -INF)
HUGE = (1e300, -1e300, 1.7976931348623157e308, -1.7976931348623157e308)
#: Plausible values that stress a parser's arithmetic (valid wherever 0 is).
TINY = (5e-324, -5e-324, 2.2250738585072014e-308, -0.0)


@dataclass(frozen=True)
class EventLimits:
    """The limits of the simulator's and position controller's event inputs.

    Attributes
    ----------
    max_disturbance_force_n : float, N
        ``quad_sim_node``'s ``limits.max_disturbance_force_n``.
    max_flow_rate_kg_s : float, kg/s
        ``quad_sim_node``'s ``limits.max_flow_rate_kg_s``.
    flight_box : ((lo, hi), (lo, hi), (lo, hi)), m
        The position controller's flight box.
    """

    max_disturbance_force_n: float = 500.0
    max_flow_rate_kg_s: float = 5.0
    flight_box: tuple = ((-50.0, 50.0), (-50.0, 50.0), (0.0, 30.0))


#: The input topics fuzzed, each with the nodes (of a ``fo_ib`` run with the
#: Lyapunov estimator) that subscribe it.
INPUT_TOPICS: dict[str, tuple[str, ...]] = {
    topics.ODOM: ('position_controller', 'attitude_controller', 'mass_estimator'),
    topics.MASS_ESTIMATE: ('position_controller', 'attitude_controller'),
    topics.ATTITUDE_SETPOINT: ('attitude_controller',),
    topics.THRUST_SETPOINT: ('attitude_controller',),
    topics.POSITION_CTRL_ALTITUDE_TERMS: ('mass_estimator',),
    topics.WRENCH_CMD: ('quad_sim',),
    topics.PAYLOAD_DROP: ('quad_sim',),
    topics.PAYLOAD_FLOW: ('quad_sim',),
    topics.DISTURBANCE_FORCE: ('quad_sim',),
    topics.SETPOINT_POSE: ('position_controller',),
    topics.SETPOINT_TRAJECTORY: ('position_controller',),
}

#: The message type of each fuzzed topic.
MESSAGE_TYPES = {
    topics.ODOM: Odometry, topics.MASS_ESTIMATE: InertiaStamped,
    topics.ATTITUDE_SETPOINT: QuaternionStamped, topics.THRUST_SETPOINT: Vector3Stamped,
    topics.POSITION_CTRL_ALTITUDE_TERMS: Vector3Stamped, topics.WRENCH_CMD: WrenchStamped,
    topics.PAYLOAD_DROP: InertiaStamped, topics.PAYLOAD_FLOW: JointTrajectory,
    topics.DISTURBANCE_FORCE: WrenchStamped, topics.SETPOINT_POSE: PoseStamped,
    topics.SETPOINT_TRAJECTORY: MultiDOFJointTrajectory,
}

#: Stream topics: their consumers gate them by stamp (quad_common.lockstep).
STREAM_TOPICS = tuple(t for t in INPUT_TOPICS if t not in topics.EVENT_TOPICS)


def _time(stamp_ns: int) -> Time:
    sec, nanosec = divmod(int(stamp_ns), 1_000_000_000)
    return Time(sec=min(sec, 2**31 - 1), nanosec=nanosec)


def _duration(seconds: float) -> Duration:
    sec, nanosec = divmod(int(round(seconds * 1e9)), 1_000_000_000)
    return Duration(sec=sec, nanosec=nanosec)


class HostileMessages:
    """Seeded generator of invalid messages for the contract's input topics.

    Parameters
    ----------
    seed : int
        The run of messages depends on nothing else (and the call sequence).
    vehicle : VehicleParams
        For the plausibility limits and the payload.
    events : EventLimits
        The event topics' limits and the flight box.
    tick_ns : int
        The schedule's tick, for stamps just before and after a tick.
    """

    def __init__(self, seed: int, vehicle: VehicleParams, events: EventLimits = EventLimits(),
                 tick_ns: int = 2_000_000):
        self.rng = np.random.default_rng(seed)
        self.vehicle = vehicle
        self.limits = InputLimits.for_vehicle(vehicle)
        self.events = events
        self.tick_ns = tick_ns
        self._spoil = True          # False: build a valid body (the stamp is the bad field)
        self._builders: dict[str, Callable[[int], tuple[object, tuple[str, ...]]]] = {
            topics.ODOM: self._odometry, topics.MASS_ESTIMATE: self._mass_estimate,
            topics.ATTITUDE_SETPOINT: self._attitude, topics.THRUST_SETPOINT: self._thrust,
            topics.POSITION_CTRL_ALTITUDE_TERMS: self._terms, topics.WRENCH_CMD: self._wrench,
            topics.PAYLOAD_DROP: self._drop, topics.PAYLOAD_FLOW: self._flow,
            topics.DISTURBANCE_FORCE: self._disturbance, topics.SETPOINT_POSE: self._pose,
            topics.SETPOINT_TRAJECTORY: self._trajectory,
        }

    # -- public -----------------------------------------------------------
    def message(self, topic: str, now_ns: int):
        """(message, names of the fields made invalid) for ``topic`` near ``now_ns``.

        Most messages have one or more invalid fields; some are valid but for
        a malformed stamp (negative ``sec``, ``nanosec`` >= 1e9), and on a
        stream topic some are valid but stamped seconds to days ahead of the
        run (beyond :data:`~quad_common.limits.MAX_STREAM_LEAD_S`).
        """
        build = self._builders[topic]
        kind = self.rng.random()
        if kind < 0.1 or (kind < 0.2 and topic in STREAM_TOPICS):
            self._spoil = False
            try:
                if kind < 0.1:
                    msg, _ = build(now_ns)
                    if self.rng.random() < 0.5:
                        msg.header.stamp = Time(sec=-int(self.rng.integers(1, 2**31)),
                                                nanosec=0)
                    else:
                        msg.header.stamp = Time(sec=now_ns // 1_000_000_000, nanosec=int(
                            self.rng.integers(1_000_000_000, 2**32)))
                    return msg, ('header.stamp',)
                lead_ns = int(10 ** self.rng.uniform(math.log10(5e9), 14))
                msg, _ = build(now_ns + lead_ns)
                return msg, ('header.stamp (ahead)',)
            finally:
                self._spoil = True
        return build(self.stamp(now_ns))

    def stamp(self, now_ns: int) -> int:
        """At, just before or just after the current tick; zero; or far in the future."""
        choice = self.rng.integers(8)
        tick = self.tick_ns
        return int(max(0, [now_ns, now_ns - 1, now_ns - tick, now_ns + 1, now_ns + tick,
                           now_ns + 5 * tick, 0, now_ns + 10**12][choice]))

    # -- helpers ----------------------------------------------------------
    def _pick(self, values):
        return values[self.rng.integers(len(values))]

    def _corrupt(self, slots: tuple[str, ...]) -> tuple[str, ...]:
        """One slot most of the time, several (or all) now and then; none for a valid body."""
        if not self._spoil:
            return ()
        n = 1 if self.rng.random() < 0.7 else int(self.rng.integers(2, len(slots) + 1))
        chosen = self.rng.choice(len(slots), size=min(n, len(slots)), replace=False)
        return tuple(slots[i] for i in sorted(chosen))

    def _small(self, scale: float, n: int = 3) -> list[float]:
        """Plausible values (|v| <= scale), a subnormal or -0.0 now and then."""
        values = list(self.rng.uniform(-scale, scale, n))
        if self.rng.random() < 0.2:
            values[int(self.rng.integers(n))] = float(self._pick(TINY))
        return [float(v) for v in values]

    def _beyond(self, limit: float, signed: bool = True) -> float:
        """A finite or non-finite value with |v| > ``limit``."""
        kind = self.rng.integers(4)
        if kind == 0:
            value = float(self._pick(NON_FINITE))
        elif kind == 1:
            value = float(self._pick(HUGE))
        else:
            value = limit * float(1.0 + 10.0 ** self.rng.uniform(-6, 2)) + 1e-9
        if signed and self.rng.random() < 0.5 and math.isfinite(value):
            value = -value
        return value

    def _bad_vector(self, limit: float, scale: float) -> list[float]:
        values = self._small(scale)
        values[int(self.rng.integers(3))] = self._beyond(limit)
        return values

    def _bad_norm_vector(self, limit: float) -> list[float]:
        """A vector whose norm exceeds ``limit`` with every component within it."""
        if self.rng.random() < 0.5:
            return self._bad_vector(limit, limit / 4)
        direction = self.rng.normal(size=3)
        direction /= np.linalg.norm(direction)
        return [float(c) for c in direction * limit * (1.0 + float(self.rng.uniform(1e-3, 1)))]

    def _unit_quaternion(self) -> list[float]:
        q = self.rng.normal(size=4)
        return [float(c) for c in q / np.linalg.norm(q)]

    def _bad_quaternion(self) -> list[float]:
        kind = self.rng.integers(3)
        if kind == 0:
            return [0.0, 0.0, 0.0, 0.0] if self.rng.random() < 0.5 else [0.0, 0.0, 0.0, 5e-324]
        q = self._unit_quaternion()
        if kind == 1:
            scale = float(self._pick((0.5, 0.99, 1.01, 2.0, 1e300)))
            return [c * scale for c in q]
        q[int(self.rng.integers(4))] = float(self._pick(NON_FINITE + HUGE))
        return q

    def _frame(self, good: str, bad: bool) -> str:
        if not bad:
            return good if self.rng.random() < 0.9 else ''    # empty = the contract's frame
        others = [f for f in ('world', 'base_link', 'map', 'odom', 'imu', ' world', 'World')
                  if f != good]
        return self._pick(others)

    @staticmethod
    def _set(vector, values) -> None:
        vector.x, vector.y, vector.z = (float(v) for v in values)

    @staticmethod
    def _set_q(q, values) -> None:
        q.x, q.y, q.z, q.w = (float(v) for v in values)

    # -- streams ----------------------------------------------------------
    def _odometry(self, stamp_ns: int):
        bad = self._corrupt(('frame', 'child', 'position', 'orientation', 'velocity', 'rates'))
        lim = self.limits
        msg = Odometry()
        msg.header.stamp = _time(stamp_ns)
        msg.header.frame_id = self._frame(topics.WORLD_FRAME, 'frame' in bad)
        msg.child_frame_id = self._frame(topics.BODY_FRAME, 'child' in bad)
        self._set(msg.pose.pose.position, self._bad_vector(lim.max_abs_position_m, 30.0)
                  if 'position' in bad else self._small(30.0))
        self._set_q(msg.pose.pose.orientation, self._bad_quaternion()
                    if 'orientation' in bad else self._unit_quaternion())
        self._set(msg.twist.twist.linear, self._bad_norm_vector(lim.max_speed_m_s)
                  if 'velocity' in bad else self._small(5.0))
        self._set(msg.twist.twist.angular, self._bad_vector(lim.max_body_rate_rad_s, 5.0)
                  if 'rates' in bad else self._small(5.0))
        return msg, bad

    def _mass_value(self, low: float, high: float) -> float:
        return float(self._pick((
            low - float(self.rng.uniform(1e-6, low)),
            high * (1 + float(self.rng.uniform(1e-6, 1))),
            -1.0, 0.0, 5e-324, *NON_FINITE, *HUGE)))

    def _mass_estimate(self, stamp_ns: int):
        bad = self._corrupt(('frame', 'mass', 'com', 'inertia'))
        v = self.vehicle
        msg = InertiaStamped()
        msg.header.stamp = _time(stamp_ns)
        msg.header.frame_id = self._frame(topics.BODY_FRAME, 'frame' in bad)
        msg.inertia.m = (self._mass_value(v.airframe_mass_kg, v.max_takeoff_mass_kg)
                         if 'mass' in bad else float(self.rng.uniform(v.airframe_mass_kg,
                                                                      v.max_takeoff_mass_kg)))
        if 'com' in bad:
            self._set(msg.inertia.com, [0.0, float(self._pick(NON_FINITE)), 0.0])
        if 'inertia' in bad:
            msg.inertia.izz = float(self._pick(NON_FINITE))
        return msg, bad

    def _attitude(self, stamp_ns: int):
        bad = self._corrupt(('frame', 'quaternion'))
        msg = QuaternionStamped()
        msg.header.stamp = _time(stamp_ns)
        msg.header.frame_id = self._frame(topics.WORLD_FRAME, 'frame' in bad)
        self._set_q(msg.quaternion, self._bad_quaternion() if 'quaternion' in bad
                    else self._unit_quaternion())
        return msg, bad

    def _thrust(self, stamp_ns: int):
        bad = self._corrupt(('frame', 'lateral', 'thrust'))
        max_n = self.limits.max_thrust_n
        msg = Vector3Stamped()
        msg.header.stamp = _time(stamp_ns)
        msg.header.frame_id = self._frame(topics.BODY_FRAME, 'frame' in bad)
        lateral = [0.0, 0.0]
        if 'lateral' in bad:
            lateral[int(self.rng.integers(2))] = float(self._pick((1.0, -1e-3, 5e-324, NAN)))
        thrust = (float(self._pick((-1.0, -5e-324, max_n * 1.001, *NON_FINITE, *HUGE)))
                  if 'thrust' in bad else float(self.rng.uniform(0.0, max_n)))
        self._set(msg.vector, [*lateral, thrust])
        return msg, bad

    def _terms(self, stamp_ns: int):
        bad = self._corrupt(('frame', 'terms'))
        msg = Vector3Stamped()
        msg.header.stamp = _time(stamp_ns)
        msg.header.frame_id = self._frame(topics.WORLD_FRAME, 'frame' in bad)
        self._set(msg.vector, self._bad_vector(self.limits.max_abs_altitude_term, 10.0)
                  if 'terms' in bad else self._small(10.0))
        return msg, bad

    def _wrench(self, stamp_ns: int):
        bad = self._corrupt(('frame', 'lateral', 'thrust', 'torque'))
        lim = self.limits
        msg = WrenchStamped()
        msg.header.stamp = _time(stamp_ns)
        msg.header.frame_id = self._frame(topics.BODY_FRAME, 'frame' in bad)
        lateral = [0.0, 0.0]
        if 'lateral' in bad:
            lateral[int(self.rng.integers(2))] = float(self._pick((10.0, -1e-3, 5e-324, INF)))
        thrust = (float(self._pick((-50.0, -5e-324, lim.max_thrust_n * 1.001, 1e5, *NON_FINITE,
                                    *HUGE)))
                  if 'thrust' in bad else float(self.rng.uniform(0.0, lim.max_thrust_n)))
        self._set(msg.wrench.force, [*lateral, thrust])
        torque = self._small(1.0)
        if 'torque' in bad:
            axis = int(self.rng.integers(3))
            torque[axis] = self._beyond(lim.max_torque_n_m[axis])
        self._set(msg.wrench.torque, torque)
        return msg, bad

    # -- events -----------------------------------------------------------
    def _drop(self, stamp_ns: int):
        bad = self._corrupt(('frame', 'mass', 'com', 'inertia'))
        payload = self.vehicle.max_payload_kg
        msg = InertiaStamped()
        msg.header.stamp = _time(stamp_ns)
        msg.header.frame_id = self._frame(topics.BODY_FRAME, 'frame' in bad)
        msg.inertia.m = (float(self._pick((-1.0, 0.0, -0.0, -5e-324, payload * 1.0001,
                                           *NON_FINITE, *HUGE)))
                         if 'mass' in bad else float(self.rng.uniform(0.01, payload)))
        if 'com' in bad:
            self._set(msg.inertia.com, [float(self._pick(NON_FINITE)), 0.0, 0.0])
        if 'inertia' in bad:
            msg.inertia.ixy = float(self._pick(NON_FINITE))
        return msg, bad

    def _flow(self, stamp_ns: int):
        bad = self._corrupt(('joint_names', 'points', 'rate', 'positions', 'times'))
        max_rate = self.events.max_flow_rate_kg_s
        msg = JointTrajectory()
        msg.header.stamp = _time(stamp_ns)
        joint = topics.PAYLOAD_FLOW_JOINT
        msg.joint_names = (self._pick(([], [joint, joint], ['nozzle'], [joint, 'nozzle'], [''])) if
                           'joint_names' in bad else [joint])
        if 'points' in bad:
            return msg, bad                         # no points at all
        n = int(self.rng.integers(1, 4))
        times = sorted(float(t) for t in self.rng.uniform(0.0, 20.0, n))
        times = [t + 0.01 * i for i, t in enumerate(times)]   # strictly increasing
        if 'times' in bad:
            times = times + [times[-1]] if self.rng.random() < 0.5 else [times[0] + 1.0] + times
            if self.rng.random() < 0.3:
                times[0] = -0.5                      # before the stamp
        rates = [float(r) for r in self.rng.uniform(0.0, max_rate, len(times))]
        if 'rate' in bad:
            rates[int(self.rng.integers(len(rates)))] = float(self._pick((
                -0.1, -5e-324, max_rate * 1.001, *NON_FINITE, *HUGE)))
        for i, (time_s, rate) in enumerate(zip(times, rates)):
            positions = [rate]
            if 'positions' in bad and i == 0:
                positions = self._pick(([], [rate, rate]))
            point = JointTrajectoryPoint(positions=positions)
            if time_s < 0:
                point.time_from_start = Duration(sec=-1, nanosec=500_000_000)
            else:
                point.time_from_start = _duration(time_s)
            msg.points.append(point)
        return msg, bad

    def _disturbance(self, stamp_ns: int):
        bad = self._corrupt(('frame', 'force', 'torque'))
        limit = self.events.max_disturbance_force_n
        msg = WrenchStamped()
        msg.header.stamp = _time(stamp_ns)
        msg.header.frame_id = self._frame(topics.WORLD_FRAME, 'frame' in bad)
        self._set(msg.wrench.force, self._bad_norm_vector(limit) if 'force' in bad
                  else self._small(limit / 4))
        if 'torque' in bad:
            torque = [0.0, 0.0, 0.0]
            torque[int(self.rng.integers(3))] = float(self._pick((1.0, -5e-324, NAN, 1e300)))
            self._set(msg.wrench.torque, torque)
        return msg, bad

    def _outside_box(self) -> list[float]:
        position = self._inside_box()
        axis = int(self.rng.integers(3))
        low, high = self.events.flight_box[axis]
        position[axis] = float(self._pick((
            low - float(self.rng.uniform(1e-3, 10)), high + float(self.rng.uniform(1e-3, 10)),
            *NON_FINITE, *HUGE)))
        return position

    def _inside_box(self) -> list[float]:
        return [float(self.rng.uniform(low + 0.1, high - 0.1))
                for low, high in self.events.flight_box]

    def _pose(self, stamp_ns: int):
        bad = self._corrupt(('frame', 'position', 'orientation'))
        msg = PoseStamped()
        msg.header.stamp = _time(stamp_ns)
        msg.header.frame_id = self._frame(topics.WORLD_FRAME, 'frame' in bad)
        self._set(msg.pose.position, self._outside_box() if 'position' in bad
                  else self._inside_box())
        # An all-zero orientation is valid here ("yaw 0"), so the bad ones are the others.
        quaternion = self._bad_quaternion() if 'orientation' in bad else self._unit_quaternion()
        if 'orientation' in bad and not any(quaternion):
            quaternion = [0.0, 0.0, 0.0, 2.0]
        self._set_q(msg.pose.orientation, quaternion)
        return msg, bad

    def _trajectory(self, stamp_ns: int):
        bad = self._corrupt(('frame', 'joint_names', 'points', 'transform', 'position',
                             'rotation', 'velocity', 'acceleration', 'times'))
        msg = MultiDOFJointTrajectory()
        msg.header.stamp = _time(stamp_ns)
        msg.header.frame_id = self._frame(topics.WORLD_FRAME, 'frame' in bad)
        msg.joint_names = (self._pick(([topics.BODY_FRAME, topics.BODY_FRAME], ['drone'], [''],
                                       [topics.BODY_FRAME, 'camera']))
                           if 'joint_names' in bad else [topics.BODY_FRAME])
        if 'points' in bad:
            return msg, bad
        n = int(self.rng.integers(1, 4))
        times = [1.0 + 2.0 * i for i in range(n)]
        if 'times' in bad:
            times = times + [times[-1]] if self.rng.random() < 0.5 else [5.0] + times
        victim = int(self.rng.integers(len(times)))
        for i, time_s in enumerate(times):
            point = MultiDOFJointTrajectoryPoint(time_from_start=_duration(time_s))
            spoil = i == victim
            if not (spoil and 'transform' in bad):
                transform = Transform()
                self._set(transform.translation, self._outside_box()
                          if spoil and 'position' in bad else self._inside_box())
                quaternion = self._bad_quaternion() if spoil and 'rotation' in bad \
                    else self._unit_quaternion()
                if spoil and 'rotation' in bad and not any(quaternion):
                    quaternion = [0.0, float('nan'), 0.0, 1.0]
                self._set_q(transform.rotation, quaternion)
                point.transforms = [transform]
            velocity, acceleration = Twist(), Twist()
            self._set(velocity.linear, self._bad_norm_vector(self.limits.max_speed_m_s)
                      if spoil and 'velocity' in bad else self._small(2.0))
            self._set(acceleration.linear, self._bad_norm_vector(MAX_ACCELERATION_M_S2)
                      if spoil and 'acceleration' in bad else self._small(2.0))
            point.velocities, point.accelerations = [velocity], [acceleration]
            msg.points.append(point)
        return msg, bad
