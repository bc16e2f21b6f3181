"""Flight-test metrics of one run, from recorded signals (pure: numpy in, numbers out).

The report tool (:mod:`quad_sim.analysis.report`) reads a bag into a
:class:`RunSignals` and calls :func:`analyse_run`; every building block is
also usable on its own. No rclpy, no messages, no files.

Definitions (docs/design.md section 6, the paper's section 5)
-------------------------------------------------------
Times are sim-time seconds. Errors are reference minus measurement,
``e = r - y``, as the position controller's z7, z9, z11.

State judged: the vehicle's true state (``/quad/ground_truth/odom``, the
plant's) whenever it was recorded; the measured ``/quad/odom`` (what the
controllers see: truth plus noise, bias and latency) only when it was not
(older bags). ``RunSignals.position`` holds whichever it is and
``RunSignals.state_source`` says which. Every motion metric below (step,
altitude deviation, path, final error) uses it.

The reference comes from the recorded pose setpoints and trajectories (a
pose holds, a trajectory follows its points, cubic Hermite with velocities,
as the controller's reference generator does). If none was recorded, from a
reference series (odometry plus the controller's tracking errors).

Step response (per axis x, y, z), for the reference step at ``t_step`` (the
last pose setpoint, but not before the start of the run; without recorded
setpoints the last jump of the reference series, or the start of the run),
over the window from the step to the next reference change, mass change or
change of the external force, or the end of the run, whichever comes first
(so that the numbers describe the step response, not disturbance rejection):

- step size ``A = r - y(t_step)``;
- settling time: time after the step after which ``|e| <= 0.02 |A|`` holds
  to the end of the window (crossing interpolated between samples); None
  if it is still outside at the end (not settled);
- overshoot: ``max(sign(A) (y - r)) / |A|`` in %, 0 if the response never
  passes the reference;
- steady-state error: mean ``|e|`` over the last 2 s of the window;
- ITAE: ``integral (t - t_step) |e| dt`` over the window (trapezoidal), m s^2.

Settling time and overshoot are None on an axis whose step is below 1 mm
(a 2 % band of nothing is meaningless).

Mass changes: a drop is a decrease of the true mass by more than 0.1 kg
between consecutive samples (at the later sample's time); a flow starts at
the first segment of a ``/quad/payload/flow`` profile that releases mass and
lasts until its rate stays 0 (or to the end of the run if it never does).
The altitude deviation after a change is ``max |z - z_ref|`` from the change
to the next change or to 10 s after the change is over (for a drop: the drop
instant; for a flow: its end), whichever is first. Nothing is subtracted.
Beside it the low-passed deviation: ``max |mean(z - z_ref)|`` over the same
window, the mean taken over the samples in the trailing 0.5 s ``(t - 0.5 s,
t]`` (causal: what an observer could compute at ``t``; it includes samples
from before the change for the first 0.5 s after it). A drop lasts seconds,
sensor noise a tick: the mean keeps the first and averages the second down
(by ``sqrt(250)`` at 500 Hz), so the pass criterion
``max_altitude_deviation_after_mass_change_m`` judges the low-passed value's
change from the mass change on (``MassChange.max_altitude_change_lowpass_m``).

Mass estimate: relative error ``|m_hat - m| / m`` with the true mass held
from its last sample (exact for drops, which are published on change).
Convergence time: first time after which the error stays <= 2 %, measured
from the start of the run until the first mass change, and from each change
until the next one (or the end). Final error: mean over the last 1 s.
Peaks, in the same windows: once the estimate has first reached the true
mass (the first sample at which ``m_hat - m`` is zero or has changed sign
from the window's first sample; the approach before it is what the
convergence time describes), the peak overshoot ``max(m_hat - m)`` and
undershoot ``max(m - m_hat)``, kg and % of the true mass (each peak on its
own, floored at 0; None if the estimate never reaches the true mass). An
estimate clamped at its upper bound cannot overshoot a true mass on it.

Measurement (only when both ``/quad/odom`` and the truth were recorded):
``odom(k) - truth(k - L)`` per channel, matched by header stamp (within a
quarter tick), for the whole number of ticks ``L`` in [0, 25] that
minimises the RMS over the six position and attitude components (m and rad
pooled), each component's mean removed (a bias would otherwise favour a
wrong lag during a climb: bias times drift); the mean and standard
deviation of each channel at that ``L`` (at ``L`` = 0 a latency would add
the motion of L ticks to the noise).
Attitude differences are of the ZYX Euler angles, wrapped to (-pi, pi].

Path: RMS of the controller's tracking errors over the trajectories' time
spans, ``sqrt(mean(z9^2 + z11^2 + z7^2))``. Final position error: mean of
``||r - p||`` over the last 1 s.
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field, replace
from typing import Mapping, Optional, Sequence, Union

import numpy as np

from quad_sim.plant.payload import FlowProfile

#: Settling band and mass-estimate tolerance, fraction.
SETTLING_BAND_RATIO = 0.02
MASS_TOLERANCE_RATIO = 0.02
#: Steady-state and final-error averaging windows, s.
STEADY_STATE_WINDOW_S = 2.0
FINAL_WINDOW_S = 1.0
#: A true-mass decrease between samples larger than this is a drop, kg.
DROP_THRESHOLD_KG = 0.1
#: Altitude window after a mass change is over, s.
MASS_CHANGE_WINDOW_S = 10.0
#: Steps smaller than this get no settling time / overshoot, m.
MIN_STEP_M = 1e-3
#: Changes of the true external force larger than this are events, N.
FORCE_CHANGE_N = 1e-6
#: A reconstructed reference moving more than this in one sample has jumped (a pose
#: setpoint), m; trajectories move far less per controller tick (2 m/s at 100 Hz).
STEP_JUMP_M = 0.02
#: Trailing moving-mean window of the low-passed altitude deviation, s.
LOWPASS_WINDOW_S = 0.5
#: Latencies searched, ticks (0..MAX_LATENCY_TICKS).
MAX_LATENCY_TICKS = 25
#: Which state the motion metrics used.
GROUND_TRUTH, ODOMETRY = 'ground_truth', 'odom'
#: Columns of a full state series (RunSignals.true_state, measured_state).
STATE_CHANNELS = ('x', 'y', 'z', 'u', 'v', 'w', 'roll', 'pitch', 'yaw', 'p', 'q', 'r')

AXES = ('x', 'y', 'z')
PASS, FAIL, NOT_APPLICABLE = 'pass', 'fail', 'n/a'


class MetricsInputError(ValueError):
    """Signals given to a metric have the wrong shape, order or values."""


# -- inputs ------------------------------------------------------------------------------
@dataclass(frozen=True)
class Series:
    """A sampled signal.

    Attributes
    ----------
    t_s : (N,) ndarray, s
        Sample times, non-decreasing.
    values : (N,) or (N, k) ndarray
        Samples (unit as documented where the series is used).
    """

    t_s: np.ndarray
    values: np.ndarray

    def __post_init__(self) -> None:
        t = np.asarray(self.t_s, dtype=float)
        v = np.asarray(self.values, dtype=float)
        if t.ndim != 1 or v.shape[:1] != t.shape:
            raise MetricsInputError(f'series times {t.shape} and values {v.shape} do not match')
        if t.size > 1 and np.any(np.diff(t) < 0):
            raise MetricsInputError('series times must be non-decreasing')
        object.__setattr__(self, 't_s', t)
        object.__setattr__(self, 'values', v)

    def __len__(self) -> int:
        return int(self.t_s.size)


@dataclass(frozen=True)
class PoseReference:
    """A pose setpoint: the reference jumps to ``position_m`` (3,) m, world, at ``t_s``."""

    t_s: float
    position_m: tuple[float, float, float]


@dataclass(frozen=True)
class TrajectoryReference:
    """A timed trajectory starting at ``t_s``.

    Attributes
    ----------
    t_s : float, s
        Start (the message stamp); point times are relative to it.
    times_s : (K,) tuple, s
        Time from start of each point, strictly increasing, >= 0.
    positions_m : (K, 3) tuple, m, world
    velocities_m_s : (K, 3) tuple or None, m/s, world
        The tangents of the cubic Hermite the position controller's reference
        generator flies through the points (None: zero, as the controller
        takes a message without velocities).
    """

    t_s: float
    times_s: tuple[float, ...]
    positions_m: tuple[tuple[float, float, float], ...]
    velocities_m_s: Optional[tuple[tuple[float, float, float], ...]] = None

    @property
    def end_s(self) -> float:
        """Absolute time of the last point, s."""
        return self.t_s + self.times_s[-1]


ReferenceProgram = Union[PoseReference, TrajectoryReference]


@dataclass(frozen=True)
class RunSignals:
    """Everything the metrics need from one run.

    Attributes
    ----------
    position : Series
        Position the motion metrics judge (N, 3), m, world: the true one
        when recorded, else the odometry (see `state_source`).
    programs : tuple of PoseReference / TrajectoryReference
        Reference programs sorted by start time.
    true_mass : Series or None
        Ground-truth mass (M,), kg.
    mass_estimate : Series or None
        m_hat (K,), kg; None when the controller set has no estimator.
    tracking_errors : Series or None
        (z9, z11, z7) = reference - position (L, 3), m.
    true_force : Series or None
        Ground-truth external force (F, 3), N, world.
    force_event_times_s : tuple of float
        Effective times of ``/quad/disturbance/force`` commands, s.
    flows : tuple of quad_sim.plant.payload.FlowProfile
        Payload flow events the plant accepted (the plant's own profile type).
    drop_times_s : tuple of float
        Effective times of ``/quad/payload/drop`` commands (used only when
        there is no true mass to detect drops from), s.
    reference : Series or None
        Position reference (R, 3), m, world, held between samples, e.g.
        rebuilt from odometry plus tracking errors. Used only when
        `programs` is empty (setpoints not recorded).
    run_start_s, run_end_s : float, s
        Time span of the run (first and last odometry sample by default).
    state_source : str
        ``'ground_truth'`` or ``'odom'``: what `position` is.
    true_state, measured_state : Series or None
        The true and the measured (odometry) state (N, 12), columns
        :data:`STATE_CHANNELS`: position m (world), velocity m/s
        (base_link), roll, pitch, yaw rad, body rates rad/s (base_link).
        Both are needed for the measurement analysis.
    tick_s : float or None, s
        The simulator tick (latency unit); no measurement analysis without it.
    """

    position: Series
    programs: tuple = ()
    true_mass: Optional[Series] = None
    mass_estimate: Optional[Series] = None
    tracking_errors: Optional[Series] = None
    true_force: Optional[Series] = None
    force_event_times_s: tuple[float, ...] = ()
    flows: tuple[FlowProfile, ...] = ()
    drop_times_s: tuple[float, ...] = ()
    reference: Optional[Series] = None
    run_start_s: Optional[float] = None
    run_end_s: Optional[float] = None
    state_source: str = ODOMETRY
    true_state: Optional[Series] = None
    measured_state: Optional[Series] = None
    tick_s: Optional[float] = None

    def __post_init__(self) -> None:
        if self.state_source not in (GROUND_TRUTH, ODOMETRY):
            raise MetricsInputError(f'state_source must be {GROUND_TRUTH!r} or {ODOMETRY!r}, '
                                    f'got {self.state_source!r}')
        for name in ('true_state', 'measured_state'):
            state = getattr(self, name)
            if state is not None and state.values.shape[1:] != (len(STATE_CHANNELS),):
                raise MetricsInputError(f'{name} must be (N, {len(STATE_CHANNELS)}), got '
                                        f'{state.values.shape}')
        if len(self.position) == 0 or self.position.values.shape[1:] != (3,):
            raise MetricsInputError('position must be a non-empty (N, 3) series')
        if self.run_start_s is None:
            object.__setattr__(self, 'run_start_s', float(self.position.t_s[0]))
        if self.run_end_s is None:
            object.__setattr__(self, 'run_end_s', float(self.position.t_s[-1]))
        object.__setattr__(self, 'programs', tuple(sorted(self.programs, key=lambda p: p.t_s)))


# -- results -----------------------------------------------------------------------------
@dataclass(frozen=True)
class AxisStep:
    """Step-response metrics of one axis.

    Attributes
    ----------
    step_m : float, m
        Reference minus position at the step.
    settling_time_s : float or None, s
        From the step; None if not settled or not applicable.
    settled : bool or None
        None when the step is too small to define a band.
    overshoot_pct : float or None, %
        Of the step size; None when not applicable.
    steady_state_error_m : float, m
        Mean absolute error over the last 2 s of the window.
    itae_m_s2 : float, m s^2
    """

    step_m: float
    settling_time_s: Optional[float]
    settled: Optional[bool]
    overshoot_pct: Optional[float]
    steady_state_error_m: float
    itae_m_s2: float


@dataclass(frozen=True)
class StepAnalysis:
    """The step analysed and its per-axis metrics (``x``, ``y``, ``z``)."""

    t_step_s: float
    t_end_s: float
    # 'setpoint'; 'start' (setpoint stamped before the run began, or a reference without
    # a jump); 'reference_jump' (last jump of a reference rebuilt from tracking errors)
    source: str
    reference_m: tuple[float, float, float]
    initial_m: tuple[float, float, float]
    x: AxisStep
    y: AxisStep
    z: AxisStep


@dataclass(frozen=True)
class MassChange:
    """One mass change and the altitude excursion that followed it.

    Attributes
    ----------
    t_s : float, s
        When the change begins.
    kind : str
        ``'drop'`` or ``'flow'``.
    end_s : float or None, s
        When the change is over (drops: ``t_s``; a flow held to the end: None).
    mass_before_kg, mass_after_kg : float or None, kg
        True mass just before the change and once it is over (None if unknown).
    window_end_s : float, s
        End of the altitude window.
    max_altitude_deviation_m : float or None, m
        ``max |z - z_ref|`` in the window (None: no sample with a reference).
    t_max_s : float or None, s
        When it occurred.
    max_altitude_deviation_lowpass_m : float or None, m
        ``max |trailing 0.5 s mean of (z - z_ref)|`` in the window: the drop
        without the sensor noise.
    t_max_lowpass_s : float or None, s
        When it occurred.
    max_altitude_change_lowpass_m : float or None, m
        The drop's own effect: ``max |lp(t) - lp(t0)|`` in the window, lp the
        same trailing mean and lp(t0) its value at the change. The truth sits
        off the reference by the state estimate's slowly wandering error
        (centimetres under realistic sensing, 0 under ideal); this leaves it
        out and keeps what the mass change did.
    max_altitude_change_estimated_m : float or None, m
        The same statistic of the state estimate's z (the measurement of tick
        k + latency, the estimate of tick k) minus z_ref: the drop as the
        controllers saw it, without the estimate's own wander over the window.
        None without both the measurement and the truth.
    """

    t_s: float
    kind: str
    end_s: Optional[float]
    mass_before_kg: Optional[float]
    mass_after_kg: Optional[float]
    window_end_s: float
    max_altitude_deviation_m: Optional[float]
    t_max_s: Optional[float]
    max_altitude_deviation_lowpass_m: Optional[float] = None
    t_max_lowpass_s: Optional[float] = None
    max_altitude_change_lowpass_m: Optional[float] = None
    max_altitude_change_estimated_m: Optional[float] = None


@dataclass(frozen=True)
class Convergence:
    """Mass-estimate convergence and peaks in one window [t_from_s, t_to_s].

    ``convergence_time_s`` is measured from ``t_from_s``; None if the error
    is still above the tolerance at the end of the window (``converged``
    False) or there is no estimate in it (``converged`` None).

    Peaks (None until filled by :func:`estimate_peaks`, or if the estimate
    never reaches the true mass in the window): ``peak_overshoot_kg`` /
    ``_pct`` = ``max(m_hat - m)``, ``peak_undershoot_kg`` / ``_pct`` =
    ``max(m - m_hat)`` after the estimate first reached the true mass, kg
    and % of the true mass, floored at 0. ``reached_after_s``: when it first
    reached it, s from ``t_from_s``.
    """

    t_from_s: float
    t_to_s: float
    convergence_time_s: Optional[float]
    converged: Optional[bool]
    reached_after_s: Optional[float] = None
    peak_overshoot_kg: Optional[float] = None
    peak_overshoot_pct: Optional[float] = None
    peak_undershoot_kg: Optional[float] = None
    peak_undershoot_pct: Optional[float] = None


@dataclass(frozen=True)
class MassEstimateAnalysis:
    """Mass-estimate metrics: from the start and after each change, and the final error."""

    tolerance_ratio: float
    from_start: Convergence
    after_changes: tuple[Convergence, ...]
    final_relative_error: Optional[float]


@dataclass(frozen=True)
class PathAnalysis:
    """Path tracking over the trajectories' spans [(start_s, end_s), ...]."""

    spans_s: tuple[tuple[float, float], ...]
    rms_error_m: Optional[float]
    # 'ground_truth' (reference - true position); without the truth 'tracking_errors'
    # (the controller's), or 'odometry' (no tracking errors recorded either)
    source: str


