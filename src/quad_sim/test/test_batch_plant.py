"""The compiled plant flies the very floats of SimulatorCore (``==`` every tick).

Each test steps a real :class:`~quad_sim.simulator.SimulatorCore` (inside an
:class:`~quad_sim.engine.OfflineRun` or driven directly) and the kernel of
:mod:`quad_sim.batch.plant_kernel` packed from it side by side, with the
wrench the Python loop passes to ``core.end_tick``, and compares the
odometry, the 17-value state, the held command, the true mass and the refused
events, with ideal motors and with rotor lag.
"""

import math
import time
from dataclasses import replace

import numpy as np
import pytest
from numba import njit

from quad_common.config import load_schedule, load_vehicle
from quad_sim.batch import plant_kernel as pk
from quad_sim.dynamics import ROTOR_SPEEDS
from quad_sim.engine import OfflineRun, odometry_of
from quad_sim.plant import Plant
from quad_sim.scenario import DropEvent, FlowEvent, ForceEvent, load_scenario
from quad_sim.simulator import DisturbanceForce, PayloadDrop, PayloadFlow, SimulatorCore


@pytest.fixture(scope='module')
def vehicle():
    return load_vehicle()


@pytest.fixture(scope='module')
def schedule():
    return load_schedule()


#: Motor time constants flown: ideal motors and two rotor lags, s.
MOTOR_TIME_CONSTANTS_S = (0.0, 0.02, 0.05)


def with_motors(vehicle, tau_s):
    """The vehicle with first-order rotor lag tau_s s (0: ideal motors)."""
    return replace(vehicle, motor_time_constant_s=tau_s).validate()


class Twin:
    """A core and its packed kernel, compared after every begin_tick and end_tick."""

    def __init__(self, core):
        self.core = core
        # The core's own methods, also once fly_offline has put the twin's in their place.
        self._core_begin_tick, self._core_end_tick = core.begin_tick, core.end_tick
        self.params, self.state, self.istate = pk.pack_plant(core)
        self.events = pk.pack_events(core)
        self.out13 = np.zeros(13)
        self.rejected = 0
        self.ticks = 0

    def begin_tick(self):
        core = self.core
        result = self._core_begin_tick()
        applied = pk.begin_tick(self.params, self.state, self.istate, *self.events,
                                core.time_ns)
        self.rejected += len(result.rejected)
        assert applied == len(result.applied), f'tick {core.tick}'
        assert self.istate[pk.I_REJECTED] == self.rejected, f'tick {core.tick}'
        pk.odometry(self.state, self.out13)
        assert tuple(self.out13) == sum(odometry_of(core), ()), f'tick {core.tick}'
        self.check()
        return result

    def end_tick(self, wrench):
        self._core_end_tick(wrench, report=False)
        pk.end_tick(self.params, self.state, self.istate, *wrench)
        self.ticks += 1
        self.check()

    def check(self):
        plant = self.core.plant
        tick = self.core.tick
        assert tuple(self.state[pk.PLANT_STATE]) == plant.state_values, f'tick {tick}'
        assert tuple(self.state[pk.S_COMMAND:pk.S_COMMAND + 4]) == \
            tuple(plant.rotor_speed_command_rad_s), f'tick {tick}'
        assert pk.true_mass(self.params, self.state, self.istate) == plant.mass_kg, \
            f'tick {tick}'
        assert bool(self.istate[pk.I_ON_GROUND]) == plant.on_ground, f'tick {tick}'
        assert self.istate[pk.I_STEPS] == plant.step_count


def fly_offline(run):
    """Run ``run`` (OfflineRun) with the kernel stepped inside its own loop."""
    twin = Twin(run.core)
    run.core.begin_tick = twin.begin_tick
    run.core.end_tick = lambda wrench, report=True: twin.end_tick(wrench)
    run.run()
    return twin


