"""The plant's compiled kernel: compiled equals plain Python, statuses instead of exceptions.

The physics are asserted through :class:`~quad_sim.plant.model.Plant` in
``test_plant.py``, ``test_dynamics.py`` and ``test_payload.py``; here: the
same flight with ``NUMBA_DISABLE_JIT=1``, what the kernels return on bad
values, the batch's event path and a timing printout.
"""

import math
import time
from dataclasses import replace

import numpy as np
import pytest

from quad_common.config import load_schedule, load_vehicle
from quad_common.jit_testing import call_both_ways, largest_difference
from quad_sim.plant import kernel as pk
from quad_sim.engine.batch import BatchRun
from quad_sim.engine.offline import OfflineRun
from quad_sim.plant.payload import FlowProfile
from quad_sim.plant.model import Plant, PlantDivergedError
from quad_sim.scenario import load_scenario
from quad_sim.plant.simulator import DisturbanceForce, PayloadDrop, PayloadFlow, SimulatorCore

VEHICLE = load_vehicle()
SCHEDULE = load_schedule()


def flown_sequence(tau_s: float, ticks: int) -> list:
    """Per tick the 17 state values, mass and saturation of a plant flown through
    everything it models: rest, lift-off under torques, a flow, a drop, a force,
    rotor saturation, free fall, touch-down inside a substep, rest, lift-off again."""
    vehicle = replace(VEHICLE, motor_time_constant_s=tau_s).validate()
    plant = Plant(vehicle, physics_dt_s=SCHEDULE.physics_dt_s, payload_kg=12.0,
                  substeps=SCHEDULE.physics_substeps)
    weight = plant.mass_kg * vehicle.gravity_m_s2
    plant.set_flow(FlowProfile(0.05, [(0.0, 0.5), (0.1, 3.0), (0.3, 1.0)]))
    rows = []
    for k in range(ticks):
        if k == 60:
            plant.drop_payload(2.5)
        if k == 80:
            plant.set_disturbance_force([3.0, -2.0, 5.0])
        if k < 20:
            wrench = (0.5 * weight, 0.0, 0.0, 0.0)
        elif k < 120:
            wrench = (1.4 * weight, 0.2, -0.15, 0.3)
        elif k < 130:
            wrench = (4.0 * weight, 0.0, 0.0, 0.0)           # beyond the top speed
        elif k < 300:
            wrench = (0.0, 0.0, 0.0, 0.0)                    # falls and lands
        else:
            wrench = (1.3 * weight, 0.0, 0.0, 0.1)
        saturated = plant.end_tick(wrench)
        rows.append(list(plant.state_values) + [plant.mass_kg, float(saturated)])
    return rows


@pytest.mark.parametrize('tau_s', [0.0, 0.02])
def test_compiled_and_plain_python_fly_the_same(tau_s):
    ticks = 400
    compiled, plain = call_both_ways('test_plant_kernel:flown_sequence', tau_s, ticks)
    difference = largest_difference(compiled, plain)
    print(f'\n[plant_kernel] tau {tau_s} s, {ticks} ticks: largest difference compiled vs '
          f'NUMBA_DISABLE_JIT=1: {difference!r}')
    assert difference <= 1e-12
    rows = np.array(compiled)
    assert rows[:, 2].max() > 0.1 and rows[-1, 2] > 0.0          # flew, landed, flew again
    assert np.any(rows[120:300, 2] == 0.0)                        # touched down
    assert rows[-1, 17] < rows[0, 17] - 2.5                       # dropped and sprayed
    assert set(rows[:, 18]) == {0.0, 1.0}                         # saturated at times


def test_a_nan_wrench_is_a_status_and_changes_nothing():
    plant = Plant(VEHICLE, position_m=(0.0, 0.0, 1.0), substeps=2)
    before = plant.record.copy()
    assert pk.end_tick(plant.record, 0, math.nan, 0.0, 0.0, 0.0) == pk.STATUS_BAD_COMMAND
    assert pk.hold_command(plant.record, 0, 1.0, math.inf, 0.0, 0.0) == pk.STATUS_BAD_COMMAND
    assert plant.record.tobytes() == before.tobytes()