@dataclass(frozen=True)
class MeasurementAnalysis:
    """How the measured state (odometry) differs from the truth.

    Attributes
    ----------
    tick_s : float, s
    latency_ticks : int
        ``L`` in [0, MAX_LATENCY_TICKS] minimising the RMS of ``odom(k) -
        truth(k - L)`` over position and attitude (the smallest on a tie).
    latency_ms : float, ms
        ``L * tick``.
    samples : int
        Stamp-matched pairs at ``L``.
    rms_by_latency : tuple of float or None
        That RMS for L = 0, 1, ... (m and rad pooled, each channel's mean
        removed; None: no pairs).
    mean, std : tuple of 12 floats
        Per channel (:data:`STATE_CHANNELS`) of ``odom(k) - truth(k - L)``
        at ``L``: position m, velocity m/s (base_link), attitude rad
        (wrapped), body rates rad/s. ``std`` with ddof 0.
    """

    tick_s: float
    latency_ticks: int
    latency_ms: float
    samples: int
    rms_by_latency: tuple[Optional[float], ...]
    mean: tuple[float, ...]
    std: tuple[float, ...]


@dataclass(frozen=True)
class CriterionResult:
    """One pass criterion: ``value <= threshold`` passes; ``status`` pass, fail or n/a."""

    name: str
    threshold: float
    value: Optional[float]
    status: str
    detail: str


