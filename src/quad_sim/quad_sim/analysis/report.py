"""``bag_report``: metrics and figures of a run, computed from its recorded bag alone.

Usage::

    bag_report BAG [BAG2] [--out DIR] [--force] [--scenario NAME] [--no-figures] [--check]

One bag writes ``DIR/report.json`` and ``DIR/figures/*.png`` and prints a
summary. Two bags (e.g. the ``fo_ib`` and ``pid`` runs of one scenario)
write ``DIR/report_<label>.json`` for each, ``DIR/comparison.json`` and
figures overlaying both runs, and print a side-by-side table (a Markdown
pipe table, readable in a terminal). ``DIR`` defaults to a directory of its
own beside the bag, ``<bag>_report`` (``runs/cm/bag`` -> ``runs/cm/bag_report``:
never over the ``runs/cm/report.json`` of ``run_scenario``, which also knows
the node summaries), for two bags to ``bag_report_comparison/`` in the
directory holding both. An existing ``report.json`` (``report_<label>.json``,
``comparison.json``) is never overwritten without ``--force``.

Labels come from the bag's ``custom_data['controller']``, else from the bag
directory name (its parent's when it is called ``bag``). Pass criteria come
from ``--scenario NAME`` (a name or a ``.yaml`` path) or the bag's
``custom_data['scenario']``; the missed-deadline count from
``custom_data['missed_deadlines']``. A criterion that does not apply to a
run (no mass change, no trajectory, no mass estimate in the ``pid`` set) is
reported as not applicable, never as passed.

Pass criteria (a scenario's ``pass_criteria``; each passes if value <= threshold):

- ``final_position_error_m``: mean ``||r - p||`` over the last 1 s;
- ``max_altitude_deviation_after_mass_change_m``: the largest
  ``max |trailing 0.5 s mean of (z - z_ref)|`` after a mass change (the
  drop, not the sensor noise; the raw ``max |z - z_ref|`` is reported beside
  it; n/a without a mass change);
- ``mass_estimate_error_ratio``: final ``|m_hat - m| / m``, mean over the
  last 1 s (n/a without ``/quad/mass_estimate``, e.g. the ``pid`` set);
- ``path_rms_error_m``: RMS tracking error over the trajectory span (n/a
  without a recorded trajectory);
- ``max_missed_deadlines``: the run's missed lockstep deadlines (n/a when
  not known: not in ``custom_data`` and not given to :func:`report_bag`).

The verdict is ``fail`` if any criterion failed, ``pass`` if at least one
passed and none failed, ``n/a`` otherwise. See :mod:`quad_sim.analysis.metrics` for
the definitions of every metric.

Exit status: 0 when the report was produced (pass/fail is in the output;
with ``--check`` a failed criterion exits 1), 1 if a bag is missing, damaged
or holds no odometry, or the scenario cannot be loaded (one line on
stderr), 2 on a usage error or when a report would be overwritten without
``--force`` (one line naming the file).

State judged: the true state ``/quad/ground_truth/odom`` when the bag has
it, else (older bags) the measured ``/quad/odom``; ``state_source`` in the
report and a summary line say which. With both, the report's
``measurement`` section gives the odometry's latency (whole ticks) and its
per-channel error mean and standard deviation against the truth, at that
latency.

Time base: message header stamps (sim time, s). A realtime run's stamps
are wall-clock epoch times; they are shifted to start at the first
odometry stamp. Commands stamped zero ("at the next tick") take effect at
their log time.

Python API (used by the orchestrator): :func:`report_bag`,
:func:`compare_reports`; :func:`load_run` and :func:`write_figures` for
finer control. The metrics themselves are in the pure
:mod:`quad_sim.analysis.metrics`.
"""

from __future__ import annotations

import argparse
import json
import math
import os
import re
import sys
from dataclasses import asdict, dataclass, field, replace
from pathlib import Path
from typing import Any, Mapping, Optional, Sequence

import numpy as np

from quad_common import topics
from quad_common.config import ConfigError, load_schedule
from quad_common.conversions import (InvalidMessage, mass_from_msg, odometry_from_msg,
                                     payload_flow_from_msg, pose_from_msg, quaternion_from_msg,
                                     require_finite, stamp_to_ns)
from quad_common.rotations import quaternion_to_euler
from quad_sim.analysis import metrics
from quad_sim.bag.reader import (BagCorruptError, MessageDeserializationError,
                                 UnknownMessageTypeError, UnsupportedBagError, open_bag)
from quad_sim.analysis.metrics import (MetricsInputError, PoseReference, RunMetrics,
                                       RunSignals, Series, TrajectoryReference)
from quad_sim.plant.payload import FlowProfile, FlowProfileError

REPORT_FORMAT = 'quad_sim.bag_report/1'
PROG = 'bag_report'
FIGURE_DPI = 110
#: Stamps above this are wall-clock epoch times (a sim run is at most an hour), s.
EPOCH_THRESHOLD_S = 1e8

ODOM = topics.absolute(topics.ODOM)
GROUND_TRUTH_ODOM = topics.absolute(topics.GROUND_TRUTH_ODOM)
TRUE_MASS = topics.absolute(topics.TRUE_MASS)
TRUE_DISTURBANCE = topics.absolute(topics.TRUE_DISTURBANCE)
SETPOINT_POSE = topics.absolute(topics.SETPOINT_POSE)
SETPOINT_TRAJECTORY = topics.absolute(topics.SETPOINT_TRAJECTORY)
PAYLOAD_DROP = topics.absolute(topics.PAYLOAD_DROP)
PAYLOAD_FLOW = topics.absolute(topics.PAYLOAD_FLOW)
DISTURBANCE_FORCE = topics.absolute(topics.DISTURBANCE_FORCE)
MASS_ESTIMATE = topics.absolute(topics.MASS_ESTIMATE)
ATTITUDE_SETPOINT = topics.absolute(topics.ATTITUDE_SETPOINT)
TRACKING_ERRORS = topics.absolute(topics.POSITION_CTRL_ERRORS)
#: Topics the report reads (the streams it does not need, e.g. rotor speeds, stay packed).
READ_TOPICS = (ODOM, GROUND_TRUTH_ODOM, TRUE_MASS, TRUE_DISTURBANCE, SETPOINT_POSE,
               SETPOINT_TRAJECTORY, PAYLOAD_DROP, PAYLOAD_FLOW, DISTURBANCE_FORCE, MASS_ESTIMATE,
               ATTITUDE_SETPOINT, TRACKING_ERRORS)
#: Commands whose zero stamp means "at the next tick".
_COMMAND_TOPICS = (SETPOINT_POSE, SETPOINT_TRAJECTORY, PAYLOAD_DROP, PAYLOAD_FLOW,
                   DISTURBANCE_FORCE)


class ReportError(ValueError):
    """A bag cannot be reported on: no odometry, an invalid message, bad custom data."""


#: What reading and reporting on a bag can raise for bad input: a command prints it and
#: exits 1. OSError also covers a missing bag (BagNotFoundError) and an unwritable output
#: directory.
REPORT_ERRORS = (OSError, BagCorruptError, UnsupportedBagError, MessageDeserializationError,
                 UnknownMessageTypeError, ReportError, MetricsInputError, ConfigError)


