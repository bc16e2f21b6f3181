"""The offline engine, compiled: a batch of vehicles, or one. Pure.

:class:`BatchRun` flies the closed loops of several
:class:`~quad_sim.engine.OfflineRun` objects in one numba loop; one
``OfflineRun.run()`` is a batch of one. The objects are built as the nodes
build theirs (a vehicle's configuration, gains and scenario come from the
same files and ``build_*`` functions), and each vehicle's arrays are copies
of its objects' own (the plant's record and queued events, each stage's
record), stepped by the very kernels the objects step, on the nodes'
schedule (docs/design.md section 4):

1. the simulator applies the events due at t_k; odometry_k (the measurement:
   the truth, or the state estimate of the conditions' sensor model; the
   rows record the truth);
2. every ``estimator_every`` ticks the estimator computes m-hat_k from the
   position controller's altitude terms of its previous tick, and the
   attitude stage's failsafe thrust becomes m-hat_k g;
3. every ``position_every`` ticks the position controller computes its
   setpoints from odometry_k and m-hat_k; the attitude controller decodes
   them as its node decodes the message;
4. the attitude controller computes the wrench;
5. the simulator holds it and integrates to t_k+1.

The vehicles of a batch are independent: a mixed batch flies each as alone
(``test_batch_engine.py``), and the lockstep ROS run flies the same floats
(``test/test_determinism.py``).
"""

from __future__ import annotations

import math
from typing import NamedTuple, Sequence

import numba
import numpy as np

from fo_attitude_controller.kernel import stacked as stacked_attitudes
from fo_attitude_controller.stage import attitude_step, set_hover_thrust
from ib_position_controller import kernel as position_kernel
from mass_estimator import kernel as estimator_kernel
from quad_common import rotations
from quad_common.kernel_math import euler_to_quaternion, quaternion_to_euler

from quad_sim.plant import kernel as plant_kernel
from quad_sim.plant.dynamics import BODY_RATES, POSITION, QUATERNION, VELOCITY
from quad_sim.engine.offline import OfflineRun, Trajectory
from quad_sim.plant.model import batch_records

#: Columns of a recorded row (:attr:`BatchTrajectory.rows`): the plant state's
#: first 13 values in their layout (:mod:`quad_sim.plant.dynamics`), then the rest.
ROW_POSITION, ROW_VELOCITY, ROW_QUATERNION, ROW_BODY_RATES = (POSITION, VELOCITY, QUATERNION,
                                                              BODY_RATES)
ROW_MASS = 13
ROW_MASS_ESTIMATE = 14
ROW_WRENCH = slice(15, 19)
ROW_REFERENCE = slice(19, 22)
ROW_DISTURBANCE_ESTIMATE = slice(22, 25)
ROW_ATTITUDE_SETPOINT = slice(25, 28)
ROW_THRUST_SETPOINT = 28
ROW_WIDTH = 29
# The first columns, as numba takes them (a slice object is not a compile-time constant).
_WRENCH, _REFERENCE, _DISTURBANCE_ESTIMATE, _ATTITUDE_SETPOINT = (
    ROW_WRENCH.start, ROW_REFERENCE.start, ROW_DISTURBANCE_ESTIMATE.start,
    ROW_ATTITUDE_SETPOINT.start)
_POSITION, _VELOCITY, _QUATERNION, _BODY_RATES = (ROW_POSITION.start, ROW_VELOCITY.start,
                                                  ROW_QUATERNION.start, ROW_BODY_RATES.start)