@dataclass(frozen=True)
class RunMetrics:
    """All metrics of one run (see the module docstring for definitions)."""

    run_start_s: float
    run_end_s: float
    step: Optional[StepAnalysis]
    mass_changes: tuple[MassChange, ...]
    max_altitude_deviation_m: Optional[float]
    mass_estimate: Optional[MassEstimateAnalysis]
    path: Optional[PathAnalysis]
    final_position_error_m: Optional[float]
    missed_deadlines: Optional[int]
    criteria: tuple[CriterionResult, ...] = field(default=())
    max_altitude_deviation_lowpass_m: Optional[float] = None
    max_altitude_change_lowpass_m: Optional[float] = None
    max_altitude_change_estimated_m: Optional[float] = None
    state_source: str = ODOMETRY
    measurement: Optional[MeasurementAnalysis] = None

    @property
    def verdict(self) -> str:
        """``'fail'`` if any criterion failed, ``'pass'`` if any passed, else ``'n/a'``."""
        statuses = {c.status for c in self.criteria}
        if FAIL in statuses:
            return FAIL
        return PASS if PASS in statuses else NOT_APPLICABLE


# -- elementary metrics ------------------------------------------------------------------
def _window(t_s: np.ndarray, t_from_s: float, t_to_s: float) -> np.ndarray:
    return (t_s >= t_from_s) & (t_s <= t_to_s)


