# gains of the pid_ib set: the best of tune_gains --stage flight.
# better than the shipped fo_ib.yaml gains: cost 13.98 vs 19.52 (28.4 % lower)
# Command: tune_gains --stage flight --controller fo_ib_kalman,fo_ib_nominal,fo_pid,pid_ib,pid_ib_kalman,pid_ib_nominal --algorithm gwo --budget 400 --runs 2 --seed 1 --jobs 2 --out /tmp/tune_abl_req
# Winner: gwo, seed 1, 400 evaluations; cost 13.9824 (the flights under realistic plus 1 x their cost under ideal); 4.18216 under ideal.
# Flights, cost and bounds: /work/main/config/tuning.yaml; other values from fo_ib.yaml.
# Use: run_scenario SCENARIO --controller pid_ib --params-file <this file>
/quad/attitude_controller:
  ros__parameters:
    controller: pid
    setpoint_timeout_s: 0.5
    fopid.roll_angle.ki: 14.0
    fopid.pitch_angle.ki: 14.0
    pid.roll_angle.kp: 26.0039
    pid.roll_angle.ki: 10.4065
    pid.roll_rate.kp: 0.737647
    pid.roll_rate.ki: 1.28523
    pid.roll_rate.kd: 0.00783213
    pid.yaw_angle.kp: 25.9166
    pid.yaw_angle.ki: 19.2302
    pid.yaw_rate.kp: 1.66575
    pid.yaw_rate.ki: 1.43555
    pid.yaw_rate.kd: 0.0222692
    pid.pitch_angle.kp: 26.0039
    pid.pitch_angle.ki: 10.4065
    pid.pitch_rate.kp: 0.737647
    pid.pitch_rate.ki: 1.28523
    pid.pitch_rate.kd: 0.00783213
/quad/position_controller:
  ros__parameters:
    controller: ib
    ib.c8: 13.4883
    ib.c10: 1.11195
    ib.c12: 1.11195
    ib.zeta_x: 135.022
    ib.zeta_y: 135.022
    ib.c7: 1.83267
    ib.sigma_z: 18.9077
    ib.zeta_z: 25.5837
    ib.c9: 11.4534
    ib.sigma_x: 8.87502
    ib.c11: 11.4534
    ib.sigma_y: 8.87502
/quad/mass_estimator:
  ros__parameters:
    method: lyapunov
    lyapunov.gamma: 22.6564
