"""``python -m quad_sim.warm``: compile every numba kernel into its cache once, after a build.

The per-tick math of the plant, the controllers and the estimator is
compiled with ``cache=True``: numba writes the machine code beside the
installed sources and later processes load it in milliseconds. Every stage
loads its kernels when it is built (a node does so before it raises its
ready flag), so nothing compiles inside a tick; but on a fresh build that
load is a compile of a few seconds per process. ``make setup`` runs this
once after ``colcon build``, so that no node, engine run or test pays it.

It builds what flies (both controller sets, both estimators, each on the
batch engine for two ticks) and the tuner's population objective for both
attitude controllers, and the reference sampling of the run report, and
prints how long that took.
"""

from __future__ import annotations

import sys
import time


#: The (controller set, estimator) pairs that fly: together their stages use every kernel.
FLOWN = (('fo_ib', 'lyapunov'), ('fo_ib', 'kalman'), ('pid', 'lyapunov'))


def flown_runs(ticks: int, vehicle, schedule) -> list:
    """An ``OfflineRun`` of ``ticks`` ticks per :data:`FLOWN` pair (``airdrop``).

    Building one loads its stages' kernels (each stage loads its own when it
    is built, as a node's does) and the plant's; running them as a batch
    loads the batch engine's too.
    """
    from quad_sim.engine.offline import OfflineRun
    from quad_sim.scenario import load_scenario
    scenario = load_scenario('airdrop', vehicle)
    return [OfflineRun(scenario, controller_set, duration_s=ticks * schedule.tick_period_s,
                       estimator=estimator, vehicle=vehicle, schedule=schedule)
            for controller_set, estimator in FLOWN]


def warm() -> float:
    """Compile (or load) every kernel; the wall time it took, s."""
    start = time.monotonic()
    from ib_position_controller.reference import ReferenceGenerator
    from quad_common.config import load_schedule, load_vehicle
    from quad_sim.engine.batch import BatchRun
    from quad_sim.tuning.config import load_tuning_config
    from quad_sim.tuning.objective import AttitudeObjective

    vehicle, schedule = load_vehicle(), load_schedule()
    for run in flown_runs(2, vehicle, schedule):
        BatchRun([run]).run()
    config = load_tuning_config(vehicle=vehicle)
    for controller in ('fopid', 'pid'):
        objective = AttitudeObjective(controller, config, vehicle=vehicle, schedule=schedule)
        objective(objective.current_vector()[None, :])
    # What the run report samples the reference with (quad_sim.analysis.metrics).
    ReferenceGenerator().sample_positions([0.0])
    return time.monotonic() - start


def main() -> int:
    print(f'numba kernels compiled or loaded from the cache in {warm():.1f} s', flush=True)
    return 0


if __name__ == '__main__':
    sys.exit(main())
