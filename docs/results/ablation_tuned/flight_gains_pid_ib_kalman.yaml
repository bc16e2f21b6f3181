# gains of the pid_ib_kalman set: the best of tune_gains --stage flight.
# better than the shipped fo_ib.yaml gains: cost 10.56 vs 19.25 (45.1 % lower)
# Command: tune_gains --stage flight --controller fo_ib_kalman,fo_ib_nominal,fo_pid,pid_ib,pid_ib_kalman,pid_ib_nominal --algorithm gwo --budget 400 --runs 2 --seed 1 --jobs 2 --out /tmp/tune_ablation
# Winner: gwo, seed 2, 400 evaluations; cost 10.5649 under realistic (2.78788 under ideal).
# Flights, cost and bounds: /tmp/wt/config/tuning.yaml; other values from fo_ib.yaml.
# Use: run_scenario SCENARIO --controller pid_ib_kalman --params-file <this file>
/quad/attitude_controller:
  ros__parameters:
    controller: pid
    setpoint_timeout_s: 0.5
    fopid.roll_angle.ki: 14.0
    fopid.pitch_angle.ki: 14.0
    pid.roll_angle.kp: 27.7295
    pid.roll_angle.ki: 10.065
    pid.roll_rate.kp: 1.11688
    pid.roll_rate.ki: 3.22126
    pid.roll_rate.kd: 0.0135674
    pid.yaw_angle.kp: 17.4663
    pid.yaw_angle.ki: 4.12548
    pid.yaw_rate.kp: 1.78854
    pid.yaw_rate.ki: 1.32211
    pid.yaw_rate.kd: 0.0021203
    pid.pitch_angle.kp: 27.7295
    pid.pitch_angle.ki: 10.065
    pid.pitch_rate.kp: 1.11688
    pid.pitch_rate.ki: 3.22126
    pid.pitch_rate.kd: 0.0135674
/quad/position_controller:
  ros__parameters:
    controller: ib
    ib.c8: 14.1511
    ib.c10: 8.91286
    ib.c12: 8.91286
    ib.zeta_x: 143.226
    ib.zeta_y: 143.226
    ib.c7: 1.83213
    ib.sigma_z: 9.42076
    ib.zeta_z: 43.4744
    ib.c9: 1.25134
    ib.sigma_x: 3.75641
    ib.c11: 1.25134
    ib.sigma_y: 3.75641
/quad/mass_estimator:
  ros__parameters:
    method: lyapunov
    lyapunov.gamma: 20.0
    kalman.process_noise_inv_kg_sqrt_s: 0.0116443
    kalman.accel_noise_std_m_s2: 2.16725
