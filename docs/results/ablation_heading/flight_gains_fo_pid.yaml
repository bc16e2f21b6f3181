# gains of the fo_pid set: the best of tune_gains --stage flight.
# better than the shipped pid.yaml gains: cost 22.76 vs 23.66 (3.8 % lower)
# Command: tune_gains --stage flight --controller fo_ib_kalman,fo_ib_nominal,fo_pid,pid_ib,pid_ib_kalman,pid_ib_nominal --algorithm gwo --budget 400 --runs 2 --seed 1 --jobs 2 --out /tmp/tune_abl_heading
# Winner: gwo, seed 2, 400 evaluations; cost 22.7649 (the flights under realistic plus 1 x their cost under ideal); 8.23748 under ideal.
# Flights, cost and bounds: /tmp/wt/config/tuning.yaml; other values from pid.yaml.
# Use: run_scenario SCENARIO --controller fo_pid --params-file <this file>
/quad/attitude_controller:
  ros__parameters:
    controller: fopid
    setpoint_timeout_s: 0.5
    fopid.roll_angle.ki: 16.6572
    fopid.pitch_angle.ki: 16.6572
    fopid.roll_angle.kp: 10.5541
    fopid.roll_angle.lambda: 1.46984
    fopid.roll_rate.kp: 0.785792
    fopid.roll_rate.kd: 0.00921808
    fopid.roll_rate.mu: 0.543933
    fopid.yaw_angle.kp: 16.1487
    fopid.yaw_angle.ki: 3.60901
    fopid.yaw_angle.lambda: 0.0708114
    fopid.yaw_rate.kp: 0.936658
    fopid.yaw_rate.kd: 0.0261137
    fopid.yaw_rate.mu: 0.714927
    fopid.pitch_angle.kp: 10.5541
    fopid.pitch_angle.lambda: 1.46984
    fopid.pitch_rate.kp: 0.785792
    fopid.pitch_rate.kd: 0.00921808
    fopid.pitch_rate.mu: 0.543933
/quad/position_controller:
  ros__parameters:
    controller: pid
    pid.kp_z: 67.7325
    pid.ki_z: 56.8465
    pid.kd_z: 30.2104
    pid.integral_limit_z_m_s: 4.23681
    pid.kp_xy: 27.1307
    pid.ki_xy: 60.4331
    pid.kd_xy: 13.4952
    pid.integral_limit_xy_m_s: 8.48497
