# gains of the pid_ib_nominal set: the best of tune_gains --stage flight.
# better than the shipped fo_ib.yaml gains: cost 16.47 vs 37.55 (56.1 % lower)
# Command: tune_gains --stage flight --controller fo_ib_kalman,fo_ib_nominal,fo_pid,pid_ib,pid_ib_kalman,pid_ib_nominal --algorithm gwo --budget 400 --runs 2 --seed 1 --jobs 2 --out /tmp/tune_abl_heading
# Winner: gwo, seed 2, 400 evaluations; cost 16.4712 (the flights under realistic plus 1 x their cost under ideal); 5.5565 under ideal.
# Flights, cost and bounds: /tmp/wt/config/tuning.yaml; other values from fo_ib.yaml.
# Use: run_scenario SCENARIO --controller pid_ib_nominal --params-file <this file>
/quad/attitude_controller:
  ros__parameters:
    controller: pid
    setpoint_timeout_s: 0.5
    fopid.roll_angle.ki: 14.0
    fopid.pitch_angle.ki: 14.0
    pid.roll_angle.kp: 23.0259
    pid.roll_angle.ki: 34.4675
    pid.roll_rate.kp: 0.671398
    pid.roll_rate.ki: 3.4788
    pid.roll_rate.kd: 0.0131089
    pid.yaw_angle.kp: 15.6484
    pid.yaw_angle.ki: 1.08293
    pid.yaw_rate.kp: 0.491632
    pid.yaw_rate.ki: 1.52633
    pid.yaw_rate.kd: 0.0137822
    pid.pitch_angle.kp: 23.0259
    pid.pitch_angle.ki: 34.4675
    pid.pitch_rate.kp: 0.671398
    pid.pitch_rate.ki: 3.4788
    pid.pitch_rate.kd: 0.0131089
/quad/position_controller:
  ros__parameters:
    controller: ib
    ib.c8: 11.7409
    ib.c10: 2.2487
    ib.c12: 2.2487
    ib.zeta_x: 281.213
    ib.zeta_y: 281.213
    ib.c7: 8.23423
    ib.sigma_z: 12.3667
    ib.zeta_z: 14.9049
    ib.c9: 3.54186
    ib.sigma_x: 2.57486
    ib.c11: 3.54186
    ib.sigma_y: 2.57486
/quad/mass_estimator:
  ros__parameters:
    method: lyapunov
    lyapunov.gamma: 1.0e-12
