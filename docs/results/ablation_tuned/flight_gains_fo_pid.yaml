# gains of the fo_pid set: the best of tune_gains --stage flight.
# better than the shipped pid.yaml gains: cost 15.6 vs 17 (8.2 % lower)
# Command: tune_gains --stage flight --controller fo_ib_kalman,fo_ib_nominal,fo_pid,pid_ib,pid_ib_kalman,pid_ib_nominal --algorithm gwo --budget 400 --runs 2 --seed 1 --jobs 2 --out /tmp/tune_ablation
# Winner: gwo, seed 1, 400 evaluations; cost 15.6035 under realistic (4.80858 under ideal).
# Flights, cost and bounds: /tmp/wt/config/tuning.yaml; other values from pid.yaml.
# Use: run_scenario SCENARIO --controller fo_pid --params-file <this file>
/quad/attitude_controller:
  ros__parameters:
    controller: fopid
    setpoint_timeout_s: 0.5
    fopid.roll_angle.ki: 5.37708
    fopid.pitch_angle.ki: 5.37708
    fopid.roll_angle.kp: 11.9501
    fopid.roll_angle.lambda: 0.542501
    fopid.roll_rate.kp: 1.02473
    fopid.roll_rate.kd: 0.0027915
    fopid.roll_rate.mu: 0.538256
    fopid.yaw_angle.kp: 4.31099
    fopid.yaw_angle.ki: 9.57923
    fopid.yaw_angle.lambda: 0.224241
    fopid.yaw_rate.kp: 0.368499
    fopid.yaw_rate.kd: 0.00142343
    fopid.yaw_rate.mu: 1.04718
    fopid.pitch_angle.kp: 11.9501
    fopid.pitch_angle.lambda: 0.542501
    fopid.pitch_rate.kp: 1.02473
    fopid.pitch_rate.kd: 0.0027915
    fopid.pitch_rate.mu: 0.538256
/quad/position_controller:
  ros__parameters:
    controller: pid
    pid.kp_z: 68.3176
    pid.ki_z: 305.595
    pid.kd_z: 24.0309
    pid.integral_limit_z_m_s: 11.4254
    pid.kp_xy: 29.7643
    pid.ki_xy: 103.848
    pid.kd_xy: 11.9961
    pid.integral_limit_xy_m_s: 8.31265