def time_to_stay_within(t_s, value, bound: float) -> Optional[float]:
    """First time after which ``|value| <= bound`` holds for every remaining sample.

    Parameters
    ----------
    t_s : (N,) array_like, s
        Sample times, increasing.
    value : (N,) array_like
        Signal (any unit); NaN samples are ignored.
    bound : float
        Band half-width, same unit as `value`.

    Returns
    -------
    float or None
        ``t_s[0]`` if the signal is always inside; the crossing time,
        linearly interpolated between the last sample outside and the next
        one, otherwise; None if the last sample is outside (or no samples).
    """
    t = np.asarray(t_s, dtype=float)
    v = np.abs(np.asarray(value, dtype=float))
    keep = np.isfinite(v)
    t, v = t[keep], v[keep]
    if t.size == 0 or v[-1] > bound:
        return None
    outside = np.flatnonzero(v > bound)
    if outside.size == 0:
        return float(t[0])
    i = int(outside[-1])
    # |v| falls from above to at-or-below the bound between samples i and i + 1.
    fraction = (v[i] - bound) / (v[i] - v[i + 1])
    return float(t[i] + fraction * (t[i + 1] - t[i]))


def itae(t_s, error, t_step_s: float) -> float:
    """Integral of time-weighted absolute error, ``int (t - t_step) |e| dt`` (trapezoidal).

    Parameters
    ----------
    t_s : (N,) array_like, s
    error : (N,) array_like, m
    t_step_s : float, s

    Returns
    -------
    float, m s^2
    """
    t = np.asarray(t_s, dtype=float)
    weighted = (t - t_step_s) * np.abs(np.asarray(error, dtype=float))
    return float(np.trapezoid(weighted, t)) if t.size > 1 else 0.0


def overshoot_pct(y, reference: float, step: float) -> float:
    """Overshoot beyond ``reference`` in the step direction, % of ``|step|`` (0 if none)."""
    beyond = np.sign(step) * (np.asarray(y, dtype=float) - reference)
    peak = float(np.nanmax(beyond)) if beyond.size else 0.0
    return max(0.0, peak) / abs(step) * 100.0


def mean_abs_over_last(t_s, error, window_s: float) -> float:
    """Mean of ``|error|`` over the samples in the last ``window_s`` seconds (NaN ignored)."""
    t = np.asarray(t_s, dtype=float)
    e = np.abs(np.asarray(error, dtype=float))
    keep = np.isfinite(e)
    t, e = t[keep], e[keep]
    if t.size == 0:
        return math.nan
    return float(np.mean(e[t >= t[-1] - window_s]))


def step_response(t_s, y, reference: float, t_step_s: float, t_end_s: Optional[float] = None,
                  band_ratio: float = SETTLING_BAND_RATIO,
                  steady_window_s: float = STEADY_STATE_WINDOW_S,
                  min_step: float = MIN_STEP_M) -> AxisStep:
    """Step-response metrics of one axis for a step to ``reference`` at ``t_step_s``.

    Parameters
    ----------
    t_s : (N,) array_like, s
        Sample times, increasing.
    y : (N,) array_like, m
        Measured position.
    reference : float, m
        Reference after the step (constant in the window).
    t_step_s : float, s
        Step time; the step size is ``reference - y(t_step_s)`` (interpolated).
    t_end_s : float, optional, s
        End of the analysis window (default: last sample).
    band_ratio : float, optional
        Settling band as a fraction of the step size.
    steady_window_s : float, optional, s
        Averaging window of the steady-state error, at the end of the window.
    min_step : float, optional, m
        Below this step size settling and overshoot are not applicable.

    Returns
    -------
    AxisStep
    """
    t = np.asarray(t_s, dtype=float)
    y = np.asarray(y, dtype=float)
    t_end_s = float(t[-1]) if t_end_s is None else t_end_s
    inside = _window(t, t_step_s, t_end_s)
    if np.count_nonzero(inside) < 2:
        raise MetricsInputError(f'fewer than 2 samples in the step window [{t_step_s}, '
                                f'{t_end_s}] s')
    tw, yw = t[inside], y[inside]
    step = reference - float(np.interp(t_step_s, t, y))
    error = reference - yw
    sse = mean_abs_over_last(tw, error, steady_window_s)
    itae_value = itae(tw, error, t_step_s)
    if abs(step) < min_step:
        return AxisStep(step, None, None, None, sse, itae_value)
    crossing = time_to_stay_within(tw, error, band_ratio * abs(step))
    settling = None if crossing is None else max(0.0, crossing - t_step_s)
    return AxisStep(step, settling, crossing is not None, overshoot_pct(yw, reference, step),
                    sse, itae_value)


# -- reference ---------------------------------------------------------------------------
#: The metrics measure against what the controller would fly, not against its flight box.
_UNBOUNDED_BOX = dict(min_x_m=-1e9, max_x_m=1e9, min_y_m=-1e9, max_y_m=1e9,
                      min_z_m=-1e9, max_z_m=1e9)


def reference_positions(t_s, programs: Sequence[ReferenceProgram]) -> np.ndarray:
    """The position reference at times ``t_s`` from pose setpoints and trajectories.

    Sampled from the position controller's own reference generator
    (:class:`ib_position_controller.reference.ReferenceGenerator`, the
    compiled reference the controller flies), given the programs in start
    order: a pose holds its position; a trajectory follows its points as
    the cubic Hermite through their positions and velocities (zero where a
    message gave none), from the reference as it was, and holds the last.

    Parameters
    ----------
    t_s : (N,) array_like, s
    programs : sequence of PoseReference / TrajectoryReference

    Returns
    -------
    (N, 3) ndarray, m, world
        NaN before the first program.
    """
    from ib_position_controller.reference import (ReferenceGenerator, ReferenceParams,
                                                  TrajectoryPoint)
    t = np.asarray(t_s, dtype=float).reshape(-1)
    out = np.full((t.size, 3), np.nan)
    ordered = sorted(programs, key=lambda p: p.t_s)
    generator = ReferenceGenerator(ReferenceParams(**_UNBOUNDED_BOX))
    for k, program in enumerate(ordered):
        if isinstance(program, PoseReference):
            generator.set_pose(program.position_m)
        else:
            velocities = program.velocities_m_s or ((0.0, 0.0, 0.0),) * len(program.times_s)
            generator.set_trajectory([TrajectoryPoint(time_s, position, velocity)
                                      for time_s, position, velocity in
                                      zip(program.times_s, program.positions_m, velocities)],
                                     program.t_s)
        until = ordered[k + 1].t_s if k + 1 < len(ordered) else math.inf
        active = (t >= program.t_s) & (t < until)
        out[active] = generator.sample_positions(t[active])
    return out


