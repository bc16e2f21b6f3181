"""One mass-estimator tick, from decoded inputs to m_hat. Pure.

``mass_estimator_node`` and the offline engine in ``quad_sim`` both run this
module: the node declares :data:`PARAMETERS`, builds the stage with
:func:`build_estimator_stage`, hands it every wrench command
(:meth:`EstimatorStage.add_wrench`) and, at each due tick, the decoded
odometry and the position controller's altitude terms
(:meth:`EstimatorStage.step`); the engine makes the same calls with the same
values, so both compute the same m_hat to the last bit.

Time model (docs/design.md section 4, step 2)
    ``lyapunov``: Eq. (34) integrates the altitude terms of the position
    controller's previous due tick; none at tick 0 (m_hat then follows the
    known rate a only), and terms older than ``terms_max_age_s`` are not
    integrated (a silent controller must not make m_hat drift to a bound).
    With ``mass_rate_from_flow``, a of each period is what the commanded
    flows release over it (:class:`CommandedFlow`, fed by the node from
    ``/quad/payload/flow``); the offline engine refuses the option.
    ``kalman``: the measurement matrix is the mean of U1 cos(phi) cos(theta)
    over the wrench commands stamped in [t_prev, t_k) (t_prev the previous
    estimator tick): the commands that acted while the velocity changed from
    v_prev to v_k. Each command is paired with the attitude of the odometry
    of its own tick when known, else with the current odometry's. The
    commands come in stamp order, each at or after the previous estimator
    tick and before the next one is stepped (the stage keeps their running
    sum, not the commands); :meth:`EstimatorStage.add_wrench` refuses any
    other, and says why.

The per-tick math is compiled (:mod:`mass_estimator.kernel`); the stage holds
the one-row record it steps and turns a refused step into ``ValueError``.
"""

from __future__ import annotations

import math
from typing import Any, Mapping, NamedTuple, Optional

import numpy as np

from quad_common import flow
from quad_common.config import ConfigError, Schedule, VehicleParams
from quad_common.param_spec import ParamSpec, field_specs, from_section
from quad_common.state import Odometry

from mass_estimator import kernel
from mass_estimator.config import HoverThrustKfParams, LyapunovMassParams, MassEstimate
from mass_estimator.hover_thrust_kf import HoverThrustKalmanFilter
from mass_estimator.lyapunov import LyapunovMassEstimator

__all__ = [
    'AltitudeTermsSample',
    'CommandedFlow',
    'EstimatorStage',
    'METHODS',
    'NODE_NAME',
    'PARAMETERS',
    'StampedWindow',
    'build_estimator_stage',
]

NODE_NAME = 'mass_estimator'
METHODS = ('lyapunov', 'kalman')

PARAMETERS: tuple[ParamSpec, ...] = (
    ParamSpec('method', 'lyapunov', 'lyapunov: the paper\'s adaptive law (Eq. 34, needs the '
              'position controller\'s altitude terms); kalman: hover-thrust filter on '
              'odometry and wrench commands', choices=METHODS),
    ParamSpec('initial_mass_kg', 9.0, 'm_hat at start, kg (default: the airframe mass of '
              'Table 1; must lie within the vehicle\'s [airframe, maximum take-off] mass)',
              0.0, 1000.0),
    ParamSpec('terms_max_age_s', 0.1, 'lyapunov: altitude terms older than this are not '
              'integrated, s', 0.0, 60.0),
    ParamSpec('mass_rate_from_flow', False, 'lyapunov: a of Eq. (33) is the mass the flow '
              'commanded on /quad/payload/flow releases over each period (lyapunov.'
              'known_mass_rate_kg_s must then be 0); false: the constant a'),
    *field_specs(LyapunovMassParams(), 'lyapunov'),
    *field_specs(HoverThrustKfParams(), 'kalman'),
)


# -- inputs -------------------------------------------------------------------
class AltitudeTermsSample(NamedTuple):
    """One ``/quad/position_controller/altitude_terms`` sample.

    Attributes
    ----------
    stamp_ns : int
        The controller tick the terms belong to, ns.
    z8_m_s : float, m/s
        Altitude rate error.
    bracket_z_m_s2 : float, m/s^2
        B_z of Eq. (32), including + g.
    z7_m : float, m
        Altitude error.
    """

    stamp_ns: int
    z8_m_s: float
    bracket_z_m_s2: float
    z7_m: float