# -- reading a bag -----------------------------------------------------------------------
@dataclass(frozen=True)
class RunData:
    """One run as read from its bag: the metric inputs plus what only the figures need.

    Attributes
    ----------
    bag_path : pathlib.Path
    label : str
        Short name of the run (controller set or directory name).
    controller, scenario : str or None
        From the bag's ``custom_data``.
    custom_data : dict of str to str
    time_origin_s : float, s
        Subtracted from every stamp (0 for sim time).
    signals : quad_sim.analysis.metrics.RunSignals
    euler_rad : Series
        Attitude (N, 3) of the judged state (``signals.state_source``): roll,
        pitch, yaw (yaw unwrapped), rad.
    attitude_setpoint_rad : Series or None
        Desired roll, pitch, yaw (M, 3), rad.
    message_counts : dict of str to int
        Messages per topic in the bag.
    """

    bag_path: Path
    label: str
    controller: Optional[str]
    scenario: Optional[str]
    custom_data: dict
    time_origin_s: float
    signals: RunSignals
    euler_rad: Series
    attitude_setpoint_rad: Optional[Series]
    message_counts: dict = field(default_factory=dict)


def _vec(v) -> tuple[float, float, float]:
    return (v.x, v.y, v.z)


def _series(rows: list, width: int) -> Optional[Series]:
    """Series from [(t_ns, values...)], sorted by time (stamps need not arrive in order)."""
    if not rows:
        return None
    data = np.asarray(rows, dtype=float).reshape(len(rows), -1)
    order = np.argsort(data[:, 0], kind='stable')
    data = data[order]
    values = data[:, 1] if width == 1 else data[:, 1:1 + width]
    return Series(data[:, 0], values)


def _default_label(bag_path: Path) -> str:
    """Name of the bag directory, or of its parent when it is the orchestrator's ``bag``."""
    path = bag_path.parent if bag_path.name == 'metadata.yaml' or bag_path.suffix == '.mcap' \
        else bag_path
    path = path.resolve()
    if path.name == 'bag' and path.parent.name:
        return path.parent.name
    return path.name or 'run'


def _trajectory(msg) -> tuple[tuple, tuple, Optional[tuple]]:
    """(times_s, positions_m, velocities_m_s or None) of a MultiDOFJointTrajectory."""
    times, positions, velocities = [], [], []
    for i, point in enumerate(msg.points):
        if not point.transforms:
            raise InvalidMessage(f'points[{i}].transforms is empty (need the position)')
        times.append(point.time_from_start.sec + point.time_from_start.nanosec * 1e-9)
        positions.append(require_finite(f'points[{i}].transforms[0].translation',
                                        _vec(point.transforms[0].translation)))
        if point.velocities:
            velocities.append(require_finite(f'points[{i}].velocities[0].linear',
                                             _vec(point.velocities[0].linear)))
    if not times:
        raise InvalidMessage('points is empty')
    if any(b <= a for a, b in zip(times, times[1:])):
        raise InvalidMessage('points[].time_from_start must increase strictly')
    vel = tuple(velocities) if len(velocities) == len(times) else None
    return tuple(times), tuple(positions), vel


class _Collector:
    """Decodes messages topic by topic into plain rows (stamps kept in ns)."""

    def __init__(self) -> None:
        self.rows: dict[str, list] = {name: [] for name in READ_TOPICS}
        self.commands: list[tuple[str, int, int, Any]] = []  # topic, stamp, log time, payload

    def add(self, topic: str, msg: Any, log_time_ns: int) -> None:
        stamp = stamp_to_ns(msg.header.stamp)
        if topic in (ODOM, GROUND_TRUTH_ODOM):
            # Columns as metrics.STATE_CHANNELS: position, velocity, roll/pitch/yaw, rates.
            position, q, velocity, rates = odometry_from_msg(msg)
            self.rows[topic].append((stamp, *position, *velocity, *quaternion_to_euler(*q),
                                     *rates))
        elif topic in (TRUE_MASS, MASS_ESTIMATE):
            self.rows[topic].append((stamp, mass_from_msg(msg)))
        elif topic == TRUE_DISTURBANCE:
            self.rows[topic].append((stamp, *require_finite('wrench.force',
                                                            _vec(msg.wrench.force))))
        elif topic == TRACKING_ERRORS:
            self.rows[topic].append((stamp, *require_finite('vector', _vec(msg.vector))))
        elif topic == ATTITUDE_SETPOINT:
            self.rows[topic].append((stamp, *quaternion_to_euler(*quaternion_from_msg(msg))))
        elif topic == SETPOINT_POSE:
            self.commands.append((topic, stamp, log_time_ns, pose_from_msg(msg)[0]))
        elif topic == SETPOINT_TRAJECTORY:
            self.commands.append((topic, stamp, log_time_ns, _trajectory(msg)))
        elif topic == PAYLOAD_FLOW:
            self.commands.append((topic, stamp, log_time_ns,
                                  tuple(payload_flow_from_msg(msg, math.inf))))
        elif topic in (PAYLOAD_DROP, DISTURBANCE_FORCE):
            self.commands.append((topic, stamp, log_time_ns, None))