def reference_signal(signals: RunSignals, t_s) -> np.ndarray:
    """The run's position reference at times ``t_s``, (N, 3) m, world (NaN where unknown).

    From the recorded setpoints and trajectories; without them from
    ``signals.reference``, held from its last sample (the controller holds
    its reference between ticks).
    """
    t = np.asarray(t_s, dtype=float)
    if signals.programs:
        return reference_positions(t, signals.programs)
    out = np.full((t.size, 3), np.nan)
    ref = signals.reference
    if ref is not None and len(ref):
        i = np.searchsorted(ref.t_s, t, side='right') - 1
        out[i >= 0] = ref.values[i[i >= 0]]
    return out


# -- events ------------------------------------------------------------------------------
def detect_drops(t_s, mass_kg, threshold_kg: float = DROP_THRESHOLD_KG
                 ) -> list[tuple[float, float, float]]:
    """Mass decreases larger than ``threshold_kg`` between consecutive samples.

    Parameters
    ----------
    t_s : (N,) array_like, s
    mass_kg : (N,) array_like, kg

    Returns
    -------
    list of (t_s, mass_before_kg, mass_after_kg)
        At the time of the first sample with the lower mass.
    """
    t = np.asarray(t_s, dtype=float)
    m = np.asarray(mass_kg, dtype=float)
    idx = np.flatnonzero(m[:-1] - m[1:] > threshold_kg) + 1
    return [(float(t[i]), float(m[i - 1]), float(m[i])) for i in idx]


def _held(series: Series, t: float) -> Optional[float]:
    """The series' value held from its last sample at or before ``t`` (None before)."""
    i = int(np.searchsorted(series.t_s, t, side='right')) - 1
    return None if i < 0 else float(series.values[i])


def mass_change_events(signals: RunSignals) -> list[tuple[float, str, Optional[float]]]:
    """Mass changes of a run as (t_s, kind, end_s); end None = held to the end of the run.

    Drops come from the true mass (or, without it, from the drop commands);
    flows from the flow profiles.
    """
    events: list[tuple[float, str, Optional[float]]] = []
    if signals.true_mass is not None and len(signals.true_mass) > 1:
        events += [(t, 'drop', t) for t, _, _ in detect_drops(signals.true_mass.t_s,
                                                            signals.true_mass.values)]
    else:
        events += [(t, 'drop', t) for t in signals.drop_times_s]
    for flow in signals.flows:
        span = flow.active_span()
        if span is not None:
            events.append((span[0], 'flow', span[1] if math.isfinite(span[1]) else None))
    return sorted(events)


def max_abs_deviation(t_s, z, z_ref, t_from_s: float, t_to_s: float
                      ) -> tuple[Optional[float], Optional[float]]:
    """``max |z - z_ref|`` and its time over [t_from_s, t_to_s] (None, None if no data).

    Parameters
    ----------
    t_s : (N,) array_like, s
    z, z_ref : (N,) array_like, m
        Altitude and its reference (NaN samples ignored).
    """
    t = np.asarray(t_s, dtype=float)
    dev = np.abs(np.asarray(z, dtype=float) - np.asarray(z_ref, dtype=float))
    sel = _window(t, t_from_s, t_to_s) & np.isfinite(dev)
    if not np.any(sel):
        return None, None
    i = int(np.argmax(np.where(sel, dev, -1.0)))
    return float(dev[i]), float(t[i])


def trailing_mean(t_s, values, window_s: float = LOWPASS_WINDOW_S) -> np.ndarray:
    """Mean of the finite samples in the trailing window ``(t - window_s, t]`` at each sample.

    Causal: at ``t`` it uses nothing later. A sample mean, so exact for the
    uniformly sampled signals of a run; a window holding fewer samples (the
    start of the run, NaN samples) averages what it holds.

    Parameters
    ----------
    t_s : (N,) array_like, s
        Non-decreasing.
    values : (N,) array_like
        Any unit; NaN samples are left out.
    window_s : float, s

    Returns
    -------
    (N,) ndarray
        Same unit; NaN where the window holds no finite sample.
    """
    t = np.asarray(t_s, dtype=float)
    v = np.asarray(values, dtype=float)
    finite = np.isfinite(v)
    sums = np.concatenate(([0.0], np.cumsum(np.where(finite, v, 0.0))))
    counts = np.concatenate(([0], np.cumsum(finite)))
    first = np.searchsorted(t, t - window_s, side='right')
    last = np.arange(1, t.size + 1)
    n = counts[last] - counts[first]
    with np.errstate(invalid='ignore', divide='ignore'):
        return np.where(n > 0, (sums[last] - sums[first]) / n, np.nan)


def relative_mass_error(estimate: Series, true_mass: Series) -> np.ndarray:
    """``|m_hat - m| / m`` at the estimate's times, the true mass held (NaN before it).

    Returns
    -------
    (K,) ndarray, fraction
    """
    i = np.searchsorted(true_mass.t_s, estimate.t_s, side='right') - 1
    m = np.where(i >= 0, true_mass.values[np.clip(i, 0, None)], np.nan)
    return np.abs(estimate.values - m) / m


def convergence(t_s, rel_error, t_from_s: float, t_to_s: float,
                tolerance: float = MASS_TOLERANCE_RATIO, include_end: bool = True
                ) -> Convergence:
    """When the relative error settles at or below ``tolerance`` in [t_from_s, t_to_s].

    Parameters
    ----------
    t_s : (K,) array_like, s
    rel_error : (K,) array_like, fraction
    t_from_s, t_to_s : float, s
        The window.
    tolerance : float, optional
        Fraction.
    include_end : bool, optional
        False for a window ending at the next mass change: the sample at
        that instant already sees the new mass and belongs to the next window.
    """
    t = np.asarray(t_s, dtype=float)
    err = np.asarray(rel_error, dtype=float)
    in_window = _window(t, t_from_s, t_to_s) if include_end else (t >= t_from_s) & (t < t_to_s)
    sel = in_window & np.isfinite(err)
    if not np.any(sel):
        return Convergence(t_from_s, t_to_s, None, None)
    # Hold the first sample back to t_from: an estimate inside the tolerance from its
    # first sample in the window on has converged at t_from, not one sample period later.
    tw = np.concatenate(([t_from_s], t[sel]))
    ew = np.concatenate(([err[sel][0]], err[sel]))
    crossing = time_to_stay_within(tw, ew, tolerance)
    if crossing is None:
        return Convergence(t_from_s, t_to_s, None, False)
    return Convergence(t_from_s, t_to_s, crossing - t_from_s, True)


