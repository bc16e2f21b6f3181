# gains of the pid_ib_kalman set: the best of tune_gains --stage flight.
# better than the shipped fo_ib.yaml gains: cost 11.02 vs 20.53 (46.3 % lower)
# Command: tune_gains --stage flight --controller fo_ib_kalman,fo_ib_nominal,fo_pid,pid_ib,pid_ib_kalman,pid_ib_nominal --algorithm gwo --budget 400 --runs 2 --seed 1 --jobs 2 --out /tmp/tune_abl_req
# Winner: gwo, seed 2, 400 evaluations; cost 11.0228 (the flights under realistic plus 1 x their cost under ideal); 2.68811 under ideal.
# Flights, cost and bounds: /work/main/config/tuning.yaml; other values from fo_ib.yaml.
# Use: run_scenario SCENARIO --controller pid_ib_kalman --params-file <this file>
/quad/attitude_controller:
  ros__parameters:
    controller: pid
    setpoint_timeout_s: 0.5
    fopid.roll_angle.ki: 14.0
    fopid.pitch_angle.ki: 14.0
    pid.roll_angle.kp: 25.213
    pid.roll_angle.ki: 17.8515
    pid.roll_rate.kp: 0.690717
    pid.roll_rate.ki: 5.0
    pid.roll_rate.kd: 0.013471
    pid.yaw_angle.kp: 17.0399
    pid.yaw_angle.ki: 12.7955
    pid.yaw_rate.kp: 1.53564
    pid.yaw_rate.ki: 1.17473
    pid.yaw_rate.kd: 0.0337046
    pid.pitch_angle.kp: 25.213
    pid.pitch_angle.ki: 17.8515
    pid.pitch_rate.kp: 0.690717
    pid.pitch_rate.ki: 5.0
    pid.pitch_rate.kd: 0.013471
/quad/position_controller:
  ros__parameters:
    controller: ib
    ib.c8: 15.8619
    ib.c10: 13.3137
    ib.c12: 13.3137
    ib.zeta_x: 15.3193
    ib.zeta_y: 15.3193
    ib.c7: 0.565101
    ib.sigma_z: 33.6232
    ib.zeta_z: 22.1361
    ib.c9: 0.75702
    ib.sigma_x: 7.28988
    ib.c11: 0.75702
    ib.sigma_y: 7.28988
/quad/mass_estimator:
  ros__parameters:
    method: lyapunov
    lyapunov.gamma: 20.0
    kalman.process_noise_inv_kg_sqrt_s: 0.0154039
    kalman.accel_noise_std_m_s2: 1.83375
