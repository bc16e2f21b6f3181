# gains of the fo_ib_kalman set: the best of tune_gains --stage flight.
# better than the shipped fo_ib.yaml gains: cost 10.98 vs 19.19 (42.8 % lower)
# Command: tune_gains --stage flight --controller fo_ib_kalman,fo_ib_nominal,fo_pid,pid_ib,pid_ib_kalman,pid_ib_nominal --algorithm gwo --budget 400 --runs 2 --seed 1 --jobs 2 --out /tmp/tune_ablation
# Winner: gwo, seed 1, 400 evaluations; cost 10.9807 under realistic (3.03318 under ideal).
# Flights, cost and bounds: /tmp/wt/config/tuning.yaml; other values from fo_ib.yaml.
# Use: run_scenario SCENARIO --controller fo_ib_kalman --params-file <this file>
/quad/attitude_controller:
  ros__parameters:
    controller: fopid
    setpoint_timeout_s: 0.5
    fopid.roll_angle.ki: 19.7678
    fopid.pitch_angle.ki: 19.7678
    fopid.roll_angle.kp: 18.6407
    fopid.roll_angle.lambda: 0.219658
    fopid.roll_rate.kp: 0.982381
    fopid.roll_rate.kd: 0.0158257
    fopid.roll_rate.mu: 0.842449
    fopid.yaw_angle.kp: 16.5077
    fopid.yaw_angle.ki: 7.43165
    fopid.yaw_angle.lambda: 1.20325
    fopid.yaw_rate.kp: 1.62879
    fopid.yaw_rate.kd: 0.00713214
    fopid.yaw_rate.mu: 0.0994092
    fopid.pitch_angle.kp: 18.6407
    fopid.pitch_angle.lambda: 0.219658
    fopid.pitch_rate.kp: 0.982381
    fopid.pitch_rate.kd: 0.0158257
    fopid.pitch_rate.mu: 0.842449
/quad/position_controller:
  ros__parameters:
    controller: ib
    ib.c8: 19.6356
    ib.c10: 0.8498
    ib.c12: 0.8498
    ib.zeta_x: 255.518
    ib.zeta_y: 255.518
    ib.c7: 0.832553
    ib.sigma_z: 25.9933
    ib.zeta_z: 44.5436
    ib.c9: 13.9852
    ib.sigma_x: 1.36741
    ib.c11: 13.9852
    ib.sigma_y: 1.36741
/quad/mass_estimator:
  ros__parameters:
    method: lyapunov
    lyapunov.gamma: 20.0
    kalman.process_noise_inv_kg_sqrt_s: 0.000440944
    kalman.accel_noise_std_m_s2: 1.44693