class StampedWindow:
    """Values keyed by stamp (ns) over the last few estimator periods (the node's pairing).

    Bounded: beyond ``capacity`` entries the oldest goes (inputs that keep
    arriving while no tick is computed cannot grow it).
    """

    def __init__(self, capacity: int):
        self._items: dict[int, Any] = {}
        self._capacity = capacity

    def __len__(self) -> int:
        return len(self._items)

    def add(self, stamp_ns: int, value: Any) -> None:
        """Store ``value`` at ``stamp_ns`` (a repeated stamp replaces)."""
        self._items[stamp_ns] = value
        if len(self._items) > self._capacity:
            del self._items[min(self._items)]

    def get(self, stamp_ns: int, default: Any = None) -> Any:
        """The value stored at exactly ``stamp_ns``, else ``default``."""
        return self._items.get(stamp_ns, default)

    def take_before(self, stamp_ns: int) -> list[tuple[int, Any]]:
        """Every (stamp, value) stamped before ``stamp_ns``, in stamp order; they are removed."""
        items = sorted((item for item in self._items.items() if item[0] < stamp_ns),
                       key=lambda item: item[0])
        for stamp, _ in items:
            del self._items[stamp]
        return items

    def drop_before(self, stamp_ns: int) -> None:
        """Forget everything stamped before ``stamp_ns``."""
        for stamp in [s for s in self._items if s < stamp_ns]:
            del self._items[stamp]


class CommandedFlow:
    """The flow commands the vehicle was given, as Eq. (33)'s known mass rate.

    Each ``/quad/payload/flow`` profile takes over from its start time
    (``header.stamp``, or the receipt time for a zero stamp), as it does on
    the plant (:mod:`quad_common.flow`, the same exact integral). What the
    flow releases over an estimator period is what the mass loses over it,
    as long as there is payload left: the commanded rate is known, the tank
    level is not (past empty, m_hat stops at the airframe mass bound).
    """

    def __init__(self):
        self._profiles: list[tuple[float, np.ndarray]] = []    # (start_s, table), in order

    def __len__(self) -> int:
        return len(self._profiles)

    def add(self, start_ns: int, points) -> None:
        """Take a validated profile ((time_from_start_s, rate_kg_s), ...) from ``start_ns``.

        Raises
        ------
        ValueError
            It starts before the newest profile does (events take effect in
            time order), or has more points than :data:`quad_common.flow.FLOW_CAPACITY`.
        """
        start_s = start_ns * 1e-9
        if self._profiles and start_s < self._profiles[-1][0]:
            raise ValueError(f'flow starting at {start_s:.6f} s is before the newest one, '
                             f'from {self._profiles[-1][0]:.6f} s (out of time order)')
        self._profiles.append((start_s, flow.flow_table(start_s, points)))

    def released_kg(self, t0_ns: int, t1_ns: int) -> float:
        """Mass the commanded flows release over [t0, t1], kg (exact; 0 with none)."""
        t0_s, t1_s = t0_ns * 1e-9, t1_ns * 1e-9
        profiles = self._profiles
        while len(profiles) > 1 and profiles[1][0] <= t0_s:
            del profiles[0]                 # superseded before this window
        total = 0.0
        for j, (start_s, table) in enumerate(profiles):
            end_s = profiles[j + 1][0] if j + 1 < len(profiles) else math.inf
            lo, hi = max(t0_s, start_s), min(t1_s, end_s)
            if hi > lo:
                total += (flow.table_cumulative_kg(table, 0, hi)
                          - flow.table_cumulative_kg(table, 0, lo))
        return total


