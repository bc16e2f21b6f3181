"""One position-controller tick, from decoded inputs to the setpoint command. Pure.

``position_controller_node`` and the offline engine in ``quad_sim`` both run
this module: the node declares :data:`PARAMETERS`, builds the stage with
:func:`build_position_stage`, hands it the raw setpoint values of each message
(:meth:`PositionStage.queue_pose`, :meth:`PositionStage.queue_trajectory`)
and the decoded odometry of each due tick (:meth:`PositionStage.step`); the
engine makes the same calls with the same values, and the batch engine flies
the stage's arrays (:attr:`PositionStage.arrays`) through the same compiled
tick (:func:`ib_position_controller.kernel.position_step`). One code path for
the arithmetic is what makes the offline trajectory equal the lockstep ROS run's.

Setpoint semantics (docs/design.md section 3)
    Each setpoint is validated when it is queued (finite, unit quaternion,
    inside the flight box, trajectory timing): a bad one raises
    :class:`InvalidSetpoint`, whose text starts with the message field and
    names the value. A valid one is buffered and applied at the first due
    tick at or after its stamp (a zero stamp: the next tick; one stamped at
    or before the newest tick already handled: the next tick, reported
    late). One stamped before the newest setpoint already applied (pose or
    trajectory) is refused: it would undo a newer one. A trajectory's
    ``time_from_start`` counts from its stamp (from the tick it is applied
    at for a zero stamp). Before any setpoint the reference holds the
    position (clipped to the box) and yaw of the first odometry.
"""

from __future__ import annotations

import bisect
import math
import numbers
from typing import Any, Mapping, NamedTuple, Optional, Sequence

import numpy as np

from quad_common.config import ConfigError, VehicleParams
from quad_common.lockstep import out_of_order
from quad_common.limits import MAX_ACCELERATION_M_S2, MAX_SPEED_M_S, norm_beyond
from quad_common.param_spec import ParamSpec, field_specs, from_section
from quad_common.rotations import (NotUnitQuaternion, quaternion_to_euler,
                                   rotate_body_to_world, unit_quaternion)
from quad_common.state import Odometry

from ib_position_controller import kernel
from ib_position_controller.backstepping import (BacksteppingGains, CompiledController,
                                                 ConversionParams,
                                                 IntegralBacksteppingController, Output,
                                                 PositionCommand,
                                                 command_from_output, raise_for_status)
from ib_position_controller.geofence import DEFAULT_HOLD_INSET_M, DEFAULT_MARGIN_M
from ib_position_controller.pid_position import PidPositionController, PidPositionGains
from ib_position_controller.reference import (FlightBoxError, PositionReference,
                                              ReferenceParams, TrajectoryPoint,
                                              grown_knots, trajectory_points_array)

__all__ = [
    'CONTROLLERS',
    'ControllerState',
    'InvalidSetpoint',
    'NODE_NAME',
    'PARAMETERS',
    'POSE',
    'PoseSetpoint',
    'PositionStage',
    'PositionStep',
    'TRAJECTORY',
    'TrajectorySetpoint',
    'build_position_stage',
    'controller_state',
    'decode_pose',
    'decode_trajectory',
    'yaw_from_quaternion',
]

NODE_NAME = 'position_controller'
CONTROLLERS = ('ib', 'pid')

#: Setpoint kinds of the stage's queue.
POSE = 'pose'
TRAJECTORY = 'trajectory'

PARAMETERS: tuple[ParamSpec, ...] = (
    ParamSpec('controller', 'ib', 'ib: integral backstepping with adaptive D_hat and the '
              'estimated mass; pid: classic PID with a fixed nominal mass',
              choices=CONTROLLERS),
    *field_specs(BacksteppingGains(), 'ib'),
    *field_specs(PidPositionGains(), 'pid'),
    *(spec for spec in field_specs(ConversionParams()) if spec.name == 'tilt_max_rad'),
    ParamSpec('nominal_mass_kg', 25.0,
              'pid: the fixed mass the thrust is computed with (the scenario\'s initial '
              'mass); ib: m_hat until the first estimate arrives, kg; must lie within the '
              'vehicle\'s [airframe, maximum take-off] mass', 0.0, 1000.0),
    *field_specs(ReferenceParams(), 'flight_box'),
    ParamSpec('geofence.enabled', True,
              'hold inside the flight box when the measured position leaves it '
              '(ib_position_controller.geofence)'),
    ParamSpec('geofence.hold_inset_m', DEFAULT_HOLD_INSET_M,
              'the geofence holds this far inside the face the vehicle crossed, m',
              0.0, 100.0),
    ParamSpec('geofence.margin_m', DEFAULT_MARGIN_M,
              'a breach is a measured position more than this outside the box, m '
              '(a few times the state estimate\'s error)', 0.0, 100.0),
)