def load_run(bag_path: str | Path, label: Optional[str] = None) -> RunData:
    """Read the signals of one run from its bag.

    Parameters
    ----------
    bag_path : str or pathlib.Path
        Bag directory or ``.mcap`` file.
    label : str, optional
        Name of the run (default: ``custom_data['controller']`` or the
        directory name).

    Returns
    -------
    RunData

    Raises
    ------
    quad_sim.bag.BagNotFoundError, quad_sim.bag.BagCorruptError,
    quad_sim.bag.UnsupportedBagError
        If the bag cannot be opened or read.
    ReportError
        If the bag holds no odometry or an invalid message.

    The motion signals (``signals.position``, ``euler_rad``) are the true
    state when the bag has ``/quad/ground_truth/odom``, else the odometry
    (``signals.state_source``). A reference rebuilt from tracking errors
    uses the odometry: the controller computed them from what it measured.
    """
    bag_path = Path(bag_path)
    bag = open_bag(bag_path)
    custom = {str(k): str(v) for k, v in ((bag.metadata or {}).get('custom_data') or {}).items()}
    counts = {name: info.message_count for name, info in bag.topics.items()}
    if not counts.get(ODOM):
        raise ReportError(f'{bag_path}: no {ODOM} messages in the bag (topics: '
                          f'{", ".join(sorted(counts)) or "none"})')
    collector = _Collector()
    wanted = [t for t in READ_TOPICS if counts.get(t)]
    for message in bag.messages(topics=wanted):
        msg = message.deserialize()
        try:
            collector.add(message.topic, msg, message.log_time_ns)
        except InvalidMessage as err:
            raise ReportError(f'{bag_path}: invalid message on {message.topic} at log time '
                              f'{message.log_time_ns * 1e-9:.3f} s: {err}') from None

    odom_rows = collector.rows[ODOM]
    first_ns = min(r[0] for r in odom_rows)
    last_ns = max(r[0] for r in odom_rows)
    origin_ns = first_ns if first_ns * 1e-9 > EPOCH_THRESHOLD_S else 0

    def seconds(rows: list) -> list:
        return [((r[0] - origin_ns) * 1e-9, *r[1:]) for r in rows]

    def effective_s(stamp_ns: int, log_ns: int) -> float:
        if stamp_ns == 0:  # "at the next tick": when it was received, if that is on our clock
            stamp_ns = log_ns if first_ns <= log_ns <= last_ns else first_ns
        return (stamp_ns - origin_ns) * 1e-9

    odom = np.asarray(seconds(odom_rows), dtype=float)
    odom = odom[np.argsort(odom[:, 0], kind='stable')]
    truth_rows = collector.rows[GROUND_TRUTH_ODOM]
    truth = None
    if truth_rows:
        truth = np.asarray(seconds(truth_rows), dtype=float)
        truth = truth[np.argsort(truth[:, 0], kind='stable')]
    judged = odom if truth is None else truth
    programs, flows, drops, forces = [], [], [], []
    for topic, stamp_ns, log_ns, payload in collector.commands:
        t = effective_s(stamp_ns, log_ns)
        if topic == SETPOINT_POSE:
            programs.append(PoseReference(t, tuple(payload)))
        elif topic == SETPOINT_TRAJECTORY:
            programs.append(TrajectoryReference(t, *payload))
        elif topic == PAYLOAD_FLOW:
            try:
                flows.append(FlowProfile(t, payload))
            except FlowProfileError:
                pass        # the simulator refused it too: nothing was released
        elif topic == PAYLOAD_DROP:
            drops.append(t)
        else:
            forces.append(t)

    rows = {name: seconds(collector.rows[name]) for name in READ_TOPICS
            if name not in (ODOM, GROUND_TRUTH_ODOM)}
    tracking = _series(rows[TRACKING_ERRORS], 3)
    reference = None
    if not programs and tracking is not None:
        # Setpoints not recorded: the controller's reference is position + (z9, z11, z7).
        position_at = np.column_stack([np.interp(tracking.t_s, odom[:, 0], odom[:, 1 + k])
                                       for k in range(3)])
        reference = Series(tracking.t_s, position_at + tracking.values)
    signals = RunSignals(
        position=Series(judged[:, 0], judged[:, 1:4]),
        programs=tuple(programs),
        true_mass=_series(rows[TRUE_MASS], 1),
        mass_estimate=_series(rows[MASS_ESTIMATE], 1),
        tracking_errors=tracking,
        true_force=_series(rows[TRUE_DISTURBANCE], 3),
        force_event_times_s=tuple(sorted(forces)),
        flows=tuple(sorted(flows, key=lambda f: f.start_time_s)),
        drop_times_s=tuple(sorted(drops)),
        reference=reference,
        state_source=metrics.ODOMETRY if truth is None else metrics.GROUND_TRUTH,
        true_state=None if truth is None else Series(truth[:, 0], truth[:, 1:]),
        measured_state=Series(odom[:, 0], odom[:, 1:]),
        tick_s=load_schedule().tick_period_s,
    )
    euler = judged[:, 7:10].copy()
    euler[:, 2] = np.unwrap(euler[:, 2])
    setpoint = _series(rows[ATTITUDE_SETPOINT], 3)
    if setpoint is not None:
        sp = setpoint.values.copy()
        sp[:, 2] = np.unwrap(sp[:, 2])
        setpoint = Series(setpoint.t_s, sp)
    controller = custom.get('controller') or None
    return RunData(bag_path, label or controller or _default_label(bag_path), controller,
                   custom.get('scenario') or None, custom, origin_ns * 1e-9, signals,
                   Series(judged[:, 0], euler), setpoint, counts)


# -- report dictionaries -----------------------------------------------------------------
def _jsonable(value: Any) -> Any:
    """Plain JSON types; non-finite floats become None (JSON has no inf/NaN)."""
    if isinstance(value, dict):
        return {str(k): _jsonable(v) for k, v in value.items()}
    if isinstance(value, (list, tuple)):
        return [_jsonable(v) for v in value]
    if isinstance(value, (bool, np.bool_)):
        return bool(value)
    if isinstance(value, (int, np.integer)):
        return int(value)
    if isinstance(value, (float, np.floating)):
        return float(value) if math.isfinite(value) else None
    return value


def _step_dict(step: Optional[metrics.StepAnalysis]) -> Optional[dict]:
    if step is None:
        return None
    return {'t_step_s': step.t_step_s, 't_end_s': step.t_end_s, 'source': step.source,
            'reference_m': list(step.reference_m), 'initial_m': list(step.initial_m),
            'axes': {axis: asdict(getattr(step, axis)) for axis in metrics.AXES}}


#: The measurement section's channel groups: (key, unit, columns of STATE_CHANNELS).
_MEASUREMENT_GROUPS = (('position_m', 'm', (0, 1, 2)), ('velocity_m_s', 'm/s', (3, 4, 5)),
                       ('attitude_rad', 'rad', (6, 7, 8)), ('body_rates_rad_s', 'rad/s',
                                                            (9, 10, 11)))


def _measurement_dict(m: Optional[metrics.MeasurementAnalysis]) -> Optional[dict]:
    if m is None:
        return None
    groups = {key: {metrics.STATE_CHANNELS[c]: {'mean': m.mean[c], 'std': m.std[c]}
                    for c in cols} for key, _, cols in _MEASUREMENT_GROUPS}
    return {'latency_ticks': m.latency_ticks, 'latency_ms': m.latency_ms, 'tick_s': m.tick_s,
            'samples': m.samples, 'rms_by_latency': list(m.rms_by_latency),
            'statistics_at': 'odom(k) - truth(k - latency_ticks), matched by header stamp',
            **groups}


def _missed_deadlines(custom: Mapping[str, str], notes: list) -> Optional[int]:
    text = custom.get('missed_deadlines')
    if text is None:
        return None
    try:
        value = int(text)
    except ValueError:
        notes.append(f"custom_data missed_deadlines is {text!r}, not an integer; ignored")
        return None
    return value


def build_report(run: RunData, result: RunMetrics, scenario: Optional[str],
                 criteria_source: Optional[str], figures: Sequence[str] = (),
                 notes: Sequence[str] = ()) -> dict:
    """The ``report.json`` mapping of one run (all floats finite or None).

    Keys: ``format``, ``bag``, ``label``, ``controller``, ``scenario``,
    ``criteria_source``, ``time_origin_s``, ``state_source``, ``reference_source``,
    ``run``, ``step``, ``mass_changes``, ``mass_estimate``, ``path``,
    ``final_position_error_m``, ``missed_deadlines``, ``measurement``, ``criteria``,
    ``verdict``, ``figures``, ``notes``.

    ``state_source`` is ``ground_truth`` (``/quad/ground_truth/odom``) or
    ``odom`` (no truth in the bag). ``measurement`` (None without both) has
    ``latency_ticks``, ``latency_ms``, ``tick_s``, ``samples``,
    ``rms_by_latency`` and, per group ``position_m``, ``velocity_m_s``
    (base_link), ``attitude_rad`` (roll, pitch, yaw, wrapped) and
    ``body_rates_rad_s``, each channel's ``mean`` and ``std`` of
    ``odom(k) - truth(k - latency_ticks)``: at the best latency, not at equal
    stamps (where a latency would add the motion to the noise).
    """
    mass = result.mass_estimate
    notes = list(notes)
    if result.state_source == metrics.ODOMETRY:
        notes.append(f'no {GROUND_TRUTH_ODOM} in the bag (older bag): the motion metrics '
                     f'judge the measured {ODOM}')
    if run.signals.programs:
        reference_source = 'setpoints'
    elif run.signals.reference is not None:
        reference_source = 'tracking_errors'
        notes.append('no setpoint or trajectory recorded: the reference is rebuilt from '
                     'odometry + tracking errors (no path span known)')
    else:
        reference_source = None
        notes.append('no setpoint, trajectory or tracking errors recorded: no reference, '
                     'so no step, altitude or final-error metrics')
    report = {
        'format': REPORT_FORMAT,
        'bag': str(run.bag_path),
        'label': run.label,
        'controller': run.controller,
        'scenario': scenario,
        'criteria_source': criteria_source,
        'time_origin_s': run.time_origin_s,
        'state_source': result.state_source,
        'reference_source': reference_source,
        'run': {'start_s': result.run_start_s, 'end_s': result.run_end_s,
                'duration_s': result.run_end_s - result.run_start_s,
                'message_counts': dict(sorted(run.message_counts.items()))},
        'step': _step_dict(result.step),
        'mass_changes': {'events': [asdict(c) for c in result.mass_changes],
                         'max_altitude_deviation_m': result.max_altitude_deviation_m,
                         'max_altitude_deviation_lowpass_m':
                             result.max_altitude_deviation_lowpass_m,
                         'max_altitude_change_lowpass_m': result.max_altitude_change_lowpass_m,
                         'max_altitude_change_estimated_m':
                             result.max_altitude_change_estimated_m,
                         'lowpass': f'trailing {metrics.LOWPASS_WINDOW_S:g} s moving mean'},
        'mass_estimate': None if mass is None else asdict(mass),
        'path': None if result.path is None else {
            'spans_s': [list(s) for s in result.path.spans_s],
            'rms_error_m': result.path.rms_error_m, 'source': result.path.source},
        'final_position_error_m': result.final_position_error_m,
        'missed_deadlines': result.missed_deadlines,
        'measurement': _measurement_dict(result.measurement),
        'criteria': [asdict(c) for c in result.criteria],
        'verdict': result.verdict,
        'figures': list(figures),
        'notes': notes,
    }
    return _jsonable(report)


