# gains of the fo_ib_kalman set: the best of tune_gains --stage flight.
# better than the shipped fo_ib.yaml gains: cost 12.31 vs 20.47 (39.8 % lower)
# Command: tune_gains --stage flight --controller fo_ib_kalman,fo_ib_nominal,fo_pid,pid_ib,pid_ib_kalman,pid_ib_nominal --algorithm gwo --budget 400 --runs 2 --seed 1 --jobs 2 --out /tmp/tune_abl_req
# Winner: gwo, seed 1, 400 evaluations; cost 12.3138 (the flights under realistic plus 1 x their cost under ideal); 2.99609 under ideal.
# Flights, cost and bounds: /work/main/config/tuning.yaml; other values from fo_ib.yaml.
# Use: run_scenario SCENARIO --controller fo_ib_kalman --params-file <this file>
/quad/attitude_controller:
  ros__parameters:
    controller: fopid
    setpoint_timeout_s: 0.5
    fopid.roll_angle.ki: 37.2848
    fopid.pitch_angle.ki: 37.2848
    fopid.roll_angle.kp: 11.9174
    fopid.roll_angle.lambda: 0.347607
    fopid.roll_rate.kp: 0.813455
    fopid.roll_rate.kd: 0.0177153
    fopid.roll_rate.mu: 0.663253
    fopid.yaw_angle.kp: 16.2389
    fopid.yaw_angle.ki: 7.41544
    fopid.yaw_angle.lambda: 0.665775
    fopid.yaw_rate.kp: 0.42676
    fopid.yaw_rate.kd: 0.0063564
    fopid.yaw_rate.mu: 0.0924545
    fopid.pitch_angle.kp: 11.9174
    fopid.pitch_angle.lambda: 0.347607
    fopid.pitch_rate.kp: 0.813455
    fopid.pitch_rate.kd: 0.0177153
    fopid.pitch_rate.mu: 0.663253
/quad/position_controller:
  ros__parameters:
    controller: ib
    ib.c8: 20.6623
    ib.c10: 1.05921
    ib.c12: 1.05921
    ib.zeta_x: 285.121
    ib.zeta_y: 285.121
    ib.c7: 0.560947
    ib.sigma_z: 29.7222
    ib.zeta_z: 22.391
    ib.c9: 9.59804
    ib.sigma_x: 0.666424
    ib.c11: 9.59804
    ib.sigma_y: 0.666424
/quad/mass_estimator:
  ros__parameters:
    method: lyapunov
    lyapunov.gamma: 20.0
    kalman.process_noise_inv_kg_sqrt_s: 0.00282584
    kalman.accel_noise_std_m_s2: 1.63411
