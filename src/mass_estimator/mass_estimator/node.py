"""``mass_estimator_node``: online mass estimate for the position controller.

Methods (parameter ``method``)
    ``lyapunov``: the paper's adaptive law, Eq. (34), m_hat_dot = a + gamma z8 B_z
    (:class:`~mass_estimator.lyapunov.LyapunovMassEstimator`), fed with the
    position controller's altitude terms;
    ``kalman``: a hover-thrust Kalman filter on the inverse mass
    (:class:`~mass_estimator.hover_thrust_kf.HoverThrustKalmanFilter`) that
    needs no controller internals: vertical acceleration from odometry and
    the commanded thrust.

Subscribes
    ``/quad/odom`` (nav_msgs/Odometry; pose in ``world``, twist in
    ``base_link``; 500 Hz): altitude, attitude and the world vertical velocity
    (the body twist rotated with the pose quaternion);
    ``/quad/position_controller/altitude_terms`` (geometry_msgs/Vector3Stamped,
    ``world``, 100 Hz; ``lyapunov`` only): x = z8 (m/s), y = B_z (m/s^2),
    z = z7 (m);
    ``/quad/wrench_cmd`` (geometry_msgs/WrenchStamped, ``base_link``, 500 Hz;
    ``kalman`` only): the collective thrust U1 = force.z, N.
    ``/quad/payload/flow`` (trajectory_msgs/JointTrajectory, the simulator's
    event; only with ``mass_rate_from_flow``): the commanded release rate,
    whose released mass per period is the known rate a of Eq. (33). Each
    profile takes over at its stamp (a zero stamp: on receipt), as on the
    plant; one that starts before the newest one, or that is malformed or
    beyond ``limits.max_flow_rate_kg_s`` (the simulator's parameter of the
    same name and default, :data:`~quad_common.limits.MAX_FLOW_RATE_SPEC`), is
    refused.
Publishes, every ``schedule.estimator_every_ticks`` (100 Hz), stamped t_k
    ``/quad/mass_estimate`` (geometry_msgs/InertiaStamped, ``base_link``):
    m_hat in ``inertia.m``, kg (the other fields zero);
    ``/quad/mass_estimator/status`` (geometry_msgs/Vector3Stamped,
    ``base_link``; :data:`STATUS_TOPIC`): x = valid flag (1.0 or 0.0),
    y = one-sigma std of m_hat, kg (NaN for ``lyapunov``, which has none),
    z = rate of m_hat over the last step, kg/s. A stamped type, unlike
    std_msgs/Float64MultiArray, so each status sample carries the tick it
    belongs to in a bag and lines up with the estimate exactly.

Time model (docs/design.md section 4, step 2): lockstep computes at each due tick
k once odometry stamped t_k is in and

- ``lyapunov``: the altitude terms of the position controller's previous due
  tick (before tick k's controller step, which waits for this estimate);
  none at tick 0, where m_hat only follows the known rate a. Terms older
  than ``terms_max_age_s`` are not integrated (a silent controller must not
  make m_hat drift to a bound).
- ``kalman``: the wrench command of tick k-1. The filter's measurement
  matrix is the mean of U1 cos(phi) cos(theta) over the commands stamped in
  [t_prev, t_k) (t_prev the previous estimator tick): the commands that
  acted while the velocity changed from v_prev to v_k. Each command is paired
  with the attitude of the odometry of its own tick (the state it was
  computed from and applied at); when that odometry is not at hand (realtime,
  where the stamps of different nodes do not coincide) the current
  odometry's attitude is used.

Realtime: a 100 Hz wall-clock timer on the newest inputs, stamped with the
ROS clock; the filters still assume the nominal period.

Input validation (nothing is clamped; each refused message is logged, one
rate-limited line per topic and field naming the value, counted in the
summary's ``rejected_messages``, and the last valid value is used):
odometry with non-finite fields, frames other than ``world`` /
``base_link``, a zero or non-unit quaternion or a state beyond
:class:`~quad_common.limits.InputLimits`; altitude terms that are
non-finite, beyond :data:`~quad_common.limits.MAX_ABS_ALTITUDE_TERM` or not
in ``world``; wrench commands that are non-finite, not in ``base_link``,
with lateral force, U1 outside [0, max thrust] or torques beyond the
rotors'; and any of them with a malformed stamp, more than
:data:`~quad_common.limits.MAX_STREAM_LEAD_S` ahead of this node's clock,
a second valid one for a stamp already taken (the first wins) or stamped
before the newest valid one and the newest tick computed (out of time
order, see :mod:`quad_common.node_base`). A refused message answers no
tick.

Core faults: if the estimator refuses an update (a non-finite value; its
state is left as it was) or returns a non-finite estimate, the node
publishes the held m_hat flagged invalid on the status topic, logs it and
counts ``core_faults``; it never exits over it. A wrench command the stage
refuses (not after the previous one handed over, or stamped before the
previous estimator tick) is logged and counted in ``refused_wrenches``.

Parameters
    ``method`` (``lyapunov`` | ``kalman``), ``initial_mass_kg`` (kg, default
    the airframe mass), ``terms_max_age_s`` (s), ``lyapunov.<key>`` (the
    :class:`~mass_estimator.config.LyapunovMassParams` fields, among them
    ``lyapunov.gamma`` and ``lyapunov.known_mass_rate_kg_s``),
    ``mass_rate_from_flow`` (bool; a from ``/quad/payload/flow``),
    ``limits.max_flow_rate_kg_s`` (kg/s, the largest flow rate accepted),
    ``kalman.<key>`` (the :class:`~mass_estimator.config.HoverThrustKfParams`
    fields), and the base's ``mode``, ``config_dir``, ``deadline_timeout_s``.
    Both sets are validated; a bad or unknown key ends the process with exit
    code 2. The mass bounds are the vehicle's (airframe, maximum take-off).
    The stage's parameters are declared once, in :data:`~mass_estimator.stage.PARAMETERS`.

The tick itself (the terms age rule, the thrust averaging window, the
estimator update) is :class:`~mass_estimator.stage.EstimatorStage`, which
the offline engine runs with the same values; this node only parses,
pairs each wrench command with the odometry of its own stamp, logs and
publishes.
"""