def estimate_peaks(t_s, estimate_kg, true_kg, t_from_s: float, t_to_s: float,
                   include_end: bool = True) -> dict:
    """Peak over- and undershoot of a mass estimate once it first reached the true mass.

    Parameters
    ----------
    t_s : (K,) array_like, s
    estimate_kg, true_kg : (K,) array_like, kg
        ``m_hat`` and the true mass at the same times (NaN samples ignored).
    t_from_s, t_to_s : float, s
        The window (as :func:`convergence`).
    include_end : bool, optional
        As for :func:`convergence`.

    Returns
    -------
    dict
        ``reached_after_s`` (s from ``t_from_s``), ``peak_overshoot_kg``,
        ``peak_overshoot_pct``, ``peak_undershoot_kg``, ``peak_undershoot_pct``
        (see :class:`Convergence`); all None if the estimate never reaches
        the true mass in the window (or has no sample in it).
    """
    t = np.asarray(t_s, dtype=float)
    est = np.asarray(estimate_kg, dtype=float)
    m = np.asarray(true_kg, dtype=float)
    in_window = _window(t, t_from_s, t_to_s) if include_end else (t >= t_from_s) & (t < t_to_s)
    sel = in_window & np.isfinite(est) & np.isfinite(m)
    out = dict.fromkeys(('reached_after_s', 'peak_overshoot_kg', 'peak_overshoot_pct',
                         'peak_undershoot_kg', 'peak_undershoot_pct'))
    if not np.any(sel):
        return out
    t, err, m = t[sel], est[sel] - m[sel], m[sel]
    # Reached: zero error, or the sign differs from the first sample's (it crossed).
    reached = np.flatnonzero((err == 0.0) | (np.sign(err) != np.sign(err[0])))
    if reached.size == 0:
        return out
    i = int(reached[0])
    err, m = err[i:], m[i:]
    out.update(reached_after_s=float(t[i] - t_from_s),
               peak_overshoot_kg=max(0.0, float(np.max(err))),
               peak_overshoot_pct=max(0.0, float(np.max(100.0 * err / m))),
               peak_undershoot_kg=max(0.0, float(np.max(-err))),
               peak_undershoot_pct=max(0.0, float(np.max(-100.0 * err / m))))
    return out


def _wrapped(angle_rad: np.ndarray) -> np.ndarray:
    """Angles wrapped to (-pi, pi] by the controllers' own wrap, rad (any shape)."""
    from quad_common.kernel_math import wrap_angle_rad
    a = np.ascontiguousarray(angle_rad, dtype=float)
    return np.asarray(wrap_angle_rad(a.ravel()), dtype=float).reshape(a.shape)


def _matched(t_meas: np.ndarray, t_true: np.ndarray, shift_s: float, tol_s: float
             ) -> tuple[np.ndarray, np.ndarray]:
    """Indices (i, j) with ``t_true[j]`` the nearest to ``t_meas[i] - shift_s``, within tol."""
    target = t_meas - shift_s
    j = np.clip(np.searchsorted(t_true, target), 1, max(t_true.size - 1, 1))
    left = np.clip(j - 1, 0, t_true.size - 1)
    right = np.clip(j, 0, t_true.size - 1)
    j = np.where(np.abs(t_true[left] - target) <= np.abs(t_true[right] - target), left, right)
    i = np.flatnonzero(np.abs(t_true[j] - target) <= tol_s)
    return i, j[i]


def _state_difference(measured: np.ndarray, true: np.ndarray) -> np.ndarray:
    """``measured - true`` per channel, the Euler angles wrapped."""
    diff = measured - true
    diff[:, 6:9] = _wrapped(diff[:, 6:9])
    return diff


def measurement_errors(measured: Series, truth: Series, tick_s: float,
                       max_latency_ticks: int = MAX_LATENCY_TICKS
                       ) -> Optional[MeasurementAnalysis]:
    """Latency, mean and spread of the measured state against the truth.

    Parameters
    ----------
    measured, truth : Series
        (N, 12) and (M, 12) states, columns :data:`STATE_CHANNELS` (units
        there); times are header stamps, s.
    tick_s : float, s
        The latency step; stamps are matched within a quarter of it.
    max_latency_ticks : int, optional
        Latencies 0..this are tried.

    Returns
    -------
    MeasurementAnalysis or None
        None if no stamp of `measured` matches one of `truth` at any latency.
    """
    if tick_s <= 0:
        raise MetricsInputError(f'tick_s must be > 0, got {tick_s}')
    tm, tt = measured.t_s, truth.t_s
    if tm.size == 0 or tt.size == 0:
        return None
    rms: list[Optional[float]] = []
    for lag in range(max_latency_ticks + 1):
        i, j = _matched(tm, tt, lag * tick_s, 0.25 * tick_s)
        if i.size == 0:
            rms.append(None)
            continue
        d = _state_difference(measured.values[i], truth.values[j])
        pose = np.concatenate([d[:, 0:3], d[:, 6:9]], axis=1)
        # Each channel's mean (its bias) removed: a bias times the drift of a wrong lag
        # (a climb) would otherwise lower the RMS and pull the latency off.
        rms.append(float(np.sqrt(np.mean((pose - np.mean(pose, axis=0)) ** 2))))
    known = [(value, lag) for lag, value in enumerate(rms) if value is not None]
    if not known:
        return None
    best = min(known)[1]   # ties: the smallest latency (min on (value, lag))
    i, j = _matched(tm, tt, best * tick_s, 0.25 * tick_s)
    d = _state_difference(measured.values[i], truth.values[j])
    return MeasurementAnalysis(float(tick_s), best, best * tick_s * 1e3, int(i.size),
                               tuple(rms), tuple(float(v) for v in np.mean(d, axis=0)),
                               tuple(float(v) for v in np.std(d, axis=0)))


def path_rms_error(t_s, errors, spans_s: Sequence[tuple[float, float]]) -> Optional[float]:
    """``sqrt(mean(z9^2 + z11^2 + z7^2))`` over the samples inside any of the spans.

    Parameters
    ----------
    t_s : (N,) array_like, s
    errors : (N, 3) array_like, m
    spans_s : sequence of (start_s, end_s)

    Returns
    -------
    float or None, m
        None if no sample falls in a span.
    """
    t = np.asarray(t_s, dtype=float)
    e = np.asarray(errors, dtype=float).reshape(-1, 3)
    sel = np.zeros(t.size, dtype=bool)
    for start, end in spans_s:
        sel |= _window(t, start, end)
    sq = np.sum(e[sel] ** 2, axis=1)
    sq = sq[np.isfinite(sq)]
    return float(math.sqrt(np.mean(sq))) if sq.size else None


def final_position_error(t_s, position_m, reference_m,
                         window_s: float = FINAL_WINDOW_S) -> float:
    """Mean of ``||r - p||`` over the last ``window_s`` seconds, m (NaN samples ignored)."""
    p = np.asarray(position_m, dtype=float).reshape(-1, 3)
    r = np.asarray(reference_m, dtype=float).reshape(-1, 3)
    return mean_abs_over_last(t_s, np.linalg.norm(r - p, axis=1), window_s)