# -- criteria ----------------------------------------------------------------------------
def _criteria(scenario: Any, run: RunData, notes: list
              ) -> tuple[dict, Optional[str], Optional[str]]:
    """(pass criteria, scenario name, source) from an explicit scenario or the bag.

    An explicitly requested scenario that cannot be loaded is an error
    (:class:`~quad_common.config.ConfigError`); one named by the bag is a note.
    """
    from quad_sim.scenario import Scenario, load_scenario

    if isinstance(scenario, Scenario):
        return dict(scenario.pass_criteria), scenario.name, 'argument'
    name, source = (scenario, '--scenario') if scenario else (run.scenario, 'bag custom_data')
    if not name:
        return {}, None, None
    from quad_common.config import load_vehicle
    try:
        loaded = load_scenario(name, load_vehicle())
    except ConfigError as err:
        if scenario:
            raise
        notes.append(f'scenario {name!r} named by the bag could not be loaded ({err}); '
                     'no pass criteria checked')
        return {}, name, None
    return dict(loaded.pass_criteria), loaded.name, source


def analyse(run: RunData, scenario: Any = None, missed_deadlines: Optional[int] = None
            ) -> tuple[RunMetrics, Optional[str], Optional[str], list]:
    """Metrics of a loaded run: (metrics, scenario name, criteria source, notes)."""
    notes: list[str] = []
    criteria, name, source = _criteria(scenario, run, notes)
    if missed_deadlines is None:
        missed_deadlines = _missed_deadlines(run.custom_data, notes)
    return metrics.analyse_run(run.signals, criteria, missed_deadlines), name, source, notes


def report_bag(bag_path: str | Path, out_dir: str | Path, scenario: Any = None,
               figures: bool = True, missed_deadlines: Optional[int] = None) -> dict:
    """Compute a bag's metrics, write ``out_dir/report.json`` (and figures), return the report.

    Parameters
    ----------
    bag_path : str or pathlib.Path
        Bag directory or ``.mcap`` file.
    out_dir : str or pathlib.Path
        Where ``report.json`` and ``figures/*.png`` go (created if needed).
    scenario : str or quad_sim.scenario.Scenario, optional
        Source of the pass criteria (default: the bag's ``custom_data['scenario']``).
    figures : bool, optional
        Write the PNG figures.
    missed_deadlines : int, optional
        Missed lockstep deadlines of the run (default: ``custom_data['missed_deadlines']``).

    Returns
    -------
    dict
        The report (see :func:`build_report` for the keys).

    Raises
    ------
    ReportError, quad_common.config.ConfigError, OSError
        And the bag errors of :func:`load_run`.
    """
    out_dir = Path(out_dir)
    run = load_run(bag_path)
    result, name, source, notes = analyse(run, scenario, missed_deadlines)
    out_dir.mkdir(parents=True, exist_ok=True)
    paths = write_figures([run], out_dir / 'figures', [result]) if figures else []
    report = build_report(run, result, name, source,
                          [str(p.relative_to(out_dir)) for p in paths], notes)
    _write_json(out_dir / 'report.json', report)
    return report


def _write_json(path: Path, data: Any) -> None:
    path.write_text(json.dumps(data, indent=2, allow_nan=False) + '\n', encoding='utf-8')


# -- text --------------------------------------------------------------------------------
def _fmt(value: Optional[float], spec: str = '.4g') -> str:
    return 'n/a' if value is None else format(value, spec)


def format_summary(report: Mapping[str, Any]) -> str:
    """Human-readable multi-line summary of one report."""
    lines = []
    run = report['run']
    head = f"{report['label']}: {report['bag']}"
    extras = [f"controller {report['controller']}" if report['controller'] else None,
              f"scenario {report['scenario']}" if report['scenario'] else None,
              f"{run['duration_s']:.2f} s"]
    lines.append(f"{head} ({', '.join(e for e in extras if e)})")
    lines.append('state judged: ' + ('true state (' + GROUND_TRUTH_ODOM + ')'
                                     if report['state_source'] == metrics.GROUND_TRUTH
                                     else f'measured {ODOM} (no ground truth in the bag)'))
    lines.append(_measurement_line(report.get('measurement')))
    step = report['step']
    if step is None:
        lines.append('step response: no pose setpoint in the bag')
    else:
        ref = ', '.join(f'{v:.3f}' for v in step['reference_m'])
        lines.append(f"step response: to ({ref}) m at {step['t_step_s']:.2f} s "
                     f"({step['source']}), window {step['t_step_s']:.2f}-{step['t_end_s']:.2f} s")
        lines.append(f"  {'axis':<4} {'step (m)':>9} {'settling (s)':>12} {'overshoot (%)':>13} "
                     f"{'ss error (m)':>12} {'ITAE (m s^2)':>12}")
        for axis in metrics.AXES:
            a = step['axes'][axis]
            settling = ('not settled' if a['settled'] is False else _fmt(a['settling_time_s']))
            lines.append(f"  {axis:<4} {a['step_m']:>9.4g} {settling:>12} "
                         f"{_fmt(a['overshoot_pct']):>13} {_fmt(a['steady_state_error_m']):>12} "
                         f"{_fmt(a['itae_m_s2']):>12}")
    events = report['mass_changes']['events']
    if not events:
        lines.append('mass changes: none')
    else:
        changes = report['mass_changes']
        seen = changes.get('max_altitude_change_estimated_m')
        lines.append(f"mass changes: {len(events)}; altitude moved by "
                     f"{_fmt(changes.get('max_altitude_change_lowpass_m'))} m low-passed "
                     f"({changes['lowpass']}, from its value at the change"
                     + ('' if seen is None else f"; {_fmt(seen)} m as the controllers "
                        "estimated it") + "); max deviation "
                     f"{_fmt(changes['max_altitude_deviation_lowpass_m'])} m low-passed, "
                     f"{_fmt(changes['max_altitude_deviation_m'])} m raw")
        lines.append(f"  {'t (s)':>8} {'kind':<5} {'mass (kg)':>17} {'max |z - z_ref| (m)':>19} "
                     f"{'at (s)':>8} {'low-passed (m)':>14} {'at (s)':>8} {'moved (m)':>10}")
        for e in events:
            masses = f"{_fmt(e['mass_before_kg'], '.2f')} -> {_fmt(e['mass_after_kg'], '.2f')}"
            lines.append(f"  {e['t_s']:>8.2f} {e['kind']:<5} {masses:>17} "
                         f"{_fmt(e['max_altitude_deviation_m']):>19} "
                         f"{_fmt(e['t_max_s'], '.2f'):>8} "
                         f"{_fmt(e['max_altitude_deviation_lowpass_m']):>14} "
                         f"{_fmt(e['t_max_lowpass_s'], '.2f'):>8} "
                         f"{_fmt(e.get('max_altitude_change_lowpass_m')):>10}")
    mass = report['mass_estimate']
    if mass is None:
        lines.append('mass estimate: none recorded')
    else:
        tol = mass['tolerance_ratio'] * 100
        lines.append(f"mass estimate: within {tol:g} % after {_conv(mass['from_start'])} from "
                     f"the start, {_peaks(mass['from_start'])}; final relative error "
                     f"{_fmt(_pct(mass['final_relative_error']))} %")
        for c in mass['after_changes']:
            lines.append(f"  after the change at {c['t_from_s']:.2f} s: {_conv(c)}, "
                         f"{_peaks(c)}")
    path = report['path']
    if path is None:
        lines.append('path: no trajectory')
    else:
        spans = ', '.join(f'{a:.2f}-{b:.2f} s' for a, b in path['spans_s'])
        lines.append(f"path: RMS error {_fmt(path['rms_error_m'])} m over {spans} "
                     f"(from {path['source']})")
    lines.append(f"final position error: {_fmt(report['final_position_error_m'])} m "
                 '(mean over the last 1 s)')
    if report['missed_deadlines'] is not None:
        lines.append(f"missed deadlines: {report['missed_deadlines']}")
    if report['criteria']:
        lines.append(f"pass criteria ({report['criteria_source']}):")
        width = max(len(c['name']) for c in report['criteria'])
        for c in report['criteria']:
            lines.append(f"  {c['name']:<{width}}  {_fmt(c['value']):>9} <= "
                         f"{c['threshold']:<8g} {c['status'].upper():<4}  {c['detail']}")
    else:
        lines.append('pass criteria: none (no scenario)')
    lines.append(f"verdict: {report['verdict'].upper()}")
    lines += [f'note: {n}' for n in report['notes']]
    return '\n'.join(lines)