# -- inputs -------------------------------------------------------------------
class InvalidSetpoint(ValueError):
    """A setpoint is refused: non-finite, not a unit quaternion, badly timed, off the box.

    The message starts with the message field (``pose.position``,
    ``points[2].time_from_start``, ...) and names the value.
    """


class ControllerState(NamedTuple):
    """Measured state as the position controllers take it.

    Attributes
    ----------
    position_m : (3,) tuple, m, world
    velocity_m_s : (3,) tuple, m/s, world (the odometry twist is in ``base_link``)
    attitude_rpy_rad : (3,) tuple, rad, ZYX (roll, pitch, yaw)
    """

    position_m: tuple
    velocity_m_s: tuple
    attitude_rpy_rad: tuple


class PoseSetpoint(NamedTuple):
    """A validated ``/quad/setpoint/pose``: position (3,) m in ``world``, yaw rad."""

    stamp_ns: int
    position_m: tuple
    yaw_rad: float


class TrajectorySetpoint(NamedTuple):
    """A validated ``/quad/setpoint/trajectory``; point times are from ``stamp_ns``."""

    stamp_ns: int
    points: tuple


def controller_state(odometry) -> ControllerState:
    """Decoded odometry -> position, world velocity and ZYX attitude.

    Parameters
    ----------
    odometry : tuple
        (position_m (3,) world, quaternion_xyzw (4,) unit, velocity_body_m_s (3,)
        ``base_link``, body_rates_rad_s (3,)), as
        ``quad_common.conversions.odometry_from_msg`` returns it.
    """
    position, quaternion, velocity_body, _ = odometry
    return ControllerState(position, rotate_body_to_world(quaternion, velocity_body),
                           quaternion_to_euler(*quaternion))


def _finite(field: str, values: Sequence[float], size: int) -> tuple[float, ...]:
    """``values`` as floats; InvalidSetpoint naming ``field`` if not ``size`` finite numbers."""
    try:
        values = tuple(float(v) for v in values)
    except (TypeError, ValueError) as exc:
        raise InvalidSetpoint(f'{field} is {values!r} (must be {size} numbers)') from exc
    if len(values) != size:
        raise InvalidSetpoint(f'{field} has {len(values)} values (must be {size})')
    for i, v in enumerate(values):
        if not math.isfinite(v):
            suffix = f'[{i}]' if size > 1 else ''
            raise InvalidSetpoint(f'{field}{suffix} is {v} (must be finite)')
    return values


def _plausible_norm(field: str, values: tuple, limit: float, unit: str) -> None:
    """InvalidSetpoint naming ``field`` if the norm of ``values`` exceeds ``limit``."""
    problem = norm_beyond(field, values, limit, unit)
    if problem is not None:
        raise InvalidSetpoint(problem)


def yaw_from_quaternion(field: str, quaternion_xyzw) -> float:
    """ZYX yaw (rad) of a setpoint orientation (x, y, z, w) as it is in the message.

    Roll and pitch of a position setpoint carry no meaning and are ignored.
    An all-zero orientation (a message typed in a terminal) means yaw 0;
    otherwise the quaternion must be finite and of unit norm (within
    :func:`~quad_common.rotations.unit_quaternion`'s tolerance), and is
    normalised before the yaw is taken.

    Raises
    ------
    InvalidSetpoint
        Naming ``field`` and the offending component or norm.
    """
    xyzw = _finite(field, quaternion_xyzw, 4)
    if xyzw == (0.0, 0.0, 0.0, 0.0):
        return 0.0
    try:
        unit = unit_quaternion(xyzw, field)
    except NotUnitQuaternion as exc:
        raise InvalidSetpoint(str(exc)) from exc
    return quaternion_to_euler(*unit)[2]


def _inside_box(field: str, position_m: tuple, reference) -> tuple:
    try:
        return reference.check_position(field, position_m)
    except FlightBoxError as exc:
        low, high = exc.box
        raise InvalidSetpoint(f'{field}.{exc.axis} is {exc.value:g} m (outside the flight box '
                              f'{exc.axis} in [{low:g}, {high:g}] m)') from exc