def compressed(scenario, start_s, factor):
    """The scenario with its payload and force events from ``start_s`` on, ``factor`` times
    as close together (a flow profile's times too, its rates 1/factor: the same kg)."""
    program = scenario.program
    events = program.drops + program.flows + program.forces
    first = min(e.t_s for e in events)

    def at(t_s):
        return start_s + (t_s - first) * factor

    drops = tuple(DropEvent(at(e.t_s), e.mass_kg) for e in program.drops)
    flows = tuple(FlowEvent(at(e.t_s), tuple((tau * factor, rate / factor)
                                             for tau, rate in e.points_kg_s))
                  for e in program.flows)
    forces = tuple(ForceEvent(at(e.t_s), e.force_n) for e in program.forces)
    last = max([at(e.t_s) for e in events]
               + [at(e.t_s) + e.points_kg_s[-1][0] * factor for e in program.flows])
    shifted = replace(scenario, program=replace(program, drops=drops, flows=flows,
                                                  forces=forces))
    # load_scenario sets the initial mass beside the fields; replace() does not copy it.
    object.__setattr__(shifted, '_initial_mass_kg', scenario.initial_mass_kg)
    return shifted, last


@pytest.mark.parametrize('tau_s', MOTOR_TIME_CONSTANTS_S)
def test_constant_mass_takes_off_like_the_engine(vehicle, tau_s):
    vehicle = with_motors(vehicle, tau_s)
    run = OfflineRun(load_scenario('constant_mass', vehicle), 'fo_ib', duration_s=3.0,
                     vehicle=vehicle)
    assert run.core.plant.on_ground
    twin = fly_offline(run)
    assert twin.ticks == 1500
    assert not run.core.plant.on_ground and run.core.plant.state_values[2] > 0.3


@pytest.mark.parametrize('tau_s', MOTOR_TIME_CONSTANTS_S)
def test_airdrops_like_the_engine(vehicle, tau_s):
    vehicle = with_motors(vehicle, tau_s)
    scenario, last_s = compressed(load_scenario('airdrop', vehicle), 1.5, 0.05)
    run = OfflineRun(scenario, 'fo_ib', duration_s=last_s + 0.5, vehicle=vehicle)
    twin = fly_offline(run)
    drops = len(scenario.program.drops)
    assert drops == 6 and twin.istate[pk.I_EVENT_CURSOR] == drops
    assert run.core.plant.mass_kg == vehicle.airframe_mass_kg + 16.0 - drops * 2.5


def test_spraying_like_the_engine(vehicle):
    # 16 kg over 4.5 s: the exact flow integral runs the 16 kg tank empty.
    scenario, last_s = compressed(load_scenario('spraying', vehicle), 1.0, 0.05)
    run = OfflineRun(scenario, 'fo_ib', duration_s=last_s + 0.5, vehicle=vehicle)
    twin = fly_offline(run)
    assert twin.istate[pk.I_FLOW_POINTS] == 31
    assert run.core.plant.payload_kg < 1e-6


@pytest.mark.parametrize('tau_s', MOTOR_TIME_CONSTANTS_S)
def test_disturbance_forces_like_the_engine(vehicle, tau_s):
    vehicle = with_motors(vehicle, tau_s)
    scenario, last_s = compressed(load_scenario('disturbance', vehicle), 1.0, 0.1)
    run = OfflineRun(scenario, 'fo_ib', duration_s=last_s + 0.5, vehicle=vehicle)
    twin = fly_offline(run)
    assert twin.istate[pk.I_EVENT_CURSOR] == 6
    assert tuple(twin.state[pk.S_FORCE:pk.S_FORCE + 3]) == (0.0, 0.0, 0.0)


def fly(twin, wrench_at, ticks):
    for tick in range(ticks):
        twin.begin_tick()
        twin.end_tick(wrench_at(tick))


def hover_thrust(core):
    return core.plant.mass_kg * core.vehicle.gravity_m_s2