def _measurement_line(m: Optional[Mapping[str, Any]]) -> str:
    """One line: latency and per-channel mean/std of odom - truth at that latency."""
    if m is None:
        return 'measurement: n/a (needs both /quad/odom and the ground truth)'

    def group(key: str, unit: str) -> str:
        chans = m[key]
        means = '/'.join(_fmt(c['mean'], '.3g') for c in chans.values())
        stds = '/'.join(_fmt(c['std'], '.3g') for c in chans.values())
        return f"{'/'.join(chans)} mean {means} std {stds} {unit}"

    return (f"measurement: latency {m['latency_ticks']} ticks ({m['latency_ms']:.3g} ms); "
            f"odom(k) - truth(k - {m['latency_ticks']}): "
            + '; '.join(group(key, unit) for key, unit, _ in _MEASUREMENT_GROUPS))


def _peaks(c: Mapping[str, Any]) -> str:
    """Peak over/undershoot of m_hat against the true mass, after first reaching it."""
    if c.get('peak_overshoot_kg') is None:
        return 'never reached the true mass' if c['converged'] is not None else 'no peaks'
    return (f"after reaching m: overshoot {_fmt(c['peak_overshoot_kg'], '.3g')} kg "
            f"({_fmt(c['peak_overshoot_pct'], '.3g')} %), undershoot "
            f"{_fmt(c['peak_undershoot_kg'], '.3g')} kg "
            f"({_fmt(c['peak_undershoot_pct'], '.3g')} %)")


def _pct(ratio: Optional[float]) -> Optional[float]:
    return None if ratio is None else 100.0 * ratio


def _conv(c: Mapping[str, Any]) -> str:
    if c['converged'] is None:
        return 'n/a (no estimate)'
    return f"{c['convergence_time_s']:.3g} s" if c['converged'] else 'not converged'


# -- comparison table --------------------------------------------------------------------
_NA, _WORSE = 'n/a', 'worse'


def _axis_row(name: str, key: str, unit: str):
    def get(r: Mapping[str, Any]):
        step = r.get('step')
        if step is None:
            return None, _NA
        return _step_value(step['axes'][name], key)
    return f'{key_label(key)} {name} ({unit})', get, 'lower'


def key_label(key: str) -> str:
    """Row name of a step metric key."""
    return {'settling_time_s': 'settling time', 'overshoot_pct': 'overshoot',
            'steady_state_error_m': 'steady-state error', 'itae_m_s2': 'ITAE'}[key]


def _step_value(axis: Mapping[str, Any], key: str):
    if key == 'settling_time_s' and axis['settled'] is False:
        return None, 'not settled'
    value = axis[key]
    return (None, _NA) if value is None else (value, None)


def _plain(getter):
    def get(r: Mapping[str, Any]):
        value = getter(r)
        return (None, _NA) if value is None else (value, None)
    return get


def _mass_from_start(r: Mapping[str, Any]):
    mass = r.get('mass_estimate')
    if mass is None or mass['from_start']['converged'] is None:
        return None, _NA
    c = mass['from_start']
    return (c['convergence_time_s'], None) if c['converged'] else (None, 'not converged')


def _mass_after_changes(r: Mapping[str, Any]):
    mass = r.get('mass_estimate')
    windows = [] if mass is None else [c for c in mass['after_changes']
                                       if c['converged'] is not None]
    if not windows:
        return None, _NA
    if any(not c['converged'] for c in windows):
        return None, 'not converged'
    return max(c['convergence_time_s'] for c in windows), None


def _mass_peak(key: str, from_start: bool):
    """Worst peak ``key`` (%) over the estimate's windows (the take-off one if `from_start`)."""
    def get(r: Mapping[str, Any]):
        mass = r.get('mass_estimate')
        if mass is None:
            return None, _NA
        windows = ([mass['from_start']] if from_start else []) + list(mass['after_changes'])
        values = [c.get(key) for c in windows if c.get(key) is not None]
        return (max(values), None) if values else (None, _NA)
    return get


def _passed(r: Mapping[str, Any]):
    applicable = [c for c in r.get('criteria', []) if c['status'] != metrics.NOT_APPLICABLE]
    if not applicable:
        return None, _NA
    return sum(c['status'] == metrics.PASS for c in applicable) / len(applicable), None