def _stamp(stamp_ns: int) -> int:
    if isinstance(stamp_ns, bool) or not isinstance(stamp_ns, numbers.Integral) or \
            stamp_ns < 0:
        raise InvalidSetpoint(f'header.stamp is {stamp_ns!r} ns (must be an integer >= 0)')
    return int(stamp_ns)


def _duration_s(time_s: float) -> float:
    """``time_s`` on the whole-nanosecond grid of a builtin_interfaces/Duration, s.

    A message carries ``sec`` and ``nanosec``; rounding here makes a time
    given as a float (offline engine) exactly what the same time decoded
    from a message (``sec + nanosec * 1e-9``) is.
    """
    sec, nanosec = divmod(int(round(time_s * 1e9)), 1_000_000_000)
    return sec + nanosec * 1e-9


def decode_pose(stamp_ns: int, position_m, quaternion_xyzw_raw,
                reference) -> PoseSetpoint:
    """Validated pose setpoint from the raw message values.

    Parameters
    ----------
    stamp_ns : int
        ``header.stamp``, ns (0: at the next tick).
    position_m : (3,) sequence, m, world
        ``pose.position``; must be finite and inside the flight box.
    quaternion_xyzw_raw : (4,) sequence
        ``pose.orientation`` as in the message (see :func:`yaw_from_quaternion`).
    reference : ReferenceParams or ReferenceGenerator
        The flight box (anything with ``check_position``).

    Raises
    ------
    InvalidSetpoint
    """
    stamp_ns = _stamp(stamp_ns)
    position = _finite('pose.position', position_m, 3)
    yaw_rad = yaw_from_quaternion('pose.orientation', quaternion_xyzw_raw)
    return PoseSetpoint(stamp_ns, _inside_box('pose.position', position, reference), yaw_rad)


def decode_trajectory(stamp_ns: int, points, reference) -> TrajectorySetpoint:
    """Validated trajectory setpoint from the raw message values.

    Parameters
    ----------
    stamp_ns : int
        ``header.stamp``, ns: time 0 of the points (0: the tick it is applied at).
    points : sequence of tuple
        Per point ``(time_from_start_s, position_m (3,), quaternion_xyzw_raw (4,),
        velocity_m_s (3,), acceleration_m_s2 (3,))``: ``transforms[0]``
        translation and rotation, ``velocities[0].linear`` and
        ``accelerations[0].linear`` (world). Times must be >= 0 and strictly
        increasing; every position inside the flight box.
    reference : ReferenceParams or ReferenceGenerator
        The flight box (anything with ``check_position``).

    Raises
    ------
    InvalidSetpoint
    """
    stamp_ns = _stamp(stamp_ns)
    if len(points) == 0:
        raise InvalidSetpoint('points is empty (need at least one point)')
    decoded = []
    previous_s = -math.inf
    for i, (time_from_start_s, position_m, quaternion_raw, velocity, acceleration) in \
            enumerate(points):
        (time_s,) = _finite(f'points[{i}].time_from_start', (time_from_start_s,), 1)
        time_s = _duration_s(time_s)
        if time_s < 0.0:
            raise InvalidSetpoint(f'points[{i}].time_from_start is {time_s:g} s '
                                  '(must be >= 0)')
        if time_s <= previous_s:
            raise InvalidSetpoint(f'points[{i}].time_from_start is {time_s:g} s (must be '
                                  f'after the previous point, {previous_s:g} s)')
        previous_s = time_s
        field = f'points[{i}].transforms[0].translation'
        position = _inside_box(field, _finite(field, position_m, 3), reference)
        yaw_rad = yaw_from_quaternion(f'points[{i}].transforms[0].rotation', quaternion_raw)
        velocity = _finite(f'points[{i}].velocities[0].linear', velocity, 3)
        _plausible_norm(f'points[{i}].velocities[0].linear', velocity, MAX_SPEED_M_S, 'm/s')
        acceleration = _finite(f'points[{i}].accelerations[0].linear', acceleration, 3)
        _plausible_norm(f'points[{i}].accelerations[0].linear', acceleration,
                        MAX_ACCELERATION_M_S2, 'm/s^2')
        decoded.append(TrajectoryPoint(time_s, position, velocity, acceleration, yaw_rad))
    return TrajectorySetpoint(stamp_ns, tuple(decoded))