class BatchTrajectory(NamedTuple):
    """What a batch recorded.

    Attributes
    ----------
    time_s : (T,) s
        t_k of each recorded tick (every vehicle flies the same schedule).
    rows : (N, T, ROW_WIDTH) float64
        Per vehicle and tick: position m, velocity m/s (world), quaternion
        xyzw, body rates rad/s, true mass kg, newest m-hat kg (NaN before the
        first and for ``pid``), wrench held over the tick (U1 N, U2..U4 N m),
        newest position reference m, newest D-hat N, newest attitude setpoint rad
        and thrust setpoint N as the attitude controller decoded them (NaN
        before the first): the columns of :class:`quad_sim.engine.Trajectory`,
        see the ``ROW_*`` constants.
    """

    time_s: np.ndarray
    rows: np.ndarray

    @property
    def position_m(self) -> np.ndarray:
        """(N, T, 3) m, world."""
        return self.rows[:, :, ROW_POSITION]

    @property
    def reference_m(self) -> np.ndarray:
        """(N, T, 3) m, world: the newest position reference."""
        return self.rows[:, :, ROW_REFERENCE]

    @property
    def mass_kg(self) -> np.ndarray:
        """(N, T) kg: the true mass."""
        return self.rows[:, :, ROW_MASS]

    @property
    def mass_estimate_kg(self) -> np.ndarray:
        """(N, T) kg: the newest m-hat (NaN before the first, and for ``pid``)."""
        return self.rows[:, :, ROW_MASS_ESTIMATE]

    @property
    def wrench(self) -> np.ndarray:
        """(N, T, 4): the command held over each tick (U1 N, U2..U4 N m)."""
        return self.rows[:, :, ROW_WRENCH]

    @property
    def yaw_rad(self) -> np.ndarray:
        """(N, T) rad in (-pi, pi]: the true heading, ZYX yaw of the attitude quaternion."""
        x, y, z, w = np.moveaxis(self.rows[:, :, ROW_QUATERNION], -1, 0)
        return np.arctan2(2.0 * (w * z + x * y), 1.0 - 2.0 * (y * y + z * z))

    @property
    def attitude_setpoint_rad(self) -> np.ndarray:
        """(N, T, 3) rad: the newest roll, pitch, yaw setpoint (NaN before the first)."""
        return self.rows[:, :, ROW_ATTITUDE_SETPOINT]

    def trajectory(self, i: int) -> Trajectory:
        """Vehicle ``i``'s rows as the :class:`~quad_sim.engine.Trajectory` OfflineRun returns.

        The same arrays, value for value, so everything that takes an
        offline trajectory (metrics, figures) takes this one.
        """
        rows = self.rows[i]
        quaternion = rows[:, ROW_QUATERNION]
        euler = np.array([rotations.quaternion_to_euler(*q) for q in quaternion.tolist()])
        return Trajectory(self.time_s, rows[:, ROW_POSITION], rows[:, ROW_VELOCITY], quaternion,
                          euler.reshape(-1, 3), rows[:, ROW_BODY_RATES], rows[:, ROW_MASS],
                          rows[:, ROW_MASS_ESTIMATE], rows[:, ROW_WRENCH],
                          rows[:, ROW_REFERENCE], rows[:, ROW_DISTURBANCE_ESTIMATE],
                          rows[:, ROW_ATTITUDE_SETPOINT], rows[:, ROW_THRUST_SETPOINT])


class BatchRun:
    """Several offline runs on one schedule, flown together in compiled code.

    Parameters
    ----------
    runs : sequence of OfflineRun
        Freshly built, not yet run; all on the same schedule and duration.
        Their objects are packed at construction and left untouched.

    Raises
    ------
    ValueError
        The runs do not share one schedule and duration.
    """

    def __init__(self, runs: Sequence[OfflineRun]):
        if not runs:
            raise ValueError('BatchRun needs at least one OfflineRun')
        first = runs[0]
        for run in runs[1:]:
            if run.schedule != first.schedule or run.duration_s != first.duration_s:
                raise ValueError('every run of a batch needs the same schedule and duration '
                                 f'({first.duration_s} s, {first.schedule}); got '
                                 f'{run.duration_s} s, {run.schedule}')
        self.schedule = first.schedule
        self.last_tick = int(round(first.duration_s / first.schedule.tick_period_s))
        self._arrays = _stack([_pack(run) for run in runs])
        # Each vehicle's own g: the failsafe thrust m-hat g of its attitude stage.
        self._gravity_m_s2 = np.array([run.vehicle.gravity_m_s2 for run in runs])

    @property
    def vehicles(self) -> int:
        return self._arrays[0].shape[0]

    def run(self, record: bool = True) -> BatchTrajectory:
        """Fly every vehicle for the whole duration.

        ``record=False`` keeps only the last tick's row (the Monte Carlo
        case: less memory, same flight).
        """
        schedule = self.schedule
        ticks = self.last_tick + 1
        rows = np.empty((self.vehicles, ticks if record else 1, ROW_WIDTH))
        arrays = [a.copy() for a in self._arrays]     # a BatchRun can be run again
        _fly(*arrays, rows, self.last_tick, schedule.tick_ns,
             schedule.position_every_ticks, schedule.estimator_every_ticks,
             self._gravity_m_s2, record)
        # The integer stamp in ns, times 1e-9 (as a node reads its stamp).
        stamps_ns = np.arange(ticks, dtype=np.int64) * schedule.tick_ns if record else \
            np.array([self.last_tick * schedule.tick_ns], dtype=np.int64)
        times = stamps_ns * 1e-9
        return BatchTrajectory(times, rows)