def _rows():
    """(row name, getter report -> (value or None, text if no value), better direction)."""
    rows = []
    for key, unit in (('settling_time_s', 's'), ('overshoot_pct', '%'),
                      ('steady_state_error_m', 'm'), ('itae_m_s2', 'm s^2')):
        rows += [_axis_row(axis, key, unit) for axis in metrics.AXES]
    rows += [
        ('altitude moved by a mass change, low-passed (m)',
         _plain(lambda r: r['mass_changes'].get('max_altitude_change_lowpass_m')), 'lower'),
        ('the same, as the controllers estimated it (m)',
         _plain(lambda r: r['mass_changes'].get('max_altitude_change_estimated_m')), 'lower'),
        ('max altitude deviation after mass change, low-passed (m)',
         _plain(lambda r: r['mass_changes'].get('max_altitude_deviation_lowpass_m')), 'lower'),
        ('max altitude deviation after mass change (m)',
         _plain(lambda r: r['mass_changes']['max_altitude_deviation_m']), 'lower'),
        ('mass estimate convergence from start (s)', _mass_from_start, 'lower'),
        ('mass estimate convergence after changes, worst (s)', _mass_after_changes, 'lower'),
        # The take-off window is left out of the undershoot: m_hat starts at its initial guess.
        ('mass estimate peak overshoot, worst (%)',
         _mass_peak('peak_overshoot_pct', True), 'lower'),
        ('mass estimate peak undershoot after changes, worst (%)',
         _mass_peak('peak_undershoot_pct', False), 'lower'),
        ('mass estimate final error (%)',
         _plain(lambda r: _pct((r.get('mass_estimate') or {}).get('final_relative_error'))),
         'lower'),
        ('path RMS error (m)', _plain(lambda r: (r.get('path') or {}).get('rms_error_m')),
         'lower'),
        ('final position error (m)', _plain(lambda r: r.get('final_position_error_m')), 'lower'),
        ('missed deadlines', _plain(lambda r: r.get('missed_deadlines')), 'lower'),
        ('criteria passed', _passed, 'higher'),
    ]
    return rows


def _cell(row_name: str, value: Optional[float], text: Optional[str],
          report: Mapping[str, Any]) -> str:
    if value is None:
        return text or _NA
    if row_name == 'criteria passed':
        applicable = [c for c in report['criteria'] if c['status'] != metrics.NOT_APPLICABLE]
        passed = sum(c['status'] == metrics.PASS for c in applicable)
        return f'{passed}/{len(applicable)}'
    if row_name == 'missed deadlines':
        return str(int(value))
    return format(value, '.4g')


def _best(cells: Sequence[str], values: Sequence[Optional[float]], texts, direction: str,
          labels: Sequence[str]) -> str:
    """Label of the best run; '=' for a tie at the displayed precision; '' if not comparable."""
    ranked = []  # (rank key, index); a missing value that means "failed" ranks last
    for i, (value, text) in enumerate(zip(values, texts)):
        if value is not None:
            ranked.append(((0, value if direction == 'lower' else -value), i))
        elif text != _NA:
            ranked.append(((1, 0.0), i))
    if len(ranked) < 2 or len(ranked) < len(values):
        return ''
    ranked.sort()
    best_key, best = ranked[0]
    ties = [i for key, i in ranked if key[0] == best_key[0] and cells[i] == cells[best]]
    return '=' if len(ties) > 1 else labels[best]


def comparison_rows(reports: Sequence[Mapping[str, Any]], labels: Sequence[str]) -> list[dict]:
    """Structured comparison: one dict per metric with ``metric``, ``cells``, ``values``, ``best``.

    ``values`` holds the numbers (None where a run has none) and ``cells``
    the displayed text (``n/a``, ``not settled`` and ``not converged`` where
    there is no number; the latter two rank below any number).
    """
    if len(reports) != len(labels) or len(reports) < 2:
        raise ValueError(f'need >= 2 reports and one label each, got {len(reports)} reports '
                         f'and {len(labels)} labels')
    out = []
    for name, getter, direction in _rows():
        got = [getter(r) for r in reports]
        values = [g[0] for g in got]
        texts = [g[1] for g in got]
        if all(t == _NA for t in texts):
            continue  # a metric no run has (e.g. path RMS in a hover scenario)
        cells = [_cell(name, v, t, r) for (v, t), r in zip(got, reports)]
        out.append({'metric': name, 'cells': cells, 'values': values,
                    'best': _best(cells, values, texts, direction, labels)})
    verdicts = [r.get('verdict', metrics.NOT_APPLICABLE) for r in reports]
    out.append({'metric': 'verdict', 'cells': [v.upper() if v != metrics.NOT_APPLICABLE else v
                                               for v in verdicts],
                'values': [None] * len(reports), 'best': ''})
    return out


def compare_reports(reports: Sequence[Mapping[str, Any]], labels: Sequence[str]) -> str:
    """Side-by-side table of two (or more) reports as a Markdown pipe table.

    Rows are metrics (those no run has are left out), columns the runs, and
    the last column names the better run (``=`` for a tie at the displayed
    precision, empty when the runs cannot be compared). Padded, so that it
    also reads well in a terminal.
    """
    rows = comparison_rows(reports, labels)
    header = ['metric', *labels, 'better' if len(labels) == 2 else 'best']
    body = [[r['metric'], *r['cells'], r['best']] for r in rows]
    widths = [max(len(str(line[k])) for line in [header] + body) for k in range(len(header))]
    widths = [max(w, 3) for w in widths]
    numeric = [False] + [True] * len(labels) + [False]

    def line(cells: Sequence[str]) -> str:
        parts = [str(c).rjust(w) if num else str(c).ljust(w)
                 for c, w, num in zip(cells, widths, numeric)]
        return '| ' + ' | '.join(parts) + ' |'

    rule = '|' + '|'.join((('-' * (w + 1) + ':') if num else (':' + '-' * (w + 1)))
                          for w, num in zip(widths, numeric)) + '|'
    return '\n'.join([line(header), rule] + [line(b) for b in body])


# -- figures -----------------------------------------------------------------------------
_REF_STYLE = {'color': 'black', 'linestyle': '--', 'linewidth': 1.0}
_COLORS = ('tab:blue', 'tab:red', 'tab:green', 'tab:purple')


def _figure(rows: int, title: str, height_per_row: float = 2.3):
    from matplotlib.figure import Figure  # no pyplot: no global state, no GUI backend
    fig = Figure(figsize=(8.0, 1.0 + height_per_row * rows), layout='constrained')
    axes = fig.subplots(rows, 1, sharex=True, squeeze=False)[:, 0]
    fig.suptitle(title)
    for ax in axes:
        ax.grid(True, alpha=0.3)
    axes[-1].set_xlabel('time (s)')
    return fig, axes


def _same_reference(a: np.ndarray, b: np.ndarray) -> bool:
    """True if two reference curves agree to 1 mm on all but 1 % of the samples.

    References rebuilt from tracking errors differ by a controller tick at a
    step; drawing them twice would only clutter the figure.
    """
    if a.shape != b.shape:
        return False
    close = np.all(np.isclose(a, b, rtol=0.0, atol=1e-3, equal_nan=True), axis=1)
    return bool(np.mean(close) >= 0.99)


def _references(runs: Sequence[RunData]) -> list[tuple[Optional[RunData], np.ndarray]]:
    """Reference curves to draw: one (black) if all runs share it, else one per run.

    Runs without any known reference contribute none.
    """
    refs = [(r, metrics.reference_signal(r.signals, r.signals.position.t_s)) for r in runs]
    refs = [(r, ref) for r, ref in refs if np.any(np.isfinite(ref))]
    if not refs:
        return []
    first_t = refs[0][0].signals.position.t_s
    if len(refs) == len(runs) and all(
            np.array_equal(r.signals.position.t_s, first_t) and _same_reference(ref, refs[0][1])
            for r, ref in refs):
        return [(None, refs[0][1])]
    return refs


def _ref_style(owner: Optional[RunData], runs: Sequence[RunData]) -> dict:
    """Black dashed for a shared reference, the run's colour dashed for its own."""
    if owner is None:
        return {**_REF_STYLE, 'label': 'reference'}
    color = _COLORS[[r.bag_path for r in runs].index(owner.bag_path) % len(_COLORS)]
    return {**_REF_STYLE, 'color': color, 'alpha': 0.8, 'label': f'{owner.label} reference'}


def _save(fig, path: Path) -> Path:
    fig.savefig(path, dpi=FIGURE_DPI)
    return path