# -- the stage ----------------------------------------------------------------
class PositionStep(NamedTuple):
    """Result of one tick.

    Attributes
    ----------
    command : PositionCommand
        The controller's output (attitude and thrust setpoints, D_hat, terms).
    reference : PositionReference
        The reference sampled at this tick.
    warnings : tuple of str
        One-off conditions the node logs (first odometry outside the box,
        no mass estimate yet).
    """

    command: PositionCommand
    reference: PositionReference
    warnings: tuple


def _clip_to_box(position_m, params: ReferenceParams) -> tuple:
    """The point of the flight box nearest to ``position_m`` (3,) m."""
    return tuple(min(max(p, low), high) for p, (low, high) in zip(position_m, params.box))


class PositionStage:
    """Setpoint buffering, the reference and one position controller.

    The tick is :func:`ib_position_controller.kernel.position_step` on the
    stage's arrays (:attr:`arrays`); this class validates and queues the
    setpoints and turns the kernel's output and status into a
    :class:`PositionStep` or a :class:`~ib_position_controller.backstepping.CoreFault`.

    Parameters
    ----------
    controller : IntegralBacksteppingController or PidPositionController
        Its parameter and state row is the stage's (the stage flies it).
    reference_params : ReferenceParams
        The flight box.
    uses_estimate : bool
        The controller takes the estimated mass (``ib``); else (``pid``) it
        flies its own fixed mass and ``mass_estimate_kg`` is ignored.
    nominal_mass_kg : float, kg
        m_hat for ``ib`` until the first estimate arrives.

    Attributes
    ----------
    processed_ns : int
        Stamp of the newest tick stepped, ns (-1 before the first): the
        ``processed_ns`` a receiver passes to the ``queue_*`` methods.
    setpoints_applied, late_setpoints : int
        Counters.
    """

    def __init__(self, controller: CompiledController, reference_params: ReferenceParams,
                 uses_estimate: bool, nominal_mass_kg: float):
        self.controller = controller
        self.reference_params = reference_params.validate()
        self.uses_estimate = bool(uses_estimate)
        self.nominal_mass_kg = float(nominal_mass_kg)
        self.processed_ns = -1
        self.setpoints_applied = 0
        self.late_setpoints = 0
        self._warned_no_estimate = False
        self._position = controller.record
        self._out = self._position['out']
        row = self._position[0]
        if self.uses_estimate:
            row.params.nominal_mass_kg = self.nominal_mass_kg
        box = self.reference_params.box
        row.params.box_low_m[:] = [low for low, _ in box]
        row.params.box_high_m[:] = [high for _, high in box]
        row.reference.hold_position_m[:] = _clip_to_box((0.0, 0.0, 0.0), self.reference_params)
        row.reference.applied_stamp_ns = -1
        self._knots = np.zeros((1, 0), kernel.KNOT)
        #: (due ns, arrival number, kind, setpoint) of each row of ``_setpoints``, in order.
        self._queue: list = []
        self._arrivals = 0
        self._write_queue([])
        self._load_kernels()

    def _load_kernels(self) -> None:
        """Load (or compile) the kernels now, on copies, not within the first tick's deadline."""
        probe = kernel.stack_arrays([self.arrays])
        kernel.position_step(probe.position, 0, probe.knots, probe.setpoints, probe.points, 0,
                             0.0, 0.0, 0.0, 0.0, 0.0, 0.0, 1.0, 0.0, 0.0, 0.0, False, 0.0)
        kernel.hold_pose(probe.position, 0, 0.0, 0.0, 0.0, 0.0)

    @property
    def arrays(self) -> kernel.PositionArrays:
        """The stage's own arrays (one row), as ``kernel.position_step`` takes them.

        The batch engine copies them.
        """
        return kernel.PositionArrays(self._position, self._knots, self._setpoints, self._points)

    # -- setpoints -------------------------------------------------------
    def _write_queue(self, queue: list) -> None:
        """The setpoint rows (and their trajectories' points) of ``queue``, from row 0."""
        setpoints = np.zeros((1, len(queue)), kernel.SETPOINT)
        points: list = []
        longest = 0
        for row, (due_ns, _, kind, setpoint) in zip(setpoints[0], queue):
            row.due_ns = due_ns
            row.stamp_ns = setpoint.stamp_ns
            # A zero-stamped setpoint counts as stamped at the tick it is due.
            row.order_stamp_ns = setpoint.stamp_ns or due_ns
            if kind == POSE:
                row.kind = kernel.KIND_POSE
                row.position_m[:] = setpoint.position_m
                row.yaw_rad = setpoint.yaw_rad
            else:
                row.kind = kernel.KIND_TRAJECTORY
                row.first_point = len(points)
                row.point_count = len(setpoint.points)
                points.extend(setpoint.points)
                longest = max(longest, len(setpoint.points))
        self._queue = queue
        self._setpoints = setpoints
        self._points = trajectory_points_array(points).reshape(1, -1)
        # + 1: the reference at the start, prepended when the first point is later.
        self._knots = grown_knots(self._knots, longest + 1 if longest else 0)
        self._position[0].reference.next_setpoint = 0

    def _push(self, kind: str, setpoint, processed_ns: int) -> bool:
        """Queue a validated setpoint by its stamp (``EventQueue``'s rules); True if late."""
        applied_ns = int(self._position[0].reference.applied_stamp_ns)
        stamp_ns = setpoint.stamp_ns
        # Pose and trajectory set the same reference: one order for both.
        if stamp_ns != 0 and stamp_ns < applied_ns:
            raise InvalidSetpoint(out_of_order(
                stamp_ns, f'the setpoint stamped {applied_ns * 1e-9:.6f} s already applied'))
        late = stamp_ns != 0 and stamp_ns <= processed_ns
        due_ns = processed_ns + 1 if (stamp_ns == 0 or late) else stamp_ns
        self._arrivals += 1
        queue = self._queue[int(self._position[0].reference.next_setpoint):]
        bisect.insort(queue, (due_ns, self._arrivals, kind, setpoint))
        self._write_queue(queue)
        if late:
            self.late_setpoints += 1
        return late

    def queue_pose(self, stamp_ns: int, position_m, quaternion_xyzw_raw,
                   processed_ns: int) -> bool:
        """Validate and buffer a pose setpoint; return True if it is late.

        Parameters
        ----------
        stamp_ns : int
            Time it takes effect, ns (0: the next tick).
        position_m : (3,) sequence, m, world
        quaternion_xyzw_raw : (4,) sequence
            The orientation as in the message; only its yaw is used.
        processed_ns : int
            Time of the newest tick the receiver has handled (-1 before the
            first); a setpoint stamped at or before it is late and applied
            at the next tick.

        Raises
        ------
        InvalidSetpoint
            Nothing is buffered then.
        """
        setpoint = decode_pose(stamp_ns, position_m, quaternion_xyzw_raw, self.reference_params)
        return self._push(POSE, setpoint, processed_ns)

    def queue_trajectory(self, stamp_ns: int, points, processed_ns: int) -> bool:
        """Validate and buffer a trajectory setpoint; return True if it is late.

        ``points`` as for :func:`decode_trajectory`; ``processed_ns`` as for
        :meth:`queue_pose`. Raises :class:`InvalidSetpoint`.
        """
        setpoint = decode_trajectory(stamp_ns, points, self.reference_params)
        return self._push(TRAJECTORY, setpoint, processed_ns)

    def hold(self, position_m, yaw_rad: float) -> int:
        """Abandon the mission and hold a pose (the geofence's action).

        Discards the setpoints not yet applied and replaces the reference
        (a trajectory included) by a hold at ``position_m`` (3,) m, ``world``
        (inside the flight box), and ``yaw_rad``; a setpoint queued
        afterwards applies as usual. Returns the number of setpoints discarded.
        """
        x, y, z = self.reference_params.check_position('hold', position_m)
        discarded = self.pending_setpoints
        self._write_queue([])
        kernel.hold_pose(self._position, 0, x, y, z, float(yaw_rad))
        return discarded

    @property
    def pending_setpoints(self) -> int:
        """Number of setpoints buffered and not yet applied."""
        return len(self._queue) - int(self._position[0].reference.next_setpoint)

    # -- control ---------------------------------------------------------
    def step(self, stamp_ns: int, odometry: Odometry,
             mass_estimate_kg: Optional[float]) -> PositionStep:
        """Compute the setpoints of one due tick.

        Parameters
        ----------
        stamp_ns : int
            t_k, ns.
        odometry : tuple
            (position_m, quaternion_xyzw, velocity_body_m_s, body_rates_rad_s)
            of tick k as decoded from ``/quad/odom`` (see :func:`controller_state`).
        mass_estimate_kg : float or None, kg
            m_hat_k (``ib``); None before the first estimate (then
            ``nominal_mass_kg`` is used, with a one-off warning). Ignored by
            ``pid``.

        Returns
        -------
        PositionStep

        Raises
        ------
        CoreFault
            A ValueError: a non-finite input or mass (nothing changed but
            the setpoints due, which are applied), or a non-finite
            controller state or reference, which the kernel reset.
        """
        (px, py, pz), (qx, qy, qz, qw), (vx, vy, vz), _ = odometry
        has_mass = mass_estimate_kg is not None
        status = kernel.position_step(
            self._position, 0, self._knots, self._setpoints, self._points, stamp_ns,
            float(px), float(py), float(pz), float(qx), float(qy), float(qz), float(qw),
            float(vx), float(vy), float(vz), has_mass,
            float(mass_estimate_kg) if has_mass else 0.0)
        self.processed_ns = stamp_ns
        o = Output._make(self._out.item(0))
        self.setpoints_applied += o.setpoints_applied
        warnings = []
        if o.first_hold_clipped:
            position = tuple(float(v) for v in odometry[0])
            warnings.append(f'first odometry position {position} m is outside the flight '
                            f'box; holding {_clip_to_box(position, self.reference_params)} m '
                            'instead')
        if self.uses_estimate and not has_mass and not self._warned_no_estimate:
            self._warned_no_estimate = True
            warnings.append(f'no mass estimate yet: using nominal_mass_kg = '
                            f'{self.nominal_mass_kg:g} kg until one arrives')
        if status:
            raise_for_status(status, f'position {tuple(odometry[0])}, quaternion '
                             f'{tuple(odometry[1])}, body velocity {tuple(odometry[2])}',
                             mass_estimate_kg if self.uses_estimate else self.nominal_mass_kg)
        reference = PositionReference((o.ref_x_m, o.ref_y_m, o.ref_z_m),
                                      (o.ref_vx_m_s, o.ref_vy_m_s, o.ref_vz_m_s),
                                      (o.ref_ax_m_s2, o.ref_ay_m_s2, o.ref_az_m_s2),
                                      o.ref_yaw_rad)
        return PositionStep(command_from_output(o), reference, tuple(warnings))


