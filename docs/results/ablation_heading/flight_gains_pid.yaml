# gains of the pid set: the best of tune_gains --stage flight.
# better than the shipped pid.yaml gains: cost 19.81 vs 23.3 (15.0 % lower)
# Command: tune_gains --stage flight --algorithm all --budget 400 --runs 2 --seed 1 --jobs 2 --out /tmp/tune_heading
# Winner: gwo, seed 2, 400 evaluations; cost 19.8131 (the flights under realistic plus 1 x their cost under ideal); 7.05277 under ideal.
# Flights, cost and bounds: /tmp/wt/config/tuning.yaml; other values from pid.yaml.
# Use: run_scenario SCENARIO --controller pid --params-file <this file>
/quad/attitude_controller:
  ros__parameters:
    controller: pid
    setpoint_timeout_s: 0.5
    pid.roll_angle.kp: 18.3884
    pid.roll_angle.ki: 5.13981
    pid.roll_rate.kp: 1.18419
    pid.roll_rate.ki: 2.43832
    pid.roll_rate.kd: 0.0106067
    pid.yaw_angle.kp: 15.5263
    pid.yaw_angle.ki: 2.72907
    pid.yaw_rate.kp: 1.07357
    pid.yaw_rate.ki: 1.47828
    pid.yaw_rate.kd: 0.00476481
    pid.pitch_angle.kp: 18.3884
    pid.pitch_angle.ki: 5.13981
    pid.pitch_rate.kp: 1.18419
    pid.pitch_rate.ki: 2.43832
    pid.pitch_rate.kd: 0.0106067
/quad/position_controller:
  ros__parameters:
    controller: pid
    pid.kp_z: 67.8937
    pid.ki_z: 33.4425
    pid.kd_z: 23.3501
    pid.integral_limit_z_m_s: 10.0101
    pid.kp_xy: 19.2566
    pid.ki_xy: 53.9068
    pid.kd_xy: 12.5191
    pid.integral_limit_xy_m_s: 0.1
