# gains of the fo_ib_nominal set: the best of tune_gains --stage flight.
# better than the shipped fo_ib.yaml gains: cost 18.01 vs 37.57 (52.1 % lower)
# Command: tune_gains --stage flight --controller fo_ib_kalman,fo_ib_nominal,fo_pid,pid_ib,pid_ib_kalman,pid_ib_nominal --algorithm gwo --budget 400 --runs 2 --seed 1 --jobs 2 --out /tmp/tune_abl_heading
# Winner: gwo, seed 2, 400 evaluations; cost 18.0132 (the flights under realistic plus 1 x their cost under ideal); 6.14853 under ideal.
# Flights, cost and bounds: /tmp/wt/config/tuning.yaml; other values from fo_ib.yaml.
# Use: run_scenario SCENARIO --controller fo_ib_nominal --params-file <this file>
/quad/attitude_controller:
  ros__parameters:
    controller: fopid
    setpoint_timeout_s: 0.5
    fopid.roll_angle.ki: 25.002
    fopid.pitch_angle.ki: 25.002
    fopid.roll_angle.kp: 10.709
    fopid.roll_angle.lambda: 0.678083
    fopid.roll_rate.kp: 1.07525
    fopid.roll_rate.kd: 0.0123566
    fopid.roll_rate.mu: 0.769049
    fopid.yaw_angle.kp: 16.4795
    fopid.yaw_angle.ki: 1.3713
    fopid.yaw_angle.lambda: 1.03686
    fopid.yaw_rate.kp: 0.342406
    fopid.yaw_rate.kd: 0.00201227
    fopid.yaw_rate.mu: 0.623801
    fopid.pitch_angle.kp: 10.709
    fopid.pitch_angle.lambda: 0.678083
    fopid.pitch_rate.kp: 1.07525
    fopid.pitch_rate.kd: 0.0123566
    fopid.pitch_rate.mu: 0.769049
/quad/position_controller:
  ros__parameters:
    controller: ib
    ib.c8: 11.1632
    ib.c10: 1.34401
    ib.c12: 1.34401
    ib.zeta_x: 121.903
    ib.zeta_y: 121.903
    ib.c7: 7.94728
    ib.sigma_z: 7.70247
    ib.zeta_z: 31.8131
    ib.c9: 4.49786
    ib.sigma_x: 5.82424
    ib.c11: 4.49786
    ib.sigma_y: 5.82424
/quad/mass_estimator:
  ros__parameters:
    method: lyapunov
    lyapunov.gamma: 1.0e-12
