"""``attitude_controller_node``: cascade FOPI/FOPD (or PID) attitude control.

Subscribes
    ``/quad/odom`` (nav_msgs/Odometry): attitude and body rates;
    ``/quad/attitude_setpoint`` (geometry_msgs/QuaternionStamped, ``world``);
    ``/quad/thrust_setpoint`` (geometry_msgs/Vector3Stamped, ``base_link``,
    (0, 0, U1) N);
    ``/quad/mass_estimate`` (geometry_msgs/InertiaStamped, ``base_link``, m_hat
    in ``inertia.m``, kg): only for the failsafe thrust. Not a lockstep
    input: the node never waits for it (the ``pid`` set has no estimator).
Publishes
    ``/quad/wrench_cmd`` (geometry_msgs/WrenchStamped, ``base_link``): force
    (0, 0, U1) and torques (U2, U3, U4), every tick (500 Hz by default).

Lockstep: computes at every tick once odometry stamped t_k is in, and, at the
ticks where the position controller is due, its setpoints stamped t_k (docs/design.md
section 4, step 4). Realtime: a 500 Hz wall-clock timer on the newest inputs.

Input validation (nothing is clamped: each refused message is logged, one
rate-limited line per topic and field naming the value, and counted in the
summary's ``rejected_messages``; the last valid value is used):

- odometry: non-finite fields, frames other than ``world`` / ``base_link``,
  a quaternion that is zero or not of unit norm, a state beyond
  :class:`~quad_common.limits.InputLimits` (position, speed, body rates);
- ``/quad/attitude_setpoint``: non-finite, not in ``world``, zero or
  non-unit quaternion;
- ``/quad/thrust_setpoint``: non-finite, not in ``base_link``, x or y not 0,
  U1 outside [0, max thrust];
- ``/quad/mass_estimate``: non-finite, not in ``base_link``, outside the
  vehicle's [airframe, maximum take-off] mass;
- any of them with a malformed stamp, stamped more than
  :data:`~quad_common.limits.MAX_STREAM_LEAD_S` after this node's clock, a
  second valid one for a stamp already taken (the first wins), or out of
  time order: stamped before the newest valid one of its topic and the
  newest tick computed (see :mod:`quad_common.node_base`). A refused
  message answers no tick: in lockstep the tick waits for a valid one or
  its deadline.

Core faults: if the cascade refuses a step (a non-finite input) or its
wrench is not finite (a non-finite state, which the stage then clears by
resetting the loops), the node publishes its last good wrench instead, logs
it and counts ``core_faults``; it never exits over it.

Watchdog: if no valid setpoint is newer than ``setpoint_timeout_s`` (sim
time in lockstep), the node commands level attitude (keeping the setpoint
yaw) with the hover thrust m_hat g of the newest valid mass estimate, or of
``nominal_mass_kg`` before the first one (``pid`` set: always), and says so
in one log line; it follows the setpoints again when a valid one arrives.
"""

from __future__ import annotations

import math
import sys

from geometry_msgs.msg import InertiaStamped, QuaternionStamped, Vector3Stamped, WrenchStamped

from quad_common import topics
from quad_common.cdr import (CdrError, decode_inertia_stamped, decode_quaternion_stamped,
                             decode_vector3_stamped)
from quad_common.conversions import (InvalidMessage, mass_estimate_from_msg,
                                     quaternion_from_msg, received_stamp_ns,
                                     thrust_setpoint_from_msg, wrench_command_bytes)
from quad_common.lockstep import InputRule, duplicate_stamp, out_of_order
from quad_common.node_base import TickedNode, run_node
from quad_common.params import declare_specs, reject_unknown_overrides
from quad_common.qos import STREAM_QOS
from quad_common.rotations import quaternion_to_euler

from fo_attitude_controller.parameters import (NODE_NAME, PARAMETERS, build_attitude_stage,
                                               failsafe_hover_thrust_n)