def test_a_non_finite_state_is_reported_not_raised_by_the_kernel():
    plant = Plant(VEHICLE, position_m=(0.0, 0.0, 1.0), substeps=2)
    plant.set_command([plant.mass_kg * VEHICLE.gravity_m_s2, 0.0, 0.0, 0.0])
    plant.advance(0.01)
    plant.record['state']['body_rates'][0, 1] = math.nan
    assert pk.advance(plant.record, 0, 1) == pk.STATUS_DIVERGED
    with pytest.raises(PlantDivergedError, match='not finite'):
        plant.advance(0.01)
    odometry = np.zeros(13)
    plant.record['state']['quaternion'][0, 0] = math.nan
    assert pk.odometry(plant.record, 0, odometry) == pk.STATUS_BAD_QUATERNION


def test_a_diverged_vehicle_records_nan_and_leaves_the_batch_alone():
    lagged = replace(VEHICLE, motor_time_constant_s=0.02).validate()
    scenario = load_scenario('constant_mass', lagged)
    good, bad = (OfflineRun(scenario, 'fo_ib', duration_s=0.5, vehicle=lagged)
                 for _ in range(2))
    # A lagged rotor's speed is state the odometry does not show: the first end_tick
    # integrates it into every value.
    bad.core.plant.record['state']['rotor_speeds'][0, 2] = math.nan
    rows = BatchRun([good, bad]).run().rows
    assert np.all(np.isfinite(rows[1, 0])) and np.all(np.isnan(rows[1, 1:]))
    assert np.all(np.isfinite(rows[0, :, :13]))
    np.testing.assert_array_equal(rows[0], BatchRun([good]).run().rows[0])


def test_refused_and_replaced_events_apply_alike_in_the_core_and_the_batch():
    # The core applies each event as it pops from its queue; the batch applies the
    # packed queue in compiled code: the same kernel, so the same flight.
    scenario = load_scenario('constant_mass', VEHICLE)
    run = OfflineRun(scenario, 'fo_ib', duration_s=1.2, vehicle=VEHICLE)
    program = [
        (10_000_000, PayloadDrop(30.0)),                         # more than the payload
        (10_000_000, PayloadDrop(-1.0)),                         # negative
        (20_000_000, PayloadDrop(1.5)),
        (30_000_000, DisturbanceForce((math.nan, 0.0, 0.0))),    # not finite
        (30_000_000, DisturbanceForce((3.0, -2.0, 4.0))),
        (40_000_000, PayloadFlow(40_000_000, ((0.0, -1.0),))),   # negative rate
        (50_000_000, PayloadFlow(50_000_000, ((0.05, 0.0), (0.2, 8.0), (0.4, 2.0)))),
        (300_000_000, PayloadDrop(0.5)),                         # a drop during the flow
        (400_000_000, PayloadFlow(400_000_000, ((0.0, 40.0),))),  # runs the tank empty
        (900_000_000, PayloadDrop(0.0)),                         # from an empty tank
        (900_000_000, PayloadDrop(0.1)),                         # more than nothing
    ]
    queued = len(run.core.pending_events())
    for stamp_ns, event in program:
        run.core.schedule_event(stamp_ns, event)
    assert len(run.core.pending_events()) == queued + len(program) - 1   # one bad profile
    batch = BatchRun([run]).run()
    reference = run.run()
    np.testing.assert_array_equal(batch.rows[0, :, :14],
                                  np.column_stack([reference.position_m, reference.velocity_m_s,
                                                   reference.quaternion_xyzw,
                                                   reference.body_rates_rad_s,
                                                   reference.mass_kg]))
    assert reference.mass_kg[-1] == VEHICLE.airframe_mass_kg


def test_core_tick_cost_and_start_up():
    """Prints the simulator core's tick as the node calls it; not asserted."""
    start = time.perf_counter()
    core = SimulatorCore(VEHICLE, SCHEDULE, initial_position_m=(0.0, 0.0, 1.0))
    built_ms = (time.perf_counter() - start) * 1e3
    command = (core.plant.mass_kg * VEHICLE.gravity_m_s2, 0.0, 0.0, 0.0)

    def tick():
        core.begin_tick()
        state = core.plant.state
        core.end_tick(command).saturated
        return state

    for _ in range(100):
        tick()
    n = 5000
    start = time.perf_counter()
    for _ in range(n):
        tick()
    tick_us = (time.perf_counter() - start) / n * 1e6
    assert not core.plant.on_ground
    print(f'\n[plant_kernel] SimulatorCore: built in {built_ms:.1f} ms, {tick_us:.1f} us per '
          f'tick (begin_tick, state, end_tick with report; {SCHEDULE.physics_substeps} '
          'substeps)')
