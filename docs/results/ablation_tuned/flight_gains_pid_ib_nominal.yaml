# gains of the pid_ib_nominal set: the best of tune_gains --stage flight.
# better than the shipped fo_ib.yaml gains: cost 13.25 vs 33.02 (59.9 % lower)
# Command: tune_gains --stage flight --controller fo_ib_kalman,fo_ib_nominal,fo_pid,pid_ib,pid_ib_kalman,pid_ib_nominal --algorithm gwo --budget 400 --runs 2 --seed 1 --jobs 2 --out /tmp/tune_ablation
# Winner: gwo, seed 2, 400 evaluations; cost 13.249 under realistic (3.88447 under ideal).
# Flights, cost and bounds: /tmp/wt/config/tuning.yaml; other values from fo_ib.yaml.
# Use: run_scenario SCENARIO --controller pid_ib_nominal --params-file <this file>
/quad/attitude_controller:
  ros__parameters:
    controller: pid
    setpoint_timeout_s: 0.5
    fopid.roll_angle.ki: 14.0
    fopid.pitch_angle.ki: 14.0
    pid.roll_angle.kp: 16.8062
    pid.roll_angle.ki: 39.0754
    pid.roll_rate.kp: 1.38905
    pid.roll_rate.ki: 2.76304
    pid.roll_rate.kd: 0.0102019
    pid.yaw_angle.kp: 12.9955
    pid.yaw_angle.ki: 6.7844
    pid.yaw_rate.kp: 0.241196
    pid.yaw_rate.ki: 0.406809
    pid.yaw_rate.kd: 0.00835503
    pid.pitch_angle.kp: 16.8062
    pid.pitch_angle.ki: 39.0754
    pid.pitch_rate.kp: 1.38905
    pid.pitch_rate.ki: 2.76304
    pid.pitch_rate.kd: 0.0102019
/quad/position_controller:
  ros__parameters:
    controller: ib
    ib.c8: 23.2085
    ib.c10: 1.20437
    ib.c12: 1.20437
    ib.zeta_x: 285.433
    ib.zeta_y: 285.433
    ib.c7: 1.60658
    ib.sigma_z: 8.40812
    ib.zeta_z: 2.09645
    ib.c9: 9.24883
    ib.sigma_x: 1.60217
    ib.c11: 9.24883
    ib.sigma_y: 1.60217
/quad/mass_estimator:
  ros__parameters:
    method: lyapunov
    lyapunov.gamma: 1.0e-12
