# gains of the pid set: the best of tune_gains --stage flight.
# better than the shipped pid.yaml gains: cost 17.38 vs 20.14 (13.7 % lower)
# Command: tune_gains --stage flight --algorithm all --budget 400 --runs 2 --seed 1 --jobs 2 --out /tmp/tune_req_all
# Winner: gwo, seed 2, 400 evaluations; cost 17.3776 (the flights under realistic plus 1 x their cost under ideal); 5.94922 under ideal.
# Flights, cost and bounds: /work/main/config/tuning.yaml; other values from pid.yaml.
# Use: run_scenario SCENARIO --controller pid --params-file <this file>
/quad/attitude_controller:
  ros__parameters:
    controller: pid
    setpoint_timeout_s: 0.5
    pid.roll_angle.kp: 17.5198
    pid.roll_angle.ki: 25.1446
    pid.roll_rate.kp: 1.09243
    pid.roll_rate.ki: 5.0
    pid.roll_rate.kd: 0.00997451
    pid.yaw_angle.kp: 10.0595
    pid.yaw_angle.ki: 1.58142
    pid.yaw_rate.kp: 1.28863
    pid.yaw_rate.ki: 0.964506
    pid.yaw_rate.kd: 0.00559876
    pid.pitch_angle.kp: 17.5198
    pid.pitch_angle.ki: 25.1446
    pid.pitch_rate.kp: 1.09243
    pid.pitch_rate.ki: 5.0
    pid.pitch_rate.kd: 0.00997451
/quad/position_controller:
  ros__parameters:
    controller: pid
    pid.kp_z: 86.3801
    pid.ki_z: 94.7241
    pid.kd_z: 22.9804
    pid.integral_limit_z_m_s: 9.54856
    pid.kp_xy: 23.8048
    pid.ki_xy: 27.323
    pid.kd_xy: 8.84549
    pid.integral_limit_xy_m_s: 4.81343