def _pack(run: OfflineRun) -> tuple:
    """One vehicle's arrays, in the order of :func:`_fly`'s arguments."""
    events = run.core.pending_events()
    plant = run.core.plant
    attitude = run.stages.attitude.record
    position = run.stages.position.arrays
    if run.stages.estimator is None:
        estimator = (estimator_kernel.new_records(1), False)
    else:
        estimator = (run.stages.estimator.record, True)
    return plant, events, attitude, position, estimator


def _stack(packs) -> list:
    """The batch's arrays: each vehicle's of :func:`_pack` stacked along a first axis.

    Padding never changes a flight: events and setpoints are padded with
    stamps never due, and the kernels index their rows by the offsets the
    rows themselves hold.
    """
    plants, events, attitudes, positions, estimators = zip(*packs)
    arrays = [batch_records(plants), _padded_events(events)]
    arrays += [stacked_attitudes(attitudes)]
    arrays += list(position_kernel.stack_arrays(positions))
    records = estimator_kernel.new_records(len(estimators))
    for i, (record, _) in enumerate(estimators):
        records[i] = record[0]
    arrays += [records, np.array([has for _, has in estimators])]
    return arrays


def _padded_events(events) -> np.ndarray:
    """(N, most events) plant_kernel.EVENT, each vehicle's padded with events never due."""
    out = plant_kernel.new_records(plant_kernel.EVENT,
                                   (len(events), max([len(e) for e in events] + [1])))
    out['stamp_ns'] = np.iinfo(np.int64).max
    for i, e in enumerate(events):
        out[i, :len(e)] = e
    return out


@numba.njit(cache=True)
def _decoded_attitude_setpoint(roll_rad, pitch_rad, yaw_rad):
    """``engine.decoded_attitude_setpoint``: the attitude node's decoding of the setpoint, rad.

    Euler -> quaternion -> unit quaternion -> Euler; the unit-norm check
    cannot fail for a quaternion built from finite angles.
    """
    x, y, z, w = euler_to_quaternion(roll_rad, pitch_rad, yaw_rad)
    norm = math.sqrt(x * x + y * y + z * z + w * w)
    return quaternion_to_euler(x / norm, y / norm, z / norm, w / norm)


@numba.njit(cache=True)
def _record(row, plants, i, mass_estimate, wrench, reference, d_hat, setpoint):
    s = plants[i].state
    for c in range(3):
        row[_POSITION + c] = s.position[c]
        row[_VELOCITY + c] = s.velocity[c]
        row[_BODY_RATES + c] = s.body_rates[c]
    for c in range(4):
        row[_QUATERNION + c] = s.quaternion[c]
    row[ROW_MASS] = s.mass_kg
    row[ROW_MASS_ESTIMATE] = mass_estimate
    for c in range(4):
        row[_WRENCH + c] = wrench[c]
    for c in range(3):
        row[_REFERENCE + c] = reference[c]
        row[_DISTURBANCE_ESTIMATE + c] = d_hat[c]
        row[_ATTITUDE_SETPOINT + c] = setpoint[c]
    row[ROW_THRUST_SETPOINT] = setpoint[3]


@numba.njit(cache=True)
def _failed(rows, i, tick, record):
    """A kernel refused vehicle ``i``'s tick: NaN rows for it from this tick on."""
    if record:
        rows[i, tick:] = np.nan
    else:
        rows[i, 0] = np.nan