# -- the stage ----------------------------------------------------------------
class EstimatorStage:
    """The input pairing and timing rules around one mass estimator.

    Parameters
    ----------
    method : str
        ``lyapunov`` or ``kalman``.
    estimator : LyapunovMassEstimator or HoverThrustKalmanFilter
        Its record (parameters and state) becomes the stage's.
    terms_max_age_s : float, s
        ``lyapunov``: terms older than this (relative to the tick) are not
        integrated.
    mass_rate_from_flow : bool
        ``lyapunov``: a of Eq. (33) from the commanded flows handed to
        :attr:`flow` (:meth:`known_mass_rate_kg_s`), not the constant
        ``lyapunov.known_mass_rate_kg_s`` (which must then be 0).

    Attributes
    ----------
    record : ndarray of :data:`~mass_estimator.kernel.ESTIMATOR`, one row
        What the kernels step (``BatchRun`` copies it).
    flow : CommandedFlow or None
        The commanded flows (``mass_rate_from_flow``), else None.
    stale_terms : int
        How many times terms were refused as too old.
    last_stale_age_s : float or None, s
        Age of the terms refused at the last step (None if none were).
    refused_wrenches : int
        Wrench commands :meth:`add_wrench` refused.
    last_refusal : str or None
        Why the newest of them was.
    """

    def __init__(self, method: str, estimator, terms_max_age_s: float,
                 mass_rate_from_flow: bool = False):
        if method not in METHODS:
            raise ValueError(f'method must be one of {", ".join(METHODS)}, got {method!r}')
        expected = LyapunovMassEstimator if method == 'lyapunov' else HoverThrustKalmanFilter
        if not isinstance(estimator, expected):
            raise ValueError(f'method {method!r} needs a {expected.__name__}, '
                             f'got {type(estimator).__name__}')
        self.method = method
        self.estimator = estimator
        self.record = estimator.record
        self.terms_max_age_s = float(terms_max_age_s)
        self.record['params']['terms_max_age_ns'] = self.terms_max_age_s * 1e9
        self.stale_terms = 0
        self.last_stale_age_s: Optional[float] = None
        self.refused_wrenches = 0
        self.last_refusal: Optional[str] = None
        self._lyapunov = method == 'lyapunov'
        self._known_mass_rate_kg_s = float(estimator.params.known_mass_rate_kg_s
                                           if self._lyapunov else 0.0)
        if mass_rate_from_flow and not self._lyapunov:
            raise ConfigError('', 'mass_rate_from_flow', 'is a lyapunov option (the Kalman '
                              'filter has no known rate a)')
        if mass_rate_from_flow and self._known_mass_rate_kg_s != 0.0:
            raise ConfigError('', 'mass_rate_from_flow', 'and lyapunov.known_mass_rate_kg_s = '
                              f'{self._known_mass_rate_kg_s!r} are two sources of a; set one')
        #: The commanded flows, when they are a of Eq. (33) (None: the constant a).
        self.flow: Optional[CommandedFlow] = CommandedFlow() if mass_rate_from_flow else None
        self._period_ns = round(estimator.dt_s * 1e9)
        self._warm()

    def _warm(self) -> None:
        """Load the kernels now (not inside a deadline), on a scratch copy of the record."""
        scratch = self.record.copy()
        if self._lyapunov:
            kernel.lyapunov_step(scratch, 0, 1, 1.0, True, 0, 0.0, 0.0, 0.0)
        else:
            kernel.estimator_add_wrench(scratch, 0, 0, 0.0, True, 0.0, 0.0, 0.0, 1.0)
            kernel.kalman_step(scratch, 0, 1, 1.0, 0.0, 0.0, 0.0, 1.0, 0.0, 0.0, 0.0)

    @property
    def mass_kg(self) -> float:
        """The newest good m_hat, kg (held through a refused step)."""
        return float(self.record['state']['estimate']['mass_kg'][0])

    @property
    def previous_tick_ns(self) -> Optional[int]:
        """Stamp of the newest tick stepped, ns (None before the first)."""
        state = self.record['state'][0]
        return int(state['previous_tick_ns']) if state['has_previous_tick'] else None

    def add_wrench(self, stamp_ns: int, wrench, odometry: Optional[Odometry] = None) -> bool:
        """Record the wrench command of one tick (``kalman``; ignored by ``lyapunov``).

        Parameters
        ----------
        stamp_ns : int
            The command's stamp (its tick), ns: at or after the previous
            estimator tick, after the previous command, before the next
            estimator tick.
        wrench : (4,) sequence
            (U1 N, U2, U3, U4 N m); U1 is used.
        odometry : tuple or None
            The decoded odometry of the same tick (the state the command was
            computed from and applied at); None when it is not known (realtime,
            where stamps of different nodes do not coincide): the odometry of
            the estimator tick is used instead.

        Returns
        -------
        bool
            False if the command was refused (stamped before the previous
            estimator tick, not after the previous command, or non-finite);
            counted in ``refused_wrenches``. A command stamped at or after
            the next estimator tick makes that step fail.
        """
        if self._lyapunov:
            return True
        if odometry is None:
            status = kernel.estimator_add_wrench(self.record, 0, stamp_ns, float(wrench[0]), False,
                                                 0.0, 0.0, 0.0, 1.0)
        else:
            qx, qy, qz, qw = odometry[1]
            status = kernel.estimator_add_wrench(self.record, 0, stamp_ns, float(wrench[0]), True,
                                                 qx, qy, qz, qw)
        if status:
            self.refused_wrenches += 1
            self.last_refusal = kernel.STATUS_MESSAGES[status]
            return False
        return True

    def step(self, stamp_ns: int, odometry: Odometry,
             altitude_terms: Optional[tuple]) -> MassEstimate:
        """m_hat of one due tick.

        Parameters
        ----------
        stamp_ns : int
            t_k, ns.
        odometry : tuple
            The decoded odometry of tick k: (position_m (3,) world,
            quaternion_xyzw (4,), velocity_body_m_s (3,) ``base_link``,
            body_rates_rad_s (3,)), as ``quad_common.conversions.odometry_from_msg``
            returns it.
        altitude_terms : tuple or None
            ``lyapunov``: (stamp_ns, z8_m_s, bracket_z_m_s2, z7_m) of the
            position controller's previous due tick (an
            :class:`AltitudeTermsSample` or a plain tuple), None before it has
            run. Ignored by ``kalman``.

        Returns
        -------
        MassEstimate

        Raises
        ------
        ValueError
            The kernel refused the step (a non-finite value, or a wrench
            command not before this tick); the estimate is held.
        """
        position, quaternion, velocity, _ = odometry
        if self._lyapunov:
            a = self.known_mass_rate_kg_s(stamp_ns)
            if altitude_terms is None:
                out = kernel.lyapunov_step(self.record, 0, stamp_ns, position[2], False, 0,
                                           0.0, 0.0, a)
            else:
                terms_ns, z8_m_s, bracket_z_m_s2, _ = altitude_terms
                out = kernel.lyapunov_step(self.record, 0, stamp_ns, position[2], True,
                                           terms_ns, z8_m_s, bracket_z_m_s2, a)
            if out[5] >= 0:
                self.stale_terms += 1
                self.last_stale_age_s = out[5] * 1e-9
            else:
                self.last_stale_age_s = None
        else:
            out = kernel.kalman_step(self.record, 0, stamp_ns, position[2], *quaternion,
                                     *velocity)
        return kernel.checked_estimate(out)

    def known_mass_rate_kg_s(self, stamp_ns: int) -> float:
        """a of Eq. (33) for the period ending at ``stamp_ns``, kg/s.

        The constant ``lyapunov.known_mass_rate_kg_s``, or with
        ``mass_rate_from_flow`` minus the mass the commanded flows release
        over [t_k - dt, t_k], divided by dt: the Euler step of Eq. (34) then
        takes off exactly what the plant lost over the period since the
        previous estimate.
        """
        if self.flow is None:
            return self._known_mass_rate_kg_s
        return -self.flow.released_kg(stamp_ns - self._period_ns, stamp_ns) / self.estimator.dt_s


