# gains of the pid_ib_kalman set: the best of tune_gains --stage flight.
# better than the shipped fo_ib.yaml gains: cost 13.5 vs 24.99 (46.0 % lower)
# Command: tune_gains --stage flight --controller fo_ib_kalman,fo_ib_nominal,fo_pid,pid_ib,pid_ib_kalman,pid_ib_nominal --algorithm gwo --budget 400 --runs 2 --seed 1 --jobs 2 --out /tmp/tune_abl_heading
# Winner: gwo, seed 1, 400 evaluations; cost 13.4991 (the flights under realistic plus 1 x their cost under ideal); 4.01768 under ideal.
# Flights, cost and bounds: /tmp/wt/config/tuning.yaml; other values from fo_ib.yaml.
# Use: run_scenario SCENARIO --controller pid_ib_kalman --params-file <this file>
/quad/attitude_controller:
  ros__parameters:
    controller: pid
    setpoint_timeout_s: 0.5
    fopid.roll_angle.ki: 14.0
    fopid.pitch_angle.ki: 14.0
    pid.roll_angle.kp: 24.2563
    pid.roll_angle.ki: 26.5986
    pid.roll_rate.kp: 0.916068
    pid.roll_rate.ki: 2.07923
    pid.roll_rate.kd: 0.0121919
    pid.yaw_angle.kp: 24.9778
    pid.yaw_angle.ki: 10.3891
    pid.yaw_rate.kp: 1.19114
    pid.yaw_rate.ki: 1.41054
    pid.yaw_rate.kd: 0.021517
    pid.pitch_angle.kp: 24.2563
    pid.pitch_angle.ki: 26.5986
    pid.pitch_rate.kp: 0.916068
    pid.pitch_rate.ki: 2.07923
    pid.pitch_rate.kd: 0.0121919
/quad/position_controller:
  ros__parameters:
    controller: ib
    ib.c8: 7.07638
    ib.c10: 0.514324
    ib.c12: 0.514324
    ib.zeta_x: 180.844
    ib.zeta_y: 180.844
    ib.c7: 4.95786
    ib.sigma_z: 4.81308
    ib.zeta_z: 41.4078
    ib.c9: 11.9758
    ib.sigma_x: 4.78683
    ib.c11: 11.9758
    ib.sigma_y: 4.78683
/quad/mass_estimator:
  ros__parameters:
    method: lyapunov
    lyapunov.gamma: 20.0
    kalman.process_noise_inv_kg_sqrt_s: 0.016837
    kalman.accel_noise_std_m_s2: 2.41584
