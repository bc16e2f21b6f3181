# gains of the fo_pid set: the best of tune_gains --stage flight.
# better than the shipped pid.yaml gains: cost 18.68 vs 20.51 (8.9 % lower)
# Command: tune_gains --stage flight --controller fo_ib_kalman,fo_ib_nominal,fo_pid,pid_ib,pid_ib_kalman,pid_ib_nominal --algorithm gwo --budget 400 --runs 2 --seed 1 --jobs 2 --out /tmp/tune_abl_req
# Winner: gwo, seed 1, 400 evaluations; cost 18.6835 (the flights under realistic plus 1 x their cost under ideal); 6.04394 under ideal.
# Flights, cost and bounds: /work/main/config/tuning.yaml; other values from pid.yaml.
# Use: run_scenario SCENARIO --controller fo_pid --params-file <this file>
/quad/attitude_controller:
  ros__parameters:
    controller: fopid
    setpoint_timeout_s: 0.5
    fopid.roll_angle.ki: 6.34539
    fopid.pitch_angle.ki: 6.34539
    fopid.roll_angle.kp: 20.2719
    fopid.roll_angle.lambda: 1.21275
    fopid.roll_rate.kp: 0.901941
    fopid.roll_rate.kd: 0.00244918
    fopid.roll_rate.mu: 1.23441
    fopid.yaw_angle.kp: 11.6851
    fopid.yaw_angle.ki: 7.19314
    fopid.yaw_angle.lambda: 1.0995
    fopid.yaw_rate.kp: 0.146869
    fopid.yaw_rate.kd: 0.0318783
    fopid.yaw_rate.mu: 0.696137
    fopid.pitch_angle.kp: 20.2719
    fopid.pitch_angle.lambda: 1.21275
    fopid.pitch_rate.kp: 0.901941
    fopid.pitch_rate.kd: 0.00244918
    fopid.pitch_rate.mu: 1.23441
/quad/position_controller:
  ros__parameters:
    controller: pid
    pid.kp_z: 110.6
    pid.ki_z: 272.614
    pid.kd_z: 29.7421
    pid.integral_limit_z_m_s: 13.2806
    pid.kp_xy: 26.0464
    pid.ki_xy: 37.3927
    pid.kd_xy: 10.6657
    pid.integral_limit_xy_m_s: 6.88594
