"""The offline engine: the nodes' lockstep schedule without ROS, compiled. Pure.

* :mod:`.offline`: :class:`~quad_sim.engine.offline.OfflineRun` builds one
  vehicle's objects as the nodes build theirs; its ``run()`` is a batch of one;
* :mod:`.batch`: :class:`~quad_sim.engine.batch.BatchRun`, the numba loop that
  flies a batch of them.

The names users need are here: ``from quad_sim.engine.offline import OfflineRun, BatchRun``.

There is no kernel here: each
vehicle's arrays are copies of its objects' own, stepped by the one
implementation each object steps itself (docs/design.md section 1: the
controller math stays in its package):

* :mod:`quad_sim.plant.kernel`: the plant (what
  :class:`~quad_sim.plant.model.Plant`, so
  :class:`~quad_sim.plant.simulator.SimulatorCore`, steps; the batch copies
  each core's plant record and packs its queued events);
* :func:`fo_attitude_controller.stage.attitude_step`:
  :class:`~fo_attitude_controller.stage.AttitudeStage`'s own step, on a
  row of the stages' records;
* :func:`ib_position_controller.kernel.position_step`: the tick of
  :class:`~ib_position_controller.stage.PositionStage` itself, on copies of
  each stage's arrays (:attr:`~ib_position_controller.stage.PositionStage.arrays`);
* :mod:`mass_estimator.kernel`: the Lyapunov law and the Kalman filter,
  which :class:`~mass_estimator.stage.EstimatorStage` runs too (the batch
  copies each stage's record).

Conventions shared by the kernels: ``numba.njit(cache=True)``, no
fastmath; state and parameters in numpy structured arrays with named
fields, one row per vehicle, and every kernel takes ``(array, i, ...)``;
a kernel returns a status (0 for success) and raises nothing, and a
vehicle whose kernel refuses a tick records NaN rows from then on.
Odometry is a float64 array of 13, as a node decodes ``/quad/odom``:
position (3) m, unit quaternion xyzw (4), body-frame velocity (3) m/s,
body rates (3) rad/s. Stamps are int64 ns.
"""

from quad_sim.engine.offline import (ControllerSet, OfflineRun, Trajectory,  # noqa: F401
                                     build_controller_set, run_many)
from quad_sim.engine.batch import BatchRun, BatchTrajectory  # noqa: F401