# -- building -------------------------------------------------------------------
def build_estimator_stage(values: Mapping[str, Any], vehicle: VehicleParams,
                          schedule: Schedule,
                          source: str = f'node {NODE_NAME}') -> EstimatorStage:
    """The estimator and its input rules from resolved parameter values.

    Parameters
    ----------
    values : Mapping[str, Any]
        Every name of :data:`PARAMETERS` with its checked value (what
        ``declare_specs`` or ``param_spec.resolve`` return).
    vehicle : VehicleParams
        Mass bounds (airframe, maximum take-off) and g.
    schedule : Schedule
        Estimator and position-controller periods.
    source : str
        Named in error messages.

    Raises
    ------
    ConfigError
        Naming the parameter (``lyapunov.gamma``, ``initial_mass_kg``,
        ``terms_max_age_s``, ...). Both sets are validated whichever method
        is selected.
    """
    lyapunov_params = from_section(LyapunovMassParams, values, 'lyapunov', source)
    kalman_params = from_section(HoverThrustKfParams, values, 'kalman', source)
    initial_mass_kg = values['initial_mass_kg']
    low, high = vehicle.airframe_mass_kg, vehicle.max_takeoff_mass_kg
    if not low <= initial_mass_kg <= high:
        raise ConfigError(source, 'initial_mass_kg', f'is {initial_mass_kg!r}; must be in '
                          f'[{low}, {high}] (the vehicle\'s airframe to maximum take-off mass)')
    every = schedule.estimator_every_ticks
    dt_s = schedule.tick_period_s * every
    position_period_s = schedule.tick_period_s * schedule.position_every_ticks
    terms_max_age_s = values['terms_max_age_s']
    if terms_max_age_s < position_period_s:
        # In lockstep the terms used are always one controller period old.
        raise ConfigError(source, 'terms_max_age_s',
                          f'is {terms_max_age_s!r}; must be >= the position controller '
                          f'period, {position_period_s:g} s')
    if values['method'] == 'lyapunov':
        estimator = LyapunovMassEstimator.from_vehicle(vehicle, lyapunov_params,
                                                       initial_mass_kg, dt_s)
    else:
        estimator = HoverThrustKalmanFilter.from_vehicle(vehicle, kalman_params,
                                                         initial_mass_kg, dt_s)
    try:
        return EstimatorStage(values['method'], estimator, terms_max_age_s,
                              values['mass_rate_from_flow'])
    except ConfigError as exc:
        raise ConfigError(source, exc.key, exc.problem) from exc
