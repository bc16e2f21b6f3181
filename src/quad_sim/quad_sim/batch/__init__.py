"""Compiled kernels of the offline engine, many vehicles at once (issue #8 item 1). Pure.

:mod:`quad_sim.engine` steps the very objects the nodes run, one vehicle
at a time in Python. This package flies the same closed loop for a batch
of vehicles in numba-compiled code. Each kernel mirrors one of the
engine's objects, tick for tick and float for float, and lives beside it
(DESIGN.md section 1: the controller math stays in its package):

* :mod:`quad_sim.plant_kernel`: the plant's own code (what
  :class:`~quad_sim.plant.Plant`, so :class:`quad_sim.simulator.SimulatorCore`,
  steps; the batch copies each core's plant record and packs its queued events);
* :func:`fo_attitude_controller.stage.attitude_step`:
  :class:`~fo_attitude_controller.stage.AttitudeStage`'s own step, on a
  row of the stages' records (no mirror: the stage calls it too);
* :mod:`ib_position_controller.kernel`: the tick of
  :class:`~ib_position_controller.stage.PositionStage` itself, on copies of
  each stage's own arrays (:attr:`~ib_position_controller.stage.PositionStage.arrays`);
* :mod:`mass_estimator.kernel`: the Lyapunov law and the Kalman filter
  themselves, which :class:`~mass_estimator.stage.EstimatorStage` runs too
  (the batch copies each stage's record);
* :mod:`quad_common.kernel_math`: the rotations they share.

:mod:`.engine` packs the objects of :class:`~quad_sim.engine.OfflineRun`
and flies them (:class:`~quad_sim.batch.engine.BatchRun`).

Conventions shared by the kernels:

* ``pack_*(obj)`` turns a configured Python object into numpy arrays (float64
  parameters, float64 / int64 state): configuration keeps one source, the
  ``build_*`` functions the nodes use. Whatever the object supports and the
  kernel does not makes ``pack_*`` raise :class:`NotImplementedError` naming
  it, never a silently different flight.
* Step functions are ``numba.njit(cache=True)``; they take rows of those
  arrays (mutated in place) and scalars, and write their outputs into a
  caller's float64 ``out`` array.
* Odometry is a float64 array of 13: position (3) m, unit quaternion xyzw
  (4), body-frame velocity (3) m/s, body rates (3) rad/s, the values of
  :func:`quad_sim.engine.odometry_of`. Stamps are int64 ns.
* The tests feed a kernel the inputs its object saw in a real
  :class:`~quad_sim.engine.OfflineRun` and require equal outputs (``==``).
"""
