# gains of the pid_ib_nominal set: the best of tune_gains --stage flight.
# better than the shipped fo_ib.yaml gains: cost 14.04 vs 33.18 (57.7 % lower)
# Command: tune_gains --stage flight --controller fo_ib_kalman,fo_ib_nominal,fo_pid,pid_ib,pid_ib_kalman,pid_ib_nominal --algorithm gwo --budget 400 --runs 2 --seed 1 --jobs 2 --out /tmp/tune_abl_req
# Winner: gwo, seed 1, 400 evaluations; cost 14.0385 (the flights under realistic plus 1 x their cost under ideal); 4.36152 under ideal.
# Flights, cost and bounds: /work/main/config/tuning.yaml; other values from fo_ib.yaml.
# Use: run_scenario SCENARIO --controller pid_ib_nominal --params-file <this file>
/quad/attitude_controller:
  ros__parameters:
    controller: pid
    setpoint_timeout_s: 0.5
    fopid.roll_angle.ki: 14.0
    fopid.pitch_angle.ki: 14.0
    pid.roll_angle.kp: 27.7916
    pid.roll_angle.ki: 18.3809
    pid.roll_rate.kp: 0.875797
    pid.roll_rate.ki: 1.57245
    pid.roll_rate.kd: 0.0134086
    pid.yaw_angle.kp: 16.0294
    pid.yaw_angle.ki: 3.58066
    pid.yaw_rate.kp: 0.856769
    pid.yaw_rate.ki: 2.68051
    pid.yaw_rate.kd: 0.00566428
    pid.pitch_angle.kp: 27.7916
    pid.pitch_angle.ki: 18.3809
    pid.pitch_rate.kp: 0.875797
    pid.pitch_rate.ki: 1.57245
    pid.pitch_rate.kd: 0.0134086
/quad/position_controller:
  ros__parameters:
    controller: ib
    ib.c8: 4.70295
    ib.c10: 2.78131
    ib.c12: 2.78131
    ib.zeta_x: 300.0
    ib.zeta_y: 300.0
    ib.c7: 15.9152
    ib.sigma_z: 36.3164
    ib.zeta_z: 14.6837
    ib.c9: 3.71705
    ib.sigma_x: 1.5318
    ib.c11: 3.71705
    ib.sigma_y: 1.5318
/quad/mass_estimator:
  ros__parameters:
    method: lyapunov
    lyapunov.gamma: 1.0e-12
