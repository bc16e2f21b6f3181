# gains of the pid set: the best of tune_gains --stage flight.
# better than the shipped pid.yaml gains: cost 14.34 vs 16.62 (13.7 % lower)
# Command: tune_gains --stage flight --algorithm all --budget 400 --runs 2 --seed 1 --jobs 2 --out /tmp/tune_joint
# Winner: gwo, seed 2, 400 evaluations; cost 14.3446 under realistic (4.39384 under ideal).
# Flights, cost and bounds: /work/main/config/tuning.yaml; other values from pid.yaml.
# Use: run_scenario SCENARIO --controller pid --params-file <this file>
/quad/attitude_controller:
  ros__parameters:
    controller: pid
    setpoint_timeout_s: 0.5
    pid.roll_angle.kp: 28.7632
    pid.roll_angle.ki: 10.4683
    pid.roll_rate.kp: 1.27744
    pid.roll_rate.ki: 3.95269
    pid.roll_rate.kd: 0.0145458
    pid.yaw_angle.kp: 19.9908
    pid.yaw_angle.ki: 0.561656
    pid.yaw_rate.kp: 0.681776
    pid.yaw_rate.ki: 1.01849
    pid.yaw_rate.kd: 0.00280352
    pid.pitch_angle.kp: 28.7632
    pid.pitch_angle.ki: 10.4683
    pid.pitch_rate.kp: 1.27744
    pid.pitch_rate.ki: 3.95269
    pid.pitch_rate.kd: 0.0145458
/quad/position_controller:
  ros__parameters:
    controller: pid
    pid.kp_z: 62.4091
    pid.ki_z: 334.171
    pid.kd_z: 24.4205
    pid.integral_limit_z_m_s: 5.01628
    pid.kp_xy: 31.2547
    pid.ki_xy: 90.8658
    pid.kd_xy: 14.276
    pid.integral_limit_xy_m_s: 2.90272