@pytest.mark.parametrize('tau_s', MOTOR_TIME_CONSTANTS_S)
def test_touch_down_rest_and_lift_off_again(vehicle, schedule, tau_s):
    # Airborne at 0.3 m, tilted and yawing under a torque, then no thrust: it falls,
    # touches down inside a substep, rests level with its yaw (lagged rotors still
    # slowing down, then spinning up), lifts off again.
    vehicle = with_motors(vehicle, tau_s)
    core = SimulatorCore(vehicle, schedule, initial_position_m=(0.5, -0.2, 0.3))
    twin = Twin(core)
    weight = hover_thrust(core)
    touchdowns = []

    def wrench_at(tick):
        if tick < 100:
            return (1.02 * weight, 0.3, -0.2, 0.5)
        if tick < 600:
            return (0.0, 0.0, 0.0, 0.0)
        return (1.3 * weight, 0.0, 0.0, 0.1)

    for tick in range(900):
        before = core.plant.on_ground
        twin.begin_tick()
        twin.end_tick(wrench_at(tick))
        if core.plant.on_ground and not before:
            touchdowns.append(tick)
    assert len(touchdowns) == 1 and 100 < touchdowns[0] < 600
    assert not core.plant.on_ground and core.plant.state_values[2] > 0.0
    assert core.plant.state_values[8] != 0.0          # touched down with its yaw


def test_refused_events_leave_the_plant_as_python_does(vehicle, schedule):
    core = SimulatorCore(vehicle, schedule, payload_kg=6.0, initial_position_m=(0, 0, 1.0))
    program = [
        (10_000_000, PayloadDrop(30.0)),                       # more than the payload
        (10_000_000, PayloadDrop(-1.0)),                       # negative
        (20_000_000, PayloadDrop(1.5)),
        (30_000_000, DisturbanceForce((math.nan, 0.0, 0.0))),  # not finite
        (30_000_000, DisturbanceForce((3.0, -2.0, 4.0))),
        (40_000_000, PayloadFlow(40_000_000, ((0.0, -1.0),))),   # negative rate
        # Zero before 0.05 s from its start, piecewise after, replaced mid-flow.
        (50_000_000, PayloadFlow(50_000_000, ((0.05, 0.0), (0.2, 8.0), (0.4, 2.0)))),
        (300_000_000, PayloadDrop(0.5)),                        # a drop during the flow
        (400_000_000, PayloadFlow(400_000_000, ((0.0, 12.0),))),  # runs the tank empty
        (900_000_000, PayloadDrop(0.0)),                        # from an empty tank
        (900_000_000, PayloadDrop(0.1)),                        # more than nothing
    ]
    for stamp_ns, event in program:
        core.schedule_event(stamp_ns, event)
    twin = Twin(core)
    assert twin.state.shape == (pk.STATE_FIXED_SIZE + 4 * 3,)
    weight = hover_thrust(core)
    fly(twin, lambda tick: (weight, 0.0, 0.0, 0.0), 600)
    assert twin.rejected == 5 and twin.istate[pk.I_REJECTED] == 5
    assert core.plant.payload_kg == 0.0


