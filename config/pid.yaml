# Controller set `pid` (the baseline): classic cascade PID attitude control and
# PID position control with the mass fixed at the scenario's initial mass (the
# orchestrator sets nominal_mass_kg); no mass estimator. ROS 2 parameter file,
# one section per node, read by the nodes and the offline engine alike. Gains
# not listed keep the defaults of the packages' gain dataclasses.
#
# Every gain below is the winner (gwo, seed 2) of the same tuning run that
# tuned the fo_ib set, with the same algorithms, budget, seeds, flights and
# cost (docs/results/tune_heading/):
#   tune_gains --stage flight --algorithm all --budget 400 --runs 2 --seed 1 --jobs 2
# Cost 19.81 (the fo_ib set's winner: 16.43; a PID hand-set to the tuned
# backstepping gains' PID equivalents: 25.36). Under ideal: 11.4 mm per
# 2.5 kg drop (worst of six). The mass stays fixed at the scenario's initial
# mass: the altitude integral carries each drop. Pitch flies roll's gains,
# y flies x's; the x/y integrator limit sits at its search bound (0.1 m s).
/quad/attitude_controller:
  ros__parameters:
    controller: pid
    setpoint_timeout_s: 0.5
    pid.roll_angle.kp: 18.3884
    pid.roll_angle.ki: 5.13981
    pid.roll_rate.kp: 1.18419
    pid.roll_rate.ki: 2.43832
    pid.roll_rate.kd: 0.0106067
    pid.pitch_angle.kp: 18.3884
    pid.pitch_angle.ki: 5.13981
    pid.pitch_rate.kp: 1.18419
    pid.pitch_rate.ki: 2.43832
    pid.pitch_rate.kd: 0.0106067
    pid.yaw_angle.kp: 15.5263
    pid.yaw_angle.ki: 2.72907
    pid.yaw_rate.kp: 1.07357
    pid.yaw_rate.ki: 1.47828
    pid.yaw_rate.kd: 0.00476481
/quad/position_controller:
  ros__parameters:
    controller: pid
    pid.kp_z: 67.8937
    pid.ki_z: 33.4425
    pid.kd_z: 23.3501
    pid.integral_limit_z_m_s: 10.0101
    pid.kp_xy: 19.2566
    pid.ki_xy: 53.9068
    pid.kd_xy: 12.5191
    pid.integral_limit_xy_m_s: 0.1