# -- building -------------------------------------------------------------------
def build_position_stage(values: Mapping[str, Any], vehicle: VehicleParams, dt_s: float,
                         source: str = f'node {NODE_NAME}') -> PositionStage:
    """The controller, reference and setpoint handling from resolved parameter values.

    Parameters
    ----------
    values : Mapping[str, Any]
        Every name of :data:`PARAMETERS` with its checked value (what
        ``declare_specs`` or ``param_spec.resolve`` return).
    vehicle : VehicleParams
        Gravity, thrust ceiling and the mass range of ``nominal_mass_kg``.
    dt_s : float, s
        Controller period.
    source : str
        Named in error messages.

    Raises
    ------
    ConfigError
        Naming the parameter (``ib.c7``, ``flight_box.max_z_m``,
        ``nominal_mass_kg``, ...) and the problem. Both gain sets are
        validated whichever controller is selected.
    """
    ib_gains = from_section(BacksteppingGains, values, 'ib', source)
    pid_gains = from_section(PidPositionGains, values, 'pid', source)
    conversion = ConversionParams.from_vehicle(vehicle, {'tilt_max_rad': values['tilt_max_rad']},
                                               source)
    box = from_section(ReferenceParams, values, 'flight_box', source)
    nominal_mass_kg = values['nominal_mass_kg']
    low, high = vehicle.airframe_mass_kg, vehicle.max_takeoff_mass_kg
    if not low <= nominal_mass_kg <= high:
        raise ConfigError(source, 'nominal_mass_kg', f'is {nominal_mass_kg!r}; must be in '
                          f'[{low}, {high}] (the vehicle\'s airframe to maximum take-off mass)')
    if values['controller'] == 'ib':
        controller = IntegralBacksteppingController(ib_gains, conversion, dt_s)
    else:
        controller = PidPositionController(pid_gains, conversion, nominal_mass_kg, dt_s)
    return PositionStage(controller, box, values['controller'] == 'ib', nominal_mass_kg)