@pytest.mark.parametrize('tau_s', MOTOR_TIME_CONSTANTS_S)
def test_a_bare_plant_flies_and_saturates_like_python(vehicle, schedule, tau_s):
    # Airborne at 2 m, moving, tilted, turning, rotors at four speeds; stepped as a
    # tuner does (set_command, advance_steps), through wrenches inside and beyond
    # the rotor limits (it touches the ground on the way).
    vehicle = with_motors(vehicle, tau_s)
    b = vehicle.thrust_coeff_n_s2
    hover = math.sqrt((vehicle.airframe_mass_kg + 10.0) * vehicle.gravity_m_s2 / (4 * b))
    tilt = math.sin(0.05)
    state = [0.3, -0.2, 2.0, 0.4, -0.3, 0.1, tilt, -0.5 * tilt, 0.1, 0.0, 0.2, -0.1, 0.3,
             0.95 * hover, hover, 1.05 * hover, 0.98 * hover]
    state[9] = math.sqrt(1.0 - state[6] ** 2 - state[7] ** 2 - state[8] ** 2)
    plant = Plant(vehicle, physics_dt_s=schedule.physics_dt_s, payload_kg=10.0, state=state)
    substeps = schedule.physics_substeps
    params, kstate, istate = pk.pack_bare_plant(plant, substeps)
    assert tuple(kstate[pk.PLANT_STATE]) == plant.state_values
    weight = plant.mass_kg * vehicle.gravity_m_s2
    wrenches = [(weight, 0.0, 0.0, 0.0), (1.1 * weight, 0.4, -0.3, 0.2),
                (4.0 * weight, 0.0, 0.0, 0.0),        # beyond the top speed
                (0.0, 0.0, 0.0, 0.0),                 # below the bottom speed
                (weight, 40.0, 0.0, -5.0),            # one side high, the other low
                (0.9 * weight, -0.2, 0.5, -0.1)]
    seen = set()
    for tick in range(600):
        wrench = wrenches[tick // 20 % len(wrenches)]
        saturated = plant.set_command(wrench).saturated
        plant.advance_steps(substeps)
        assert pk.end_tick(params, kstate, istate, *wrench) == saturated, f'tick {tick}'
        seen.add(saturated)
        assert tuple(kstate[pk.PLANT_STATE]) == plant.state_values, f'tick {tick}'
        assert tuple(kstate[pk.S_COMMAND:pk.S_COMMAND + 4]) == \
            tuple(plant.rotor_speed_command_rad_s), f'tick {tick}'
        assert pk.true_mass(params, kstate, istate) == plant.mass_kg
        assert bool(istate[pk.I_ON_GROUND]) == plant.on_ground
    assert seen == {False, True} and istate[pk.I_STEPS] == plant.step_count == 1200


def test_a_bare_plant_needs_whole_substeps(vehicle):
    plant = Plant(vehicle, position_m=(0.0, 0.0, 1.0))
    for substeps in (0, 1.5, True):
        with pytest.raises(ValueError, match='substeps'):
            pk.pack_bare_plant(plant, substeps)


@njit
def _ticks(params, state, istate, ev_stamp, ev_kind, ev_values, out13, u1, tick_ns, n):
    for k in range(n):
        pk.begin_tick(params, state, istate, ev_stamp, ev_kind, ev_values, k * tick_ns)
        pk.odometry(state, out13)
        pk.end_tick(params, state, istate, u1, 0.0, 0.0, 0.0)


@pytest.mark.parametrize('tau_s', [0.0, 0.02])
def test_microbenchmark(vehicle, schedule, tau_s):
    """Prints µs per vehicle-tick (begin_tick + odometry + end_tick), hovering; not asserted."""
    vehicle = with_motors(vehicle, tau_s)
    core = SimulatorCore(vehicle, schedule, initial_position_m=(0.0, 0.0, 1.0))
    params, state, istate = pk.pack_plant(core)
    events = pk.pack_events(core)
    out13 = np.zeros(13)
    u1, tick_ns = hover_thrust(core), schedule.tick_time_ns(1)
    # Lagged rotors start at the hover speed, or they sink it to the ground.
    state[ROTOR_SPEEDS] = math.sqrt(u1 / (4 * vehicle.thrust_coeff_n_s2))
    start = time.perf_counter()
    _ticks(params, state, istate, *events, out13, u1, tick_ns, 1)
    compile_s = time.perf_counter() - start
    n = 200_000
    start = time.perf_counter()
    _ticks(params, state, istate, *events, out13, u1, tick_ns, n)
    compiled_us = (time.perf_counter() - start) / n * 1e6
    n = 20_000
    start = time.perf_counter()
    for k in range(n):
        pk.begin_tick(params, state, istate, *events, k * tick_ns)
        pk.odometry(state, out13)
        pk.end_tick(params, state, istate, u1, 0.0, 0.0, 0.0)
    python_us = (time.perf_counter() - start) / n * 1e6
    assert istate[pk.I_ON_GROUND] == 0          # it timed flight, not rest
    print(f'\nplant_kernel, tau {tau_s} s: {compiled_us:.3f} us per vehicle-tick in a compiled '
          f'loop, '
          f'{python_us:.2f} us called from Python ({schedule.physics_substeps} substeps; '
          f'first call of this loop, kernels cached: {compile_s:.2f} s)')