# -- criteria ----------------------------------------------------------------------------
def evaluate_criteria(criteria: Mapping[str, float],
                      values: Mapping[str, tuple[Optional[float], str]]
                      ) -> tuple[CriterionResult, ...]:
    """Check each ``value <= threshold``; a criterion without a value is not applicable.

    Parameters
    ----------
    criteria : mapping of criterion name to threshold
        A scenario's ``pass_criteria``.
    values : mapping of criterion name to (value or None, detail)
        The measured value and a short explanation (why it is missing).

    Returns
    -------
    tuple of CriterionResult, in the order of `criteria`
    """
    results = []
    for name, threshold in criteria.items():
        value, detail = values.get(name, (None, 'unknown criterion'))
        if value is None or not math.isfinite(value):
            status = NOT_APPLICABLE
        else:
            status = PASS if value <= threshold else FAIL
        results.append(CriterionResult(name, float(threshold), value, status, detail))
    return tuple(results)


# -- a whole run -------------------------------------------------------------------------
def _step_at(signals: RunSignals, t: np.ndarray, t_step: float, t_end: float, target,
             source: str) -> Optional[StepAnalysis]:
    if np.count_nonzero(_window(t, t_step, t_end)) < 2:
        return None
    target = tuple(float(v) for v in target)
    axes = [step_response(t, signals.position.values[:, k], target[k], t_step, t_end)
            for k in range(3)]
    initial = tuple(float(np.interp(t_step, t, signals.position.values[:, k])) for k in range(3))
    return StepAnalysis(t_step, t_end, source, target, initial, *axes)


def _step_analysis(signals: RunSignals, t: np.ndarray,
                   change_times: Sequence[float]) -> Optional[StepAnalysis]:
    poses = [p for p in signals.programs if isinstance(p, PoseReference)]
    if poses:
        last = poses[-1]
        t_step = max(last.t_s, signals.run_start_s)
        later = [c for c in change_times if c > t_step]
        later += [p.t_s for p in signals.programs if p.t_s > last.t_s]
        return _step_at(signals, t, t_step, min(later + [signals.run_end_s]), last.position_m,
                        'setpoint' if last.t_s >= signals.run_start_s else 'start')
    if signals.programs or signals.reference is None:
        return None
    # Setpoints not recorded: the step is the reference's last jump, or the start of the run.
    ok = np.all(np.isfinite(signals.reference.values), axis=1)
    tr, vr = signals.reference.t_s[ok], signals.reference.values[ok]
    if tr.size == 0:
        return None
    jumps = np.flatnonzero(np.linalg.norm(np.diff(vr, axis=0), axis=1) > STEP_JUMP_M) + 1
    i = int(jumps[-1]) if jumps.size else 0
    t_step = float(tr[i]) if jumps.size else signals.run_start_s
    later = [c for c in change_times if c > t_step]
    moved = np.flatnonzero(np.max(np.abs(vr[i:] - vr[i]), axis=1) > MIN_STEP_M)
    if moved.size:
        later.append(float(tr[i + moved[0]]))
    return _step_at(signals, t, t_step, min(later + [signals.run_end_s]), vr[i],
                    'reference_jump' if jumps.size else 'start')


def _force_change_times(signals: RunSignals) -> list[float]:
    times = list(signals.force_event_times_s)
    force = signals.true_force
    if force is not None and len(force) > 1:
        jumps = np.linalg.norm(np.diff(force.values, axis=0), axis=1) > FORCE_CHANGE_N
        times += [float(v) for v in force.t_s[1:][jumps]]
        if np.linalg.norm(force.values[0]) > FORCE_CHANGE_N:
            times.append(float(force.t_s[0]))
    return times


def lowpassed_change(t: np.ndarray, lowpassed: np.ndarray, t0: float, window_end: float):
    """max |lowpassed - its value at t0| in (t0, window_end] (the drop's own effect), m."""
    k0 = int(np.searchsorted(t, t0, side='right')) - 1       # the last sample before it
    base = lowpassed[k0] if k0 >= 0 and np.isfinite(lowpassed[k0]) else 0.0
    change, _ = max_abs_deviation(t, lowpassed, np.full_like(lowpassed, base), t0, window_end)
    return change


def worst_drop_change(t: np.ndarray, value: np.ndarray, drops_s) -> Optional[float]:
    """The worst :func:`lowpassed_change` of ``value`` within ``MASS_CHANGE_WINDOW_S`` after
    each release time of ``drops_s`` (the scenarios' drop statistic), or None without drops.

    ``value``: (N,) e.g. z - z_ref, m; low-passed here by the ``LOWPASS_WINDOW_S``
    trailing mean.
    """
    if not len(drops_s):
        return None
    mean = trailing_mean(t, value, LOWPASS_WINDOW_S)
    return max(lowpassed_change(t, mean, t0, t0 + MASS_CHANGE_WINDOW_S) for t0 in drops_s)


def estimated_altitude(signals: RunSignals, t: np.ndarray, latency_ticks: int
                       ) -> Optional[np.ndarray]:
    """(N,) z of the state estimate of each truth sample ``t``, m (NaN where none).

    The measurement stamped k + latency is the estimate of tick k.
    """
    if signals.measured_state is None or signals.tick_s is None:
        return None
    measured = signals.measured_state
    i, j = _matched(measured.t_s, t, latency_ticks * signals.tick_s, 0.25 * signals.tick_s)
    out = np.full(t.size, np.nan)
    out[j] = measured.values[i, 2]
    return out


def _mass_changes(signals: RunSignals, t: np.ndarray, ref: np.ndarray,
                  events, estimated_z: Optional[np.ndarray] = None) -> list[MassChange]:
    out = []
    z = signals.position.values[:, 2]
    lowpassed = trailing_mean(t, z - ref[:, 2], LOWPASS_WINDOW_S)
    seen = None if estimated_z is None else \
        trailing_mean(t, estimated_z - ref[:, 2], LOWPASS_WINDOW_S)
    for k, (t0, kind, end) in enumerate(events):
        over = signals.run_end_s if end is None else end
        window_end = min(over + MASS_CHANGE_WINDOW_S, signals.run_end_s)
        if k + 1 < len(events):
            window_end = min(window_end, events[k + 1][0])
        dev, t_max = max_abs_deviation(t, z, ref[:, 2], t0, window_end)
        # The mean deviation against a zero reference: max_abs_deviation of the mean.
        dev_lp, t_lp = max_abs_deviation(t, lowpassed, np.zeros_like(lowpassed), t0, window_end)
        change_lp = lowpassed_change(t, lowpassed, t0, window_end)
        change_seen = None if seen is None else lowpassed_change(t, seen, t0, window_end)
        before = after = None
        if signals.true_mass is not None and len(signals.true_mass):
            i = int(np.searchsorted(signals.true_mass.t_s, t0, side='left')) - 1
            before = float(signals.true_mass.values[i]) if i >= 0 else None
            after = _held(signals.true_mass, over)
        out.append(MassChange(t0, kind, end, before, after, window_end, dev, t_max, dev_lp,
                              t_lp, change_lp, change_seen))
    return out