def _position_figure(runs, path: Path, title: str) -> Path:
    fig, axes = _figure(3, title)
    refs = _references(runs)
    for k, ax in enumerate(axes):
        for i, run in enumerate(runs):
            ax.plot(run.signals.position.t_s, run.signals.position.values[:, k],
                    color=_COLORS[i % 4], linewidth=1.3, label=run.label)
        for owner, ref in refs:
            ax.plot((owner or runs[0]).signals.position.t_s, ref[:, k],
                    **_ref_style(owner, runs))
        ax.set_ylabel(f'{metrics.AXES[k]} (m)')
    axes[0].legend(loc='best', fontsize='small')
    return _save(fig, path)


def _attitude_figure(runs, path: Path) -> Path:
    fig, axes = _figure(3, 'Attitude (cf. paper Fig. 7b)')
    names = ('roll $\\varphi$', 'pitch $\\theta$', 'yaw $\\psi$')
    for k, ax in enumerate(axes):
        for i, run in enumerate(runs):
            color = _COLORS[i % 4]
            ax.plot(run.euler_rad.t_s, np.degrees(run.euler_rad.values[:, k]), color=color,
                    linewidth=1.3, label=run.label)
            sp = run.attitude_setpoint_rad
            if sp is not None:
                ax.plot(sp.t_s, np.degrees(sp.values[:, k]), color=color, linestyle=':',
                        linewidth=1.0, label=f'{run.label} setpoint')
        ax.set_ylabel(f'{names[k]} (deg)')
    axes[0].legend(loc='best', fontsize='small')
    return _save(fig, path)


def _mass_figure(runs, path: Path) -> Path:
    fig, axes = _figure(1, 'Mass $m$ and its estimate $\\hat{m}$ (cf. paper Fig. 6, 8a, 9a)',
                        height_per_row=3.5)
    ax = axes[0]
    truths = [r for r in runs if r.signals.true_mass is not None]
    same = all(np.array_equal(r.signals.true_mass.values, truths[0].signals.true_mass.values)
               and np.array_equal(r.signals.true_mass.t_s, truths[0].signals.true_mass.t_s)
               for r in truths)
    for j, run in enumerate(truths[:1] if same else truths):
        m = run.signals.true_mass
        ax.step(m.t_s, m.values, where='post', color='black' if same else _COLORS[j % 4],
                linewidth=1.3, label='true mass $m$' if same else f'{run.label} true mass')
    for i, run in enumerate(runs):
        est = run.signals.mass_estimate
        if est is not None:
            ax.plot(est.t_s, est.values, color=_COLORS[i % 4], linestyle='--', linewidth=1.3,
                    label=f'{run.label} $\\hat{{m}}$')
        else:
            ax.plot([], [], ' ', label=f'{run.label}: no estimate')
    ax.set_ylabel('mass (kg)')
    ax.legend(loc='best', fontsize='small')
    return _save(fig, path)


def _altitude_figure(runs, results, path: Path) -> Path:
    fig, axes = _figure(2, 'Altitude during mass changes (cf. paper Fig. 8b, 9b)')
    refs = _references(runs)
    starts = [c.t_s for res in results for c in res.mass_changes]
    t_from = max(min(starts) - 2.0, min(r.signals.run_start_s for r in runs))
    for i, (run, res) in enumerate(zip(runs, results)):
        t = run.signals.position.t_s
        sel = t >= t_from
        z = run.signals.position.values[:, 2]
        ref = metrics.reference_signal(run.signals, t)[:, 2]
        color = _COLORS[i % 4]
        axes[0].plot(t[sel], z[sel], color=color, linewidth=1.3, label=run.label)
        axes[1].plot(t[sel], (z - ref)[sel], color=color, linewidth=1.3, label=run.label)
        for c in res.mass_changes:
            for ax in axes:
                ax.axvline(c.t_s, color=color, linestyle=':', linewidth=0.8, alpha=0.7)
            if c.kind == 'flow' and c.end_s is not None:
                axes[1].axvspan(c.t_s, c.end_s, color=color, alpha=0.06)
    for owner, ref in refs:
        t = (owner or runs[0]).signals.position.t_s
        sel = t >= t_from
        axes[0].plot(t[sel], ref[sel, 2], **_ref_style(owner, runs))
    axes[1].axhline(0.0, **_REF_STYLE)
    axes[0].set_ylabel('z (m)')
    axes[1].set_ylabel('$z - z_{ref}$ (m)')
    axes[0].legend(loc='best', fontsize='small')
    axes[1].set_title('dotted lines: mass changes', fontsize='small', loc='left')
    return _save(fig, path)


def _disturbance_figure(runs, path: Path) -> Path:
    fig, axes = _figure(3, 'Position under external force disturbances (cf. paper Fig. 10)')
    refs = _references(runs)
    forced = next(r for r in runs if _has_force(r))
    force = forced.signals.true_force
    # One symmetric force scale for all axes, so an axis without force reads as zero.
    limit = 1.1 * float(np.max(np.abs(force.values)))
    for k, ax in enumerate(axes):
        twin = ax.twinx()
        twin.fill_between(force.t_s, force.values[:, k], step='post', color='gray', alpha=0.25,
                          linewidth=0, label='true force')
        twin.set_ylim(-limit, limit)
        twin.set_ylabel(f'$F_{metrics.AXES[k]}$ (N)', color='dimgray')
        twin.tick_params(axis='y', colors='dimgray')
        ax.set_zorder(twin.get_zorder() + 1)
        ax.patch.set_visible(False)
        for i, run in enumerate(runs):
            ax.plot(run.signals.position.t_s, run.signals.position.values[:, k],
                    color=_COLORS[i % 4], linewidth=1.3, label=run.label)
        for owner, ref in refs:
            ax.plot((owner or runs[0]).signals.position.t_s, ref[:, k],
                    **_ref_style(owner, runs))
        ax.set_ylabel(f'{metrics.AXES[k]} (m)')
        if k == 0:
            handles, names = ax.get_legend_handles_labels()
            extra, extra_names = twin.get_legend_handles_labels()
            ax.legend(handles + extra, names + extra_names, loc='best', fontsize='small')
    return _save(fig, path)


def _path_figure(runs, path: Path) -> Path:
    from matplotlib.figure import Figure
    fig = Figure(figsize=(7.5, 6.5), layout='constrained')
    ax = fig.add_subplot(projection='3d')
    fig.suptitle('Flight path vs reference (cf. paper Fig. 11)')
    for i, run in enumerate(runs):
        p = run.signals.position.values
        ax.plot(p[:, 0], p[:, 1], p[:, 2], color=_COLORS[i % 4], linewidth=1.3, label=run.label)
        ax.scatter(*p[0], color=_COLORS[i % 4], marker='o', s=18)
    for owner, ref in _references(runs):  # drawn last: on top of paths that track it closely
        ax.plot(ref[:, 0], ref[:, 1], ref[:, 2], **{**_ref_style(owner, runs), 'linewidth': 1.4})
    ax.set_xlabel('x (m)')
    ax.set_ylabel('y (m)')
    ax.set_zlabel('z (m)')
    ax.legend(loc='upper left', fontsize='small')
    return _save(fig, path)


def _has_force(run: RunData) -> bool:
    force = run.signals.true_force
    return force is not None and bool(np.any(np.abs(force.values) > metrics.FORCE_CHANGE_N))


