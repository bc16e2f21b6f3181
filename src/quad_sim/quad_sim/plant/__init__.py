"""The plant: the nonlinear 6-DOF variable-mass quadrotor, pure (no ROS).

* :mod:`.kernel`: the per-tick math, compiled (right-hand side, RK4, mixer
  and rotor clip, rotor lag, ground contact, drops, flows, forces): the one
  implementation the simulator node, the engines and the tuner step;
* :mod:`.model`: :class:`~quad_sim.plant.model.Plant`, its validated
  Python face (state snapshots, advance and tick reports);
* :mod:`.dynamics`: the vehicle parameters as the kernel reads them, the
  state layout;
* :mod:`.mixer`: the rotor allocation of Eq. (9) and its saturation report;
* :mod:`.payload`: payload and flow-profile validation;
* :mod:`.simulator`: :class:`~quad_sim.plant.simulator.SimulatorCore`, one
  tick of the simulator (events, the held command, integration);
* :mod:`.failsafe`: the onboard land behaviour on command loss.
"""