from __future__ import annotations

import math
import sys

from geometry_msgs.msg import InertiaStamped, Vector3Stamped, WrenchStamped
from trajectory_msgs.msg import JointTrajectory

from quad_common import topics
from quad_common.cdr import decode_vector3_stamped
from quad_common.conversions import payload_flow_from_msg, received_stamp_ns
from quad_common.limits import MAX_FLOW_RATE_SPEC
from quad_common.lockstep import InputRule, Offset
from quad_common.node_base import TickedNode, run_node
from quad_common.params import declare_specs, reject_unknown_overrides
from quad_common.qos import EVENT_QOS, STREAM_QOS

from mass_estimator.config import MassEstimate
from mass_estimator.conversions import (altitude_terms_from_msg, mass_estimate_bytes,
                                        status_bytes, wrench_command_with_stamp_from_msg)
from mass_estimator.stage import (NODE_NAME, PARAMETERS, StampedWindow,
                                  build_estimator_stage)

#: Validity, std and rate of the estimate (relative to the /quad namespace).
STATUS_TOPIC = 'mass_estimator/status'


class MassEstimatorNode(TickedNode):
    """ROS wrapper of :class:`~mass_estimator.stage.EstimatorStage`."""

    def __init__(self, **kwargs):
        super().__init__(NODE_NAME, **kwargs)
        values = declare_specs(self, PARAMETERS)
        # The simulator's limit: a flow it applies is one this node follows.
        self.max_flow_kg_s = declare_specs(self, (MAX_FLOW_RATE_SPEC,))[MAX_FLOW_RATE_SPEC.name]
        reject_unknown_overrides(self)
        schedule = self.schedule
        self.stage = build_estimator_stage(values, self.vehicle, schedule,
                                           source=f'node {self.get_name()}')
        self.method = self.stage.method
        self.terms_max_age_s = self.stage.terms_max_age_s
        every = schedule.estimator_every_ticks
        dt_s = schedule.tick_period_s * every
        if self.method == 'lyapunov':
            second = InputRule('terms', schedule.position_every_ticks, Offset.PREVIOUS_DUE)
        else:
            # The command of tick k-1: the newest one that acted before odometry k.
            second = InputRule('wrench', 1, Offset.PREVIOUS_DUE)
        # kalman: decoded odometry by stamp, and the wrench commands not yet handed
        # to the stage; they are paired at the estimator tick, when (in lockstep) the
        # odometry of every command's tick is surely in.
        capacity = 4 * every + 16
        self._odometry = StampedWindow(capacity)
        self._wrenches = StampedWindow(capacity)
        self.counters['stale_terms'] = 0

        self.start_schedule(every, [InputRule('odom'), second], trigger='odom')
        self.add_odometry_input(
            'odom', on_odometry=self._keep_odometry if self.method == 'kalman' else None)
        if self.method == 'lyapunov':
            self.add_input('terms', Vector3Stamped, topics.POSITION_CTRL_ALTITUDE_TERMS,
                           altitude_terms_from_msg, decode=decode_vector3_stamped)
        else:
            self.add_input('wrench', WrenchStamped, topics.WRENCH_CMD, self._parse_wrench,
                           on_accepted=self._keep_wrench)
        if self.stage.flow is not None:
            self.counters['flows_applied'] = 0
            self.create_subscription(JointTrajectory, topics.PAYLOAD_FLOW, self._on_flow,
                                     EVENT_QOS)
        self.pub_mass = self.create_output(InertiaStamped, topics.MASS_ESTIMATE)
        self.pub_status = self.create_publisher(Vector3Stamped, STATUS_TOPIC, STREAM_QOS)
        self.get_logger().info(f'{self.method} mass estimate at {1.0 / dt_s:g} Hz from '
                               f'{self.stage.mass_kg:g} kg, {self.mode} mode')

    # -- parsing (validation in the conversions; the windows keep the history) --
    def _keep_odometry(self, stamp_ns: int, odometry: tuple) -> None:
        if self.method == 'kalman':
            self._odometry.add(stamp_ns, odometry)

    def _parse_wrench(self, msg: WrenchStamped):
        return wrench_command_with_stamp_from_msg(msg, self.limits)[1]

    def _keep_wrench(self, stamp_ns: int, wrench) -> None:
        # Only commands the input path accepted (valid, in time order) reach the filter.
        self._wrenches.add(stamp_ns, wrench)

    def _hand_over_wrenches(self, stamp_ns: int) -> None:
        """Give the stage the commands before this tick with the odometry of their stamps.

        (None if unknown.) A command stamped at or after the tick waits for the
        next one: it acts over the next period.
        """
        for command_ns, wrench in self._wrenches.take_before(stamp_ns):
            if not self.stage.add_wrench(command_ns, wrench, self._odometry.get(command_ns)):
                # In the summary only once it happens (lockstep never refuses one).
                self.counters['refused_wrenches'] = self.stage.refused_wrenches
                self.throttled.warn('refused_wrench', f'{self.stage.last_refusal} '
                                    f'(stamp {command_ns} ns): not averaged')
        self._odometry.drop_before(stamp_ns)

    def _on_flow(self, msg: JointTrajectory) -> None:
        """Eq. (33)'s a: the commanded flow, from its stamp (zero: from now) on."""
        try:
            stamp_ns = received_stamp_ns(msg.header.stamp)
            profile = payload_flow_from_msg(msg, self.max_flow_kg_s)
            start_ns = stamp_ns or self.get_clock().now().nanoseconds
            self.stage.flow.add(start_ns, profile)
        except ValueError as exc:          # InvalidMessage, or out of time order
            self.reject(topics.PAYLOAD_FLOW, str(exc))
            return
        self.counters['flows_applied'] += 1
        peak = max(rate for _, rate in profile)
        self.get_logger().info(f'{self.at(start_ns)}flow of {len(profile)} point'
                               f'{"s" * (len(profile) != 1)} (peak {peak:g} kg/s) from '
                               f't = {start_ns * 1e-9:.3f} s: a of Eq. (33) follows it')

    # -- estimation ------------------------------------------------------
    def on_tick(self, tick, stamp_ns, inputs) -> None:
        odometry, second = inputs
        if odometry is None:
            return   # realtime, before the first odometry
        if self.method == 'kalman':
            self._hand_over_wrenches(stamp_ns)
            second = None
        estimate = self.guarded_step(f'{self.method} estimator',
                                     lambda: self.stage.step(stamp_ns, odometry, second),
                                     _finite_estimate)
        if estimate is None:
            # The core refused the step (its state unchanged): hold m_hat, flagged invalid.
            estimate = MassEstimate(self.stage.mass_kg, False, math.nan, 0.0)
        self.pub_mass.publish(mass_estimate_bytes(stamp_ns, estimate))
        self.pub_status.publish(status_bytes(stamp_ns, estimate))
        if self.stage.last_stale_age_s is not None:
            self.counters['stale_terms'] = self.stage.stale_terms
            self.throttled.warn('stale_terms', (
                f'altitude terms are {self.stage.last_stale_age_s:.3f} s old (limit '
                f'{self.terms_max_age_s:g} s): m_hat follows the known rate only'))


def _finite_estimate(estimate: MassEstimate) -> bool:
    # std_kg is NaN by design for the Lyapunov law.
    return math.isfinite(estimate.mass_kg) and math.isfinite(estimate.rate_kg_s)


def main(args=None) -> int:
    """Entry point of ``mass_estimator_node``."""
    return run_node(MassEstimatorNode, args)


if __name__ == '__main__':
    sys.exit(main())
