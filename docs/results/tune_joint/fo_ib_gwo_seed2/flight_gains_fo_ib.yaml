# gains of the fo_ib set: the best of tune_gains --stage flight.
# better than the shipped fo_ib.yaml gains: cost 14.33 vs 18.54 (22.7 % lower)
# Command: tune_gains --stage flight --controller fo_ib --algorithm gwo --budget 400 --runs 1 --seed 2 --jobs 1 --out /tmp/tune_fo_gwo2
# Winner: gwo, seed 2, 400 evaluations; cost 14.3306 (the flights under realistic plus 1 x their cost under ideal); 4.83888 under ideal.
# Flights, cost and bounds: /tmp/wt/config/tuning.yaml; other values from fo_ib.yaml.
# Use: run_scenario SCENARIO --controller fo_ib --params-file <this file>
/quad/attitude_controller:
  ros__parameters:
    controller: fopid
    setpoint_timeout_s: 0.5
    fopid.roll_angle.ki: 32.4322
    fopid.pitch_angle.ki: 32.4322
    fopid.roll_angle.kp: 12.1667
    fopid.roll_angle.lambda: 0.560471
    fopid.roll_rate.kp: 0.654649
    fopid.roll_rate.kd: 0.00487904
    fopid.roll_rate.mu: 0.529531
    fopid.yaw_angle.kp: 17.1884
    fopid.yaw_angle.ki: 9.00498
    fopid.yaw_angle.lambda: 1.06142
    fopid.yaw_rate.kp: 1.92892
    fopid.yaw_rate.kd: 0.0110209
    fopid.yaw_rate.mu: 1.22368
    fopid.pitch_angle.kp: 12.1667
    fopid.pitch_angle.lambda: 0.560471
    fopid.pitch_rate.kp: 0.654649
    fopid.pitch_rate.kd: 0.00487904
    fopid.pitch_rate.mu: 0.529531
/quad/position_controller:
  ros__parameters:
    controller: ib
    ib.c8: 9.18546
    ib.c10: 0.550671
    ib.c12: 0.550671
    ib.zeta_x: 207.543
    ib.zeta_y: 207.543
    ib.c7: 5.37721
    ib.sigma_z: 31.6379
    ib.zeta_z: 27.726
    ib.c9: 10.0879
    ib.sigma_x: 8.81351
    ib.c11: 10.0879
    ib.sigma_y: 8.81351
/quad/mass_estimator:
  ros__parameters:
    method: lyapunov
    lyapunov.gamma: 9.17918
