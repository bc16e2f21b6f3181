"""``position_controller_node``: integral backstepping (or PID) position control.

Subscribes
    ``/quad/odom`` (nav_msgs/Odometry; pose in ``world``, twist in
    ``base_link``; 500 Hz): the measured state;
    ``/quad/mass_estimate`` (geometry_msgs/InertiaStamped, ``base_link``,
    field ``m`` in kg; 100 Hz; ``controller: ib`` only): m_hat of Eq. (32),
    refused outside the vehicle's [airframe, maximum take-off] mass;
    ``/quad/setpoint/pose`` (geometry_msgs/PoseStamped, ``world``; on
    demand): jumps the reference to a position and the orientation's yaw;
    ``/quad/setpoint/trajectory`` (trajectory_msgs/MultiDOFJointTrajectory,
    ``world``; on demand): timed points (``transforms[0]`` position and yaw,
    ``velocities[0].linear`` and ``accelerations[0].linear`` feed-forward,
    ``time_from_start`` from ``header.stamp``), interpolated by the
    compiled reference of :mod:`ib_position_controller.kernel`.
Publishes, every ``schedule.position_every_ticks`` (100 Hz), stamped t_k
    ``/quad/attitude_setpoint`` (geometry_msgs/QuaternionStamped, ``world``):
    desired ZYX roll, pitch, yaw;
    ``/quad/thrust_setpoint`` (geometry_msgs/Vector3Stamped, ``base_link``):
    (0, 0, U1), N;
    ``/quad/disturbance_estimate`` (geometry_msgs/Vector3Stamped, ``world``):
    D_hat (x, y, z), N (zeros for PID);
    ``/quad/position_controller/altitude_terms`` (geometry_msgs/Vector3Stamped,
    ``world``; ``ib`` only): x = z8 (m/s), y = B_z, the bracket of Eq. (32)
    including + g (m/s^2), z = z7 (m): the inputs of the Lyapunov mass law;
    ``/quad/position_controller/tracking_errors`` (geometry_msgs/Vector3Stamped,
    ``world``): x = z9, y = z11, z = z7, reference minus measured position, m.

Time model (docs/design.md section 4, step 3): lockstep computes at each due tick
once odometry stamped t_k and, for ``ib``, the mass estimate stamped t_k are
in; with ``pid`` nothing waits for an estimator. Realtime: a 100 Hz
wall-clock timer on the newest inputs, stamped with the ROS clock.

Setpoints are stamped with the time they take effect: each is buffered and
applied at the first due tick at or after its stamp (zero stamp: the next
tick; one that arrives after its time: the next tick, logged as late). A
trajectory's ``time_from_start`` counts from its stamp (from the tick it is
applied at for a zero stamp). A setpoint that is non-finite, in another
frame, not a unit quaternion, badly timed or outside the flight box is
refused with a log line naming topic, field and value; the last valid
reference stays. Out of time order: a setpoint stamped before the newest
setpoint already applied (pose or trajectory: they set the same reference)
is refused, it would undo a newer one; odometry and m_hat stamped before the
newest valid one and the newest tick computed are refused, and so are a
second valid one for a stamp already taken (the first wins), one stamped
more than :data:`~quad_common.limits.MAX_STREAM_LEAD_S` ahead of this
node's clock, odometry beyond :class:`~quad_common.limits.InputLimits`, and
any message with a malformed stamp (see :mod:`quad_common.node_base`).
A trajectory's feed-forward is refused beyond the limits' speed and
acceleration. Every refusal is counted in the summary's
``rejected_messages``. Nothing is clamped.

Core faults: if the compiled tick refuses a non-finite input, or finds its
integrals, D_hat or reference non-finite (it resets them: zero, or a hold
at the measured position), or its output is non-finite, the node
publishes its last good setpoints instead (nothing, before the first: the
attitude controller's watchdog then levels the vehicle), logs it and counts
``core_faults``; it never exits over it. Before any setpoint the reference
holds the position and yaw of the first odometry (the vehicle rests where it
is).

The flight box (``flight_box.{min,max}_{x,y,z}_m``, m, ``world``; defaults
x, y in [-50, 50], z in [0, 30]) bounds every setpoint; the defaults hold
every scenario of ``config/scenarios/``. It bounds the measured state too
(:mod:`~ib_position_controller.geofence`, ``geofence.enabled``): when the
odometry leaves the box, the node discards the pending setpoints and holds
``geofence.hold_inset_m`` inside the face the vehicle crossed, logs that
once per excursion and counts ``geofence_breaches``; a setpoint received
afterwards applies as usual.

Parameters
    ``controller`` (``ib`` | ``pid``), ``ib.<key>`` (the
    :class:`~ib_position_controller.backstepping.BacksteppingGains` fields),
    ``pid.<key>`` (the :class:`~ib_position_controller.pid_position.PidPositionGains`
    fields), ``tilt_max_rad`` (rad), ``nominal_mass_kg`` (kg: the PID's fixed
    mass; for ``ib`` only the fallback before the first estimate arrives),
    ``flight_box.{min,max}_{x,y,z}_m`` (m, ``world``), and the base's
    ``mode``, ``config_dir``, ``deadline_timeout_s``. Both gain sets are
    validated; a bad or unknown key ends the process with exit code 2. The
    parameters are declared once, in :data:`~ib_position_controller.stage.PARAMETERS`.

The tick itself (setpoint decoding and buffering, the first-odometry hold,
the reference and the controller update) is
:class:`~ib_position_controller.stage.PositionStage`, which the offline
engine runs with the same values; this node only parses, checks frames,
logs and publishes. The stage loads its compiled kernels when it is built,
before the node reports ready.
"""

