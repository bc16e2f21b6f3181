# gains of the pid_ib set: the best of tune_gains --stage flight.
# better than the shipped fo_ib.yaml gains: cost 16.36 vs 23.91 (31.6 % lower)
# Command: tune_gains --stage flight --controller fo_ib_kalman,fo_ib_nominal,fo_pid,pid_ib,pid_ib_kalman,pid_ib_nominal --algorithm gwo --budget 400 --runs 2 --seed 1 --jobs 2 --out /tmp/tune_abl_heading
# Winner: gwo, seed 2, 400 evaluations; cost 16.3572 (the flights under realistic plus 1 x their cost under ideal); 4.73289 under ideal.
# Flights, cost and bounds: /tmp/wt/config/tuning.yaml; other values from fo_ib.yaml.
# Use: run_scenario SCENARIO --controller pid_ib --params-file <this file>
/quad/attitude_controller:
  ros__parameters:
    controller: pid
    setpoint_timeout_s: 0.5
    fopid.roll_angle.ki: 14.0
    fopid.pitch_angle.ki: 14.0
    pid.roll_angle.kp: 14.0419
    pid.roll_angle.ki: 5.8616
    pid.roll_rate.kp: 1.12511
    pid.roll_rate.ki: 2.32656
    pid.roll_rate.kd: 0.0126271
    pid.yaw_angle.kp: 25.5093
    pid.yaw_angle.ki: 3.3689
    pid.yaw_rate.kp: 1.94387
    pid.yaw_rate.ki: 0.478098
    pid.yaw_rate.kd: 0.0273222
    pid.pitch_angle.kp: 14.0419
    pid.pitch_angle.ki: 5.8616
    pid.pitch_rate.kp: 1.12511
    pid.pitch_rate.ki: 2.32656
    pid.pitch_rate.kd: 0.0126271
/quad/position_controller:
  ros__parameters:
    controller: ib
    ib.c8: 22.8968
    ib.c10: 13.5608
    ib.c12: 13.5608
    ib.zeta_x: 32.7721
    ib.zeta_y: 32.7721
    ib.c7: 1.08765
    ib.sigma_z: 33.672
    ib.zeta_z: 1.9326
    ib.c9: 1.12411
    ib.sigma_x: 8.95451
    ib.c11: 1.12411
    ib.sigma_y: 8.95451
/quad/mass_estimator:
  ros__parameters:
    method: lyapunov
    lyapunov.gamma: 36.5628
