# gains of the fo_ib_kalman set: the best of tune_gains --stage flight.
# better than the shipped fo_ib.yaml gains: cost 16.96 vs 24.84 (31.7 % lower)
# Command: tune_gains --stage flight --controller fo_ib_kalman,fo_ib_nominal,fo_pid,pid_ib,pid_ib_kalman,pid_ib_nominal --algorithm gwo --budget 400 --runs 2 --seed 1 --jobs 2 --out /tmp/tune_abl_heading
# Winner: gwo, seed 2, 400 evaluations; cost 16.9571 (the flights under realistic plus 1 x their cost under ideal); 5.70708 under ideal.
# Flights, cost and bounds: /tmp/wt/config/tuning.yaml; other values from fo_ib.yaml.
# Use: run_scenario SCENARIO --controller fo_ib_kalman --params-file <this file>
/quad/attitude_controller:
  ros__parameters:
    controller: fopid
    setpoint_timeout_s: 0.5
    fopid.roll_angle.ki: 14.1134
    fopid.pitch_angle.ki: 14.1134
    fopid.roll_angle.kp: 31.3096
    fopid.roll_angle.lambda: 1.35439
    fopid.roll_rate.kp: 0.582244
    fopid.roll_rate.kd: 0.014376
    fopid.roll_rate.mu: 0.860901
    fopid.yaw_angle.kp: 2.98346
    fopid.yaw_angle.ki: 19.7648
    fopid.yaw_angle.lambda: 0.288481
    fopid.yaw_rate.kp: 1.05307
    fopid.yaw_rate.kd: 0.00398569
    fopid.yaw_rate.mu: 0.972099
    fopid.pitch_angle.kp: 31.3096
    fopid.pitch_angle.lambda: 1.35439
    fopid.pitch_rate.kp: 0.582244
    fopid.pitch_rate.kd: 0.014376
    fopid.pitch_rate.mu: 0.860901
/quad/position_controller:
  ros__parameters:
    controller: ib
    ib.c8: 14.4393
    ib.c10: 1.04499
    ib.c12: 1.04499
    ib.zeta_x: 14.5191
    ib.zeta_y: 14.5191
    ib.c7: 1.69355
    ib.sigma_z: 2.11561
    ib.zeta_z: 15.2231
    ib.c9: 7.17319
    ib.sigma_x: 8.81549
    ib.c11: 7.17319
    ib.sigma_y: 8.81549
/quad/mass_estimator:
  ros__parameters:
    method: lyapunov
    lyapunov.gamma: 20.0
    kalman.process_noise_inv_kg_sqrt_s: 0.0104465
    kalman.accel_noise_std_m_s2: 2.3281
