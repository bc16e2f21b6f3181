# Controller set `fo_ib` (the paper): FOPI/FOPD attitude cascade, integral
# backstepping position control with adaptive disturbance estimate, and the
# Lyapunov mass estimator. A ROS 2 parameter file, one section per node; the
# orchestrator passes it to every controller node with --params-file, and the
# offline engine reads the same sections. Gains not listed keep the defaults
# of the packages' gain dataclasses.
#
# Every gain below is the winner (gwo, seed 2) of the one tuning run that
# tuned both sets, every gain of each, with the same algorithms, budget,
# seeds, flights and cost (docs/results/tune_heading/, the tuning README):
#   tune_gains --stage flight --algorithm all --budget 400 --runs 2 --seed 1 --jobs 2
# Cost 16.43 (the pid set's winner: 19.81): the flights of config/tuning.yaml
# under realistic conditions plus their cost under ideal. Under ideal: 7.3 mm
# per 2.5 kg drop (worst of six; the paper's bound is 10), no take-off or
# heading overshoot beyond 10 %, m-hat within 2.5 % at a flight's end.
# Pitch flies roll's gains (Ix = Iy), y flies x's.
/quad/attitude_controller:
  ros__parameters:
    controller: fopid
    setpoint_timeout_s: 0.5
    fopid.roll_angle.kp: 9.89298
    fopid.roll_angle.ki: 12.0941
    fopid.roll_angle.lambda: 0.512858
    fopid.roll_rate.kp: 0.887548
    fopid.roll_rate.kd: 0.00131144
    fopid.roll_rate.mu: 1.07112
    fopid.pitch_angle.kp: 9.89298
    fopid.pitch_angle.ki: 12.0941
    fopid.pitch_angle.lambda: 0.512858
    fopid.pitch_rate.kp: 0.887548
    fopid.pitch_rate.kd: 0.00131144
    fopid.pitch_rate.mu: 1.07112
    fopid.yaw_angle.kp: 15.1749
    fopid.yaw_angle.ki: 1.56335
    fopid.yaw_angle.lambda: 0.972569
    fopid.yaw_rate.kp: 0.354316
    fopid.yaw_rate.kd: 0.0134711
    fopid.yaw_rate.mu: 0.686223
/quad/position_controller:
  ros__parameters:
    controller: ib
    ib.c7: 1.62408
    ib.c8: 10.9844
    ib.sigma_z: 6.72669
    ib.zeta_z: 28.2327
    ib.c9: 2.34688
    ib.c10: 4.91153
    ib.sigma_x: 0.654542
    ib.zeta_x: 149.13
    ib.c11: 2.34688
    ib.c12: 4.91153
    ib.sigma_y: 0.654542
    ib.zeta_y: 149.13
/quad/mass_estimator:
  ros__parameters:
    method: lyapunov
    lyapunov.gamma: 20.1901