class AttitudeControllerNode(TickedNode):
    """ROS wrapper of the cascade attitude controllers."""

    def __init__(self, **kwargs):
        super().__init__(NODE_NAME, **kwargs)
        values = declare_specs(self, PARAMETERS)
        reject_unknown_overrides(self)
        self.controller_kind = values['controller']
        self.setpoint_timeout_s = values['setpoint_timeout_s']
        self.wait_for_setpoints = values['wait_for_setpoints']
        dt_s = self.schedule.tick_period_s * self.schedule.attitude_every_ticks
        self.stage = build_attitude_stage(values, dt_s)
        self.stage.set_hover_thrust(failsafe_hover_thrust_n(values, self.vehicle,
                                                            f'node {self.get_name()}'))
        self.hover_mass_kg = values['nominal_mass_kg']
        self.hover_mass_source = 'nominal_mass_kg'
        self.max_thrust_n = self.vehicle.max_thrust_n
        self._failsafe_active = False
        self._last_good = None      # the newest stage output with a finite wrench
        self._newest_mass_ns = -1

        every = self.schedule.position_every_ticks
        self.start_schedule(self.schedule.attitude_every_ticks, [
            InputRule('odom'),
            InputRule('attitude', every, wait=self.wait_for_setpoints),
            InputRule('thrust', every, wait=self.wait_for_setpoints),
        ], trigger='odom')
        self.add_odometry_input('odom')
        self.add_input('attitude', QuaternionStamped, topics.ATTITUDE_SETPOINT,
                       self._parse_attitude, decode=decode_quaternion_stamped)
        self.add_input('thrust', Vector3Stamped, topics.THRUST_SETPOINT, self._parse_thrust,
                       decode=decode_vector3_stamped)
        # Failsafe thrust only: a plain subscription, never a lockstep-gated input.
        self.create_subscription(InertiaStamped, topics.MASS_ESTIMATE, self._on_mass,
                                 STREAM_QOS, raw=True)
        self.pub_wrench = self.create_output(WrenchStamped, topics.WRENCH_CMD)
        self.get_logger().info(f'{self.controller_kind} attitude control at '
                               f'{1.0 / dt_s:g} Hz, {self.mode} mode')

    # -- parsing (validation happens here, not in on_tick) ---------------
    @staticmethod
    def _parse_attitude(msg: QuaternionStamped):
        """(stamp_ns, (roll, pitch, yaw) rad) of a valid attitude setpoint."""
        return received_stamp_ns(msg.header.stamp), quaternion_to_euler(*quaternion_from_msg(msg))

    def _parse_thrust(self, msg: Vector3Stamped):
        """(stamp_ns, U1 N) of a valid thrust setpoint."""
        return (received_stamp_ns(msg.header.stamp),
                thrust_setpoint_from_msg(msg, self.max_thrust_n))

    def _on_mass(self, data: bytes) -> None:
        """Keep the newest valid m_hat for the failsafe hover thrust."""
        try:
            msg = decode_inertia_stamped(data)
            stamp_ns = received_stamp_ns(msg.header.stamp)
            mass_kg = mass_estimate_from_msg(msg, self.vehicle.airframe_mass_kg,
                                             self.vehicle.max_takeoff_mass_kg)
        except (CdrError, InvalidMessage) as exc:
            self.reject(topics.MASS_ESTIMATE, str(exc))
            return
        if self._too_far_ahead(topics.MASS_ESTIMATE, stamp_ns):
            return
        if stamp_ns < self._newest_mass_ns:
            self.reject(topics.MASS_ESTIMATE, out_of_order(
                stamp_ns, f'the newest valid estimate, {self._newest_mass_ns * 1e-9:.6f} s'))
            return
        if stamp_ns == self._newest_mass_ns:
            self.reject(topics.MASS_ESTIMATE, duplicate_stamp(stamp_ns))
            return
        self._newest_mass_ns = stamp_ns
        self.hover_mass_kg = mass_kg
        self.hover_mass_source = 'm_hat'
        self.stage.set_hover_thrust(mass_kg * self.vehicle.gravity_m_s2)

    # -- control ---------------------------------------------------------
    def on_tick(self, tick, stamp_ns, inputs) -> None:
        odom, attitude, thrust = inputs
        if odom is None:
            return   # realtime, before the first odometry
        out = self.guarded_step(f'{self.controller_kind} attitude controller',
                                lambda: self.stage.step(stamp_ns, odom, attitude, thrust),
                                lambda out: all(math.isfinite(u) for u in out.wrench))
        if out is None:
            if self._last_good is None:
                return      # nothing good to hold yet: the simulator's failsafe takes over
            out = self._last_good
        self._last_good = out
        if out.failsafe != self._failsafe_active:
            self._failsafe_active = out.failsafe
            if out.failsafe:
                self.get_logger().warning(
                    f'no valid setpoint for {self.setpoint_timeout_s:g} s: commanding level '
                    f'attitude, hover thrust {out.wrench[0]:.1f} N = {self.hover_mass_kg:g} kg '
                    f'({self.hover_mass_source}) x g')
            else:
                self.get_logger().info('valid setpoints again: following them')
        self.pub_wrench.publish(wrench_command_bytes(stamp_ns, out.wrench))


def main(args=None) -> int:
    """Entry point of ``attitude_controller_node``."""
    return run_node(AttitudeControllerNode, args)


if __name__ == '__main__':
    sys.exit(main())
