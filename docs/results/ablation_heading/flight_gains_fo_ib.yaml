# gains of the fo_ib set: the best of tune_gains --stage flight.
# better than the shipped fo_ib.yaml gains: cost 16.43 vs 23.72 (30.7 % lower)
# Command: tune_gains --stage flight --algorithm all --budget 400 --runs 2 --seed 1 --jobs 2 --out /tmp/tune_heading
# Winner: gwo, seed 2, 400 evaluations; cost 16.4298 (the flights under realistic plus 1 x their cost under ideal); 5.194 under ideal.
# Flights, cost and bounds: /tmp/wt/config/tuning.yaml; other values from fo_ib.yaml.
# Use: run_scenario SCENARIO --controller fo_ib --params-file <this file>
/quad/attitude_controller:
  ros__parameters:
    controller: fopid
    setpoint_timeout_s: 0.5
    fopid.roll_angle.ki: 12.0941
    fopid.pitch_angle.ki: 12.0941
    fopid.roll_angle.kp: 9.89298
    fopid.roll_angle.lambda: 0.512858
    fopid.roll_rate.kp: 0.887548
    fopid.roll_rate.kd: 0.00131144
    fopid.roll_rate.mu: 1.07112
    fopid.yaw_angle.kp: 15.1749
    fopid.yaw_angle.ki: 1.56335
    fopid.yaw_angle.lambda: 0.972569
    fopid.yaw_rate.kp: 0.354316
    fopid.yaw_rate.kd: 0.0134711
    fopid.yaw_rate.mu: 0.686223
    fopid.pitch_angle.kp: 9.89298
    fopid.pitch_angle.lambda: 0.512858
    fopid.pitch_rate.kp: 0.887548
    fopid.pitch_rate.kd: 0.00131144
    fopid.pitch_rate.mu: 1.07112
/quad/position_controller:
  ros__parameters:
    controller: ib
    ib.c8: 10.9844
    ib.c10: 4.91153
    ib.c12: 4.91153
    ib.zeta_x: 149.13
    ib.zeta_y: 149.13
    ib.c7: 1.62408
    ib.sigma_z: 6.72669
    ib.zeta_z: 28.2327
    ib.c9: 2.34688
    ib.sigma_x: 0.654542
    ib.c11: 2.34688
    ib.sigma_y: 0.654542
/quad/mass_estimator:
  ros__parameters:
    method: lyapunov
    lyapunov.gamma: 20.1901
