#!/usr/bin/env python3
"""Benchmark: the plant's tick from Python and the batch engine's rate (not a test).

* ``SimulatorCore`` tick as ``quad_sim_node`` calls it: ``begin_tick``, the
  state snapshot, mass and disturbance it publishes, ``end_tick`` with the
  saturation report it checks; hovering 1 m up, ``physics_substeps`` RK4
  substeps per tick. Beside it ``end_tick(report=False)`` (the offline
  engine's call) and the core's construction (kernels loaded from the cache).
* ``BatchRun`` of ``airdrop`` (``fo_ib``, 20 s) for 64 vehicles and for 1:
  vehicle-steps per second of the flight.

Best of several runs in CPU time of this process (the machine is shared).

Usage::

    . scripts/env.sh && python bench/bench_plant.py
"""

from __future__ import annotations

import time
import timeit

from quad_common.config import load_schedule, load_vehicle
from quad_sim.engine.batch import BatchRun
from quad_sim.engine.offline import OfflineRun
from quad_sim.scenario import load_scenario
from quad_sim.plant.simulator import SimulatorCore


def _node_tick(core, command) -> None:
    core.begin_tick()
    plant = core.plant
    state = plant.state
    (state.position_m, state.quaternion_xyzw, state.velocity_m_s, state.body_rates_rad_s,
     state.rotor_speeds_rad_s, plant.mass_kg, plant.disturbance_force_n)
    report = core.end_tick(command)
    if report is not None:
        report.saturated


def _best_us(call, n: int = 5000, repeats: int = 7) -> float:
    return min(timeit.repeat(call, number=n, repeat=repeats, timer=time.process_time)) / n * 1e6


def main() -> None:
    vehicle, schedule = load_vehicle(), load_schedule()
    start = time.perf_counter()
    core = SimulatorCore(vehicle, schedule, initial_position_m=(0.0, 0.0, 1.0))
    print(f'SimulatorCore construction: {(time.perf_counter() - start) * 1e3:.1f} ms')
    command = (core.plant.mass_kg * vehicle.gravity_m_s2, 0.0, 0.0, 0.0)
    for _ in range(200):
        _node_tick(core, command)
    print(f'SimulatorCore tick as the node calls it ({schedule.physics_substeps} substeps): '
          f'{_best_us(lambda: _node_tick(core, command)):.2f} us')
    print('SimulatorCore begin_tick + end_tick(report=False): '
          f'{_best_us(lambda: (core.begin_tick(), core.end_tick(command, report=False))):.2f} us')
    assert not core.plant.on_ground, 'the timed ticks must be flight, not rest'

    scenario = load_scenario('airdrop', vehicle)
    for count in (64, 1):
        batch = BatchRun([OfflineRun(scenario, 'fo_ib', duration_s=20.0, vehicle=vehicle)
                          for _ in range(count)])
        batch.run(record=False)
        best = min(timeit.repeat(lambda: batch.run(record=False), number=1, repeat=5,
                                 timer=time.process_time))
        print(f'BatchRun {count} vehicles x {batch.last_tick} ticks: '
              f'{count * batch.last_tick / best / 1e6:.2f} M vehicle-steps/s')


if __name__ == '__main__':
    main()