def _mass_estimate(signals: RunSignals, events) -> Optional[MassEstimateAnalysis]:
    est, truth = signals.mass_estimate, signals.true_mass
    if est is None or truth is None or len(est) == 0 or len(truth) == 0:
        return None
    rel = relative_mass_error(est, truth)
    i = np.searchsorted(truth.t_s, est.t_s, side='right') - 1
    true_at = np.where(i >= 0, truth.values[np.clip(i, 0, None)], np.nan)
    bounds = [signals.run_start_s] + [e[0] for e in events] + [signals.run_end_s]
    windows = []
    for k, (a, b) in enumerate(zip(bounds[:-1], bounds[1:])):
        last = k == len(bounds) - 2
        windows.append(replace(convergence(est.t_s, rel, a, b, include_end=last),
                               **estimate_peaks(est.t_s, est.values, true_at, a, b, last)))
    from_start, after = windows[0], tuple(windows[1:])
    final = mean_abs_over_last(est.t_s, rel, FINAL_WINDOW_S)
    return MassEstimateAnalysis(MASS_TOLERANCE_RATIO, from_start, after,
                                final if math.isfinite(final) else None)


def _path(signals: RunSignals, t: np.ndarray, ref: np.ndarray) -> Optional[PathAnalysis]:
    programs = signals.programs
    spans = []
    for k, p in enumerate(programs):
        if isinstance(p, TrajectoryReference):
            until = programs[k + 1].t_s if k + 1 < len(programs) else math.inf
            spans.append((p.t_s, min(p.end_s, until)))
    if not spans:
        return None
    if signals.state_source == GROUND_TRUTH:
        # The controller's tracking errors are against its measured position: not the truth.
        return PathAnalysis(tuple(spans), path_rms_error(t, ref - signals.position.values,
                                                         spans), GROUND_TRUTH)
    errors = signals.tracking_errors
    if errors is not None and len(errors):
        return PathAnalysis(tuple(spans), path_rms_error(errors.t_s, errors.values, spans),
                            'tracking_errors')
    return PathAnalysis(tuple(spans), path_rms_error(t, ref - signals.position.values, spans),
                        'odometry')


def analyse_run(signals: RunSignals, criteria: Optional[Mapping[str, float]] = None,
                missed_deadlines: Optional[int] = None) -> RunMetrics:
    """Compute every metric of a run and check the pass criteria.

    Parameters
    ----------
    signals : RunSignals
    criteria : mapping of str to float, optional
        Pass criteria (``scenario.PASS_CRITERIA_KEYS``), each ``value <= threshold``.
        ``max_altitude_deviation_after_mass_change_m`` judges what the change
        did to the low-passed deviation
        (:attr:`MassChange.max_altitude_change_lowpass_m`): under sensor noise
        the raw maximum measures the noise and the low-passed one the state
        estimate's wander, not the drop. Both are reported beside it (in the
        criterion's detail too).
    missed_deadlines : int, optional
        Missed lockstep deadlines of the run, if known.

    Returns
    -------
    RunMetrics
    """
    t = signals.position.t_s
    ref = reference_signal(signals, t)
    events = mass_change_events(signals)
    step = _step_analysis(signals, t, [e[0] for e in events] + _force_change_times(signals))
    measurement = None
    if (signals.true_state is not None and signals.measured_state is not None
            and signals.tick_s is not None):
        measurement = measurement_errors(signals.measured_state, signals.true_state,
                                         signals.tick_s)
    estimated_z = None
    if measurement is not None and signals.state_source == GROUND_TRUTH:
        estimated_z = estimated_altitude(signals, t, measurement.latency_ticks)
    changes = _mass_changes(signals, t, ref, events, estimated_z)
    devs = [c.max_altitude_deviation_m for c in changes if c.max_altitude_deviation_m is not None]
    max_dev = max(devs) if devs else None
    lows = [c.max_altitude_deviation_lowpass_m for c in changes
            if c.max_altitude_deviation_lowpass_m is not None]
    max_low = max(lows) if lows else None
    moves = [c.max_altitude_change_lowpass_m for c in changes
             if c.max_altitude_change_lowpass_m is not None]
    max_move = max(moves) if moves else None
    seen = [c.max_altitude_change_estimated_m for c in changes
            if c.max_altitude_change_estimated_m is not None]
    max_seen = max(seen) if seen else None
    mass = _mass_estimate(signals, events)
    path = _path(signals, t, ref)
    final = final_position_error(t, signals.position.values, ref)
    final_value = final if math.isfinite(final) else None

    values: dict[str, tuple[Optional[float], str]] = {
        'final_position_error_m': (final_value, 'mean ||r - p|| over the last 1 s'
                                   if final_value is not None else 'no reference at the end'),
        'max_altitude_deviation_after_mass_change_m': (
            max_move, f'max over {len(changes)} mass change(s) of the change of the '
            f'{LOWPASS_WINDOW_S:g} s trailing mean of z - z_ref from its value at the change '
            f'(its largest value {"n/a" if max_low is None else format(max_low, ".4g")} m, '
            f'raw max |z - z_ref| {"n/a" if max_dev is None else format(max_dev, ".4g")} m)'
            if changes else 'no mass change in the run'),
        'mass_estimate_error_ratio': (
            None if mass is None else mass.final_relative_error,
            'final |m_hat - m| / m (mean over the last 1 s)' if mass is not None
            else 'no mass estimate recorded (controller set without estimator)'
            if signals.mass_estimate is None or not len(signals.mass_estimate)
            else 'no true mass recorded'),
        'path_rms_error_m': (
            None if path is None else path.rms_error_m,
            f'over the trajectory span ({path.source})' if path is not None
            else 'no trajectory in the run'),
        'max_missed_deadlines': (
            None if missed_deadlines is None else float(missed_deadlines),
            'missed lockstep deadlines' if missed_deadlines is not None
            else 'missed deadlines not recorded with the bag'),
    }
    results = evaluate_criteria(criteria or {}, values)
    return RunMetrics(signals.run_start_s, signals.run_end_s, step, tuple(changes), max_dev,
                      mass, path, final_value, missed_deadlines, results, max_low,
                      max_move, max_seen, signals.state_source, measurement)