from __future__ import annotations

import math
import sys

from geometry_msgs.msg import (InertiaStamped, PoseStamped, QuaternionStamped,
                               Vector3Stamped)
from trajectory_msgs.msg import MultiDOFJointTrajectory

from quad_common import topics
from quad_common.cdr import decode_inertia_stamped
from quad_common.conversions import InvalidMessage
from quad_common.lockstep import InputRule
from quad_common.node_base import TickedNode, run_node
from quad_common.params import declare_specs, reject_unknown_overrides
from quad_common.qos import EVENT_QOS

from ib_position_controller.conversions import (altitude_terms_bytes, attitude_setpoint_bytes,
                                                disturbance_estimate_bytes,
                                                mass_estimate_from_msg,
                                                pose_setpoint_from_msg, thrust_setpoint_bytes,
                                                tracking_errors_bytes, trajectory_from_msg)
from ib_position_controller.geofence import Geofence
from ib_position_controller.stage import (NODE_NAME, PARAMETERS, InvalidSetpoint,
                                          build_position_stage, controller_state)


class PositionControllerNode(TickedNode):
    """ROS wrapper of :class:`~ib_position_controller.stage.PositionStage`."""

    def __init__(self, **kwargs):
        super().__init__(NODE_NAME, **kwargs)
        values = declare_specs(self, PARAMETERS)
        reject_unknown_overrides(self)
        self.controller_kind = values['controller']
        dt_s = self.schedule.tick_period_s * self.schedule.position_every_ticks
        self.stage = build_position_stage(values, self.vehicle, dt_s,
                                          source=f'node {self.get_name()}')
        self.uses_estimate = self.stage.uses_estimate
        self.counters.update({'setpoints_applied': 0, 'late_setpoints': 0,
                              'geofence_breaches': 0})
        self.geofence = (Geofence(self.stage.reference_params.box,
                                  values['geofence.hold_inset_m'], values['geofence.margin_m'])
                         if values['geofence.enabled'] else None)
        self._last_good = None      # the newest PositionStep with finite outputs

        rules = [InputRule('odom')]
        if self.uses_estimate:
            rules.append(InputRule('mass', self.schedule.estimator_every_ticks))
        self.start_schedule(self.schedule.position_every_ticks, rules, trigger='odom')
        self.add_odometry_input('odom')
        if self.uses_estimate:
            self.add_input('mass', InertiaStamped, topics.MASS_ESTIMATE,
                           lambda msg: mass_estimate_from_msg(msg, self.vehicle),
                           decode=decode_inertia_stamped)
        self.create_subscription(PoseStamped, topics.SETPOINT_POSE, self._on_pose, EVENT_QOS)
        self.create_subscription(MultiDOFJointTrajectory, topics.SETPOINT_TRAJECTORY,
                                 self._on_trajectory, EVENT_QOS)

        self.pub_attitude = self.create_output(QuaternionStamped, topics.ATTITUDE_SETPOINT)
        self.pub_thrust = self.create_output(Vector3Stamped, topics.THRUST_SETPOINT)
        self.pub_disturbance = self.create_output(Vector3Stamped, topics.DISTURBANCE_ESTIMATE)
        self.pub_errors = self.create_output(Vector3Stamped, topics.POSITION_CTRL_ERRORS)
        self.pub_terms = (self.create_output(Vector3Stamped, topics.POSITION_CTRL_ALTITUDE_TERMS)
                          if self.uses_estimate else None)
        box = ' x '.join(f'[{low:g}, {high:g}]' for low, high in self.stage.reference_params.box)
        self.get_logger().info(f'{self.controller_kind} position control at '
                               f'{1.0 / dt_s:g} Hz, {self.mode} mode; flight box {box} m, '
                               f'geofence {"on" if self.geofence else "off"}')

    # -- setpoints -------------------------------------------------------
    def _processed_ns(self) -> int:
        """Newest time already handled: a setpoint stamped at or before it is late.

        Lockstep: the stamp of the newest tick computed (-1 before the first).
        Realtime: everything before now (the next tick is later than now).
        """
        if self.lockstep:
            return self.stage.processed_ns
        return self.get_clock().now().nanoseconds - 1

    def _late(self, topic: str, stamp_ns: int, processed_ns: int) -> None:
        self.counters['late_setpoints'] = self.stage.late_setpoints
        self.throttled.warn(f'late:{topic}', (
            f'late setpoint on {self.resolve_topic_name(topic)}: stamped '
            f'{stamp_ns * 1e-9:.3f} s, received after t = {processed_ns * 1e-9:.3f} s was '
            'handled; applied at the next tick'))

    def _on_pose(self, msg: PoseStamped) -> None:
        processed_ns = self._processed_ns()
        try:
            stamp_ns, position, quaternion = pose_setpoint_from_msg(msg)
            late = self.stage.queue_pose(stamp_ns, position, quaternion, processed_ns)
        except (InvalidMessage, InvalidSetpoint) as exc:
            self.reject(topics.SETPOINT_POSE, str(exc))
            return
        if late:
            self._late(topics.SETPOINT_POSE, stamp_ns, processed_ns)

    def _on_trajectory(self, msg: MultiDOFJointTrajectory) -> None:
        processed_ns = self._processed_ns()
        try:
            stamp_ns, points = trajectory_from_msg(msg)
            late = self.stage.queue_trajectory(stamp_ns, points, processed_ns)
        except (InvalidMessage, InvalidSetpoint) as exc:
            self.reject(topics.SETPOINT_TRAJECTORY, str(exc))
            return
        if late:
            self._late(topics.SETPOINT_TRAJECTORY, stamp_ns, processed_ns)

    # -- control ---------------------------------------------------------
    def on_tick(self, tick, stamp_ns, inputs) -> None:
        odometry = inputs[0]
        if odometry is None:
            return   # realtime, before the first odometry
        mass_kg = inputs[1] if self.uses_estimate else None
        if self.geofence is not None:
            self._check_geofence(stamp_ns, odometry)
        out = self.guarded_step(f'{self.controller_kind} position controller',
                                lambda: self.stage.step(stamp_ns, odometry, mass_kg),
                                _finite_command)
        if out is None:
            if self._last_good is None:
                return      # nothing good to hold yet: the attitude failsafe takes over
            out = self._last_good._replace(warnings=())
        self._last_good = out
        command = out.command
        # The attitude controller waits for these two: publish them first.
        self.pub_attitude.publish(attitude_setpoint_bytes(stamp_ns,
                                                        command.attitude_setpoint_rpy_rad))
        self.pub_thrust.publish(thrust_setpoint_bytes(stamp_ns, command.thrust_n))
        if self.pub_terms is not None:
            self.pub_terms.publish(altitude_terms_bytes(stamp_ns, command.altitude_terms))
        self.pub_disturbance.publish(disturbance_estimate_bytes(stamp_ns,
                                                              command.disturbance_estimate_n))
        self.pub_errors.publish(tracking_errors_bytes(stamp_ns, command.tracking_errors_m))
        for text in out.warnings:
            self.get_logger().warning(text)
        if self.stage.setpoints_applied != self.counters['setpoints_applied']:
            self.counters['setpoints_applied'] = self.stage.setpoints_applied
            self.get_logger().info(f'{self.at(stamp_ns)}setpoint applied, '
                                   f'reference {_describe_reference(out.reference)}')

    def _check_geofence(self, stamp_ns: int, odometry) -> None:
        """Hold inside the box when the measured position has left it; say so once."""
        was_outside = self.geofence.outside
        breach = self.geofence.check(odometry[0])
        if breach is None:
            if was_outside and not self.geofence.outside:
                self.get_logger().info(f'{self.at(stamp_ns)}geofence: back inside the '
                                       'flight box')
            return
        yaw_rad = controller_state(odometry).attitude_rpy_rad[2]
        discarded = self.stage.hold(breach.hold_m, yaw_rad)
        self.counters['geofence_breaches'] = self.geofence.breaches
        self.get_logger().warning(
            f'{self.at(stamp_ns)}geofence: the vehicle is at '
            f'{_describe_point(breach.position_m)} m, outside the flight box along '
            f'{breach.axes}; holding at {_describe_point(breach.hold_m)} m, '
            f'{discarded} pending setpoint{"s" * (discarded != 1)} discarded; '
            'a new setpoint takes over')


def _describe_point(point) -> str:
    return '(' + ', '.join(f'{v:.2f}' for v in point) + ')'


def _describe_reference(reference) -> str:
    yaw_deg = math.degrees(reference.yaw_rad)
    return f'{_describe_point(reference.position_m)} m, yaw {yaw_deg:.1f} deg'


def _finite_command(out) -> bool:
    command = out.command
    values = (*command.attitude_setpoint_rpy_rad, command.thrust_n,
              *command.disturbance_estimate_n, *command.tracking_errors_m,
              *(command.altitude_terms or ()))
    return all(math.isfinite(v) for v in values)


def main(args=None) -> int:
    """Entry point of ``position_controller_node``."""
    return run_node(PositionControllerNode, args)


if __name__ == '__main__':
    sys.exit(main())