def write_figures(runs: Sequence[RunData], fig_dir: str | Path,
                  results: Optional[Sequence[RunMetrics]] = None) -> list[Path]:
    """Write the paper-style PNG figures of one run, or of several runs overlaid.

    Always ``position.png`` (Fig. 7a) and ``attitude.png`` (Fig. 7b); when
    the data exist ``mass.png`` (Fig. 6/8a/9a), ``altitude_mass_changes.png``
    (Fig. 8b/9b), ``disturbance.png`` (Fig. 10) and ``path_3d.png`` (Fig. 11).

    Parameters
    ----------
    runs : sequence of RunData
    fig_dir : str or pathlib.Path
        Created if needed.
    results : sequence of RunMetrics, optional
        The runs' metrics (computed if not given; used for the mass-change marks).

    Returns
    -------
    list of pathlib.Path
        The files written.
    """
    fig_dir = Path(fig_dir)
    fig_dir.mkdir(parents=True, exist_ok=True)
    if results is None:
        results = [metrics.analyse_run(r.signals) for r in runs]
    has_path = any(isinstance(p, TrajectoryReference) for r in runs for p in r.signals.programs)
    title = ('Position x, y and altitude z (cf. paper Fig. 7a)' if not has_path
             else 'Position x, y and altitude z (cf. paper Fig. 11)')
    written = [_position_figure(runs, fig_dir / 'position.png', title),
               _attitude_figure(runs, fig_dir / 'attitude.png')]
    if any(r.signals.true_mass is not None or r.signals.mass_estimate is not None
           for r in runs):
        written.append(_mass_figure(runs, fig_dir / 'mass.png'))
    if any(res.mass_changes for res in results):
        written.append(_altitude_figure(runs, results, fig_dir / 'altitude_mass_changes.png'))
    if any(_has_force(r) for r in runs):
        written.append(_disturbance_figure(runs, fig_dir / 'disturbance.png'))
    if has_path:
        written.append(_path_figure(runs, fig_dir / 'path_3d.png'))
    return written


# -- command line ------------------------------------------------------------------------
def _unique_labels(runs: Sequence[RunData]) -> list[str]:
    labels = [r.label for r in runs]
    if len(set(labels)) == len(labels):
        return labels
    labels = [f'{r.label} ({_default_label(r.bag_path)})' if r.label != _default_label(
        r.bag_path) else r.label for r in runs]
    if len(set(labels)) == len(labels):
        return labels
    return [f'{label} #{i + 1}' for i, label in enumerate(labels)]


def _file_label(label: str) -> str:
    return re.sub(r'[^A-Za-z0-9_.-]+', '_', label).strip('_') or 'run'


def _bag_dir(bag: Path) -> Path:
    """The bag a BAG argument names: a file inside a rosbag2 directory is that directory."""
    bag = bag.resolve()
    if bag.is_file() and (bag.parent / 'metadata.yaml').is_file():
        return bag.parent
    return bag


def _default_out(bags: Sequence[Path]) -> Path:
    """``<bag>_report`` beside one bag; ``bag_report_comparison`` where several bags are.

    A directory of its own: ``run_scenario`` writes ``report.json`` (with the
    node summaries a bag does not hold) and ``comparison/`` beside its bags.
    """
    dirs = [_bag_dir(b) for b in bags]
    if len(dirs) == 1:
        name = dirs[0].name if dirs[0].is_dir() else dirs[0].stem
        return dirs[0].parent / f'{name}_report'
    return Path(os.path.commonpath([d.parent for d in dirs])) / 'bag_report_comparison'


class ReportExists(Exception):
    """A report file is in the way and ``--force`` was not given."""


def _refuse_overwrite(paths: Sequence[Path], force: bool) -> None:
    """Raise :class:`ReportExists` for the first of ``paths`` that exists, unless ``force``."""
    for path in paths:
        if not force and path.exists():
            raise ReportExists(f'{path} exists; pass --force to overwrite it (or --out DIR)')


def build_parser() -> argparse.ArgumentParser:
    """Argument parser of ``bag_report``."""
    parser = argparse.ArgumentParser(
        prog=PROG, description='Metrics and figures of one run from its bag; a side-by-side '
        'comparison of two runs (e.g. fo_ib vs pid).')
    parser.add_argument('bags', nargs='+', metavar='BAG',
                        help='bag directory or .mcap file (one or two)')
    parser.add_argument('--out', type=Path, metavar='DIR',
                        help="output directory (default: <bag>_report beside the bag, e.g. "
                        "runs/cm/bag -> runs/cm/bag_report; for two bags "
                        "bag_report_comparison where both are)")
    parser.add_argument('--force', action='store_true',
                        help='overwrite an existing report.json (report_<label>.json, '
                        'comparison.json) in DIR')
    parser.add_argument('--scenario', metavar='NAME',
                        help="scenario name or YAML path for the pass criteria (default: the "
                        "bag's custom_data 'scenario')")
    parser.add_argument('--no-figures', action='store_true', help='skip the PNG figures')
    parser.add_argument('--check', action='store_true',
                        help='exit 1 if a pass criterion failed')
    return parser


def _run(args: argparse.Namespace) -> int:
    bags = [Path(b) for b in args.bags]
    out = args.out if args.out is not None else _default_out(bags)
    # Refused before the (slow) analysis where the names are known already.
    _refuse_overwrite([out / ('report.json' if len(bags) == 1 else 'comparison.json')],
                      args.force)
    runs = [load_run(b) for b in bags]
    labels = _unique_labels(runs)
    names = [f'report_{_file_label(label)}.json' for label in labels]
    if len(runs) > 1:
        _refuse_overwrite([out / name for name in names], args.force)
    analysed = [analyse(run, args.scenario) for run in runs]
    out.mkdir(parents=True, exist_ok=True)
    figures = [] if args.no_figures else write_figures(runs, out / 'figures',
                                                      [a[0] for a in analysed])
    rel = [str(p.relative_to(out)) for p in figures]
    reports = []
    for run, label, (result, name, source, notes) in zip(runs, labels, analysed):
        run = replace(run, label=label)
        reports.append(build_report(run, result, name, source, rel, notes))
    if len(runs) == 1:
        _write_json(out / 'report.json', reports[0])
        print(format_summary(reports[0]))
        print(f'{PROG}: wrote {out / "report.json"}' + (f' and {len(figures)} figures in '
                                                          f'{out / "figures"}' if figures else ''))
    else:
        for report, name in zip(reports, names):
            _write_json(out / name, report)
        table = compare_reports(reports, labels)
        _write_json(out / 'comparison.json', _jsonable({
            'format': REPORT_FORMAT, 'labels': labels, 'bags': [str(b) for b in bags],
            'reports': names, 'rows': comparison_rows(reports, labels), 'table': table,
            'figures': rel}))
        for report in reports:
            print(format_summary(report))
            print()
        print(table)
        print(f'\n{PROG}: wrote {", ".join(str(out / n) for n in names)}, '
              f'{out / "comparison.json"}'
              + (f' and {len(figures)} figures in {out / "figures"}' if figures else ''))
    failed = any(r['verdict'] == metrics.FAIL for r in reports)
    return 1 if args.check and failed else 0


def main(argv: Optional[Sequence[str]] = None) -> int:
    """Entry point of ``bag_report``; returns the exit status."""
    parser = build_parser()
    args = parser.parse_args(argv)
    if len(args.bags) > 2:
        parser.error(f'at most two bags can be compared, got {len(args.bags)}')
    try:
        return _run(args)
    except ReportExists as err:
        print(f'{PROG}: {err}', file=sys.stderr)
        return 2
    except REPORT_ERRORS as err:
        print(f'{PROG}: error: {err}', file=sys.stderr)
    return 1


if __name__ == '__main__':
    sys.exit(main())