@numba.njit(cache=True)
def _fly(plants, events, attitudes, position, knots, setpoints, points, estimators,
         has_estimator, rows, last_tick, tick_ns, position_every, estimator_every,
         gravity_m_s2, record):
    """Every vehicle's whole flight, on the nodes' schedule (see the module doc).

    The vehicles are independent, so each flies all its ticks before the next
    (its rows stay in cache). A vehicle whose plant or a stage refuses a step
    records NaN rows from that tick on.
    """
    odom = np.empty(13)
    wrench = np.empty(4)
    reference = np.empty(3)
    d_hat = np.empty(3)
    setpoint = np.empty(4)          # the decoded roll, pitch, yaw (rad) and U1 (N)
    for i in range(plants.shape[0]):
        vehicle_events, cursor = events[i], 0
        out = position[i].out
        wrench[:] = 0.0
        reference[:] = np.nan
        d_hat[:] = 0.0
        setpoint[:] = np.nan
        has_mass, mass_estimate = False, np.nan
        has_sp, sp_stamp, sp_roll, sp_pitch, sp_yaw = False, 0, 0.0, 0.0, 0.0
        thrust_sp = 0.0
        has_terms, terms_stamp, z8, bracket = False, 0, 0.0, 0.0
        for tick in range(last_tick + 1):
            stamp_ns = tick * tick_ns
            cursor = plant_kernel.apply_due_events(plants, i, vehicle_events, cursor, stamp_ns)
            if plant_kernel.measure(plants, i, tick, odom) != plant_kernel.STATUS_OK:
                _failed(rows, i, tick, record)      # the plant diverged
                break
            if tick == last_tick:
                _record(rows[i, tick if record else 0], plants, i, mass_estimate, wrench,
                        reference, d_hat, setpoint)
                break
            if has_estimator[i] and tick % estimator_every == 0:
                if estimator_kernel.estimator_step(estimators, i, stamp_ns, odom, has_terms,
                                                   terms_stamp, z8, bracket) != 0:
                    _failed(rows, i, tick, record)
                    break
                mass_estimate = estimators[i].state.estimate.mass_kg
                has_mass = True
                set_hover_thrust(attitudes[i], mass_estimate * gravity_m_s2[i])
            if tick % position_every == 0:
                status = position_kernel.position_step(
                    position, i, knots, setpoints, points, stamp_ns, odom[0], odom[1], odom[2],
                    odom[3], odom[4], odom[5], odom[6], odom[7], odom[8], odom[9], has_mass,
                    mass_estimate)
                if status != position_kernel.STATUS_OK:
                    _failed(rows, i, tick, record)
                    break
                has_sp, sp_stamp = True, stamp_ns
                sp_roll, sp_pitch, sp_yaw = _decoded_attitude_setpoint(
                    out.roll_rad, out.pitch_rad, out.yaw_rad)
                thrust_sp = out.thrust_n
                setpoint[0], setpoint[1], setpoint[2], setpoint[3] = (sp_roll, sp_pitch, sp_yaw,
                                                                      thrust_sp)
                if out.has_terms:
                    has_terms, terms_stamp = True, stamp_ns
                    z8 = out.z8_m_s
                    bracket = out.bracket_z_m_s2
                reference[0] = odom[0] + out.error_x_m
                reference[1] = odom[1] + out.error_y_m
                reference[2] = odom[2] + out.error_z_m
                d_hat[0], d_hat[1], d_hat[2] = out.d_hat_x_n, out.d_hat_y_n, out.d_hat_z_n
            status, _, u1, u2, u3, u4 = attitude_step(
                attitudes, i, stamp_ns, odom[3], odom[4], odom[5], odom[6], odom[10], odom[11],
                odom[12], has_sp, sp_stamp, sp_roll, sp_pitch, sp_yaw, has_sp, sp_stamp,
                thrust_sp)
            if status != 0:
                _failed(rows, i, tick, record)
                break
            wrench[0], wrench[1], wrench[2], wrench[3] = u1, u2, u3, u4
            if has_estimator[i] and estimator_kernel.estimator_add_wrench(
                    estimators, i, stamp_ns, wrench[0], True, odom[3], odom[4], odom[5],
                    odom[6]) != 0:
                _failed(rows, i, tick, record)
                break
            if record:
                _record(rows[i, tick], plants, i, mass_estimate, wrench, reference, d_hat,
                        setpoint)
            if plant_kernel.end_tick(plants, i, wrench[0], wrench[1], wrench[2],
                                     wrench[3]) < 0:
                _failed(rows, i, tick + 1, record)      # diverged or a NaN wrench
                break
