# gains of the fo_ib_nominal set: the best of tune_gains --stage flight.
# better than the shipped fo_ib.yaml gains: cost 13.93 vs 33.32 (58.2 % lower)
# Command: tune_gains --stage flight --controller fo_ib_kalman,fo_ib_nominal,fo_pid,pid_ib,pid_ib_kalman,pid_ib_nominal --algorithm gwo --budget 400 --runs 2 --seed 1 --jobs 2 --out /tmp/tune_abl_req
# Winner: gwo, seed 1, 400 evaluations; cost 13.9262 (the flights under realistic plus 1 x their cost under ideal); 4.04023 under ideal.
# Flights, cost and bounds: /work/main/config/tuning.yaml; other values from fo_ib.yaml.
# Use: run_scenario SCENARIO --controller fo_ib_nominal --params-file <this file>
/quad/attitude_controller:
  ros__parameters:
    controller: fopid
    setpoint_timeout_s: 0.5
    fopid.roll_angle.ki: 27.8471
    fopid.pitch_angle.ki: 27.8471
    fopid.roll_angle.kp: 26.0757
    fopid.roll_angle.lambda: 1.08473
    fopid.roll_rate.kp: 0.778157
    fopid.roll_rate.kd: 0.00500004
    fopid.roll_rate.mu: 1.07933
    fopid.yaw_angle.kp: 22.3468
    fopid.yaw_angle.ki: 17.6426
    fopid.yaw_angle.lambda: 1.27895
    fopid.yaw_rate.kp: 0.617879
    fopid.yaw_rate.kd: 0.0180463
    fopid.yaw_rate.mu: 0.562113
    fopid.pitch_angle.kp: 26.0757
    fopid.pitch_angle.lambda: 1.08473
    fopid.pitch_rate.kp: 0.778157
    fopid.pitch_rate.kd: 0.00500004
    fopid.pitch_rate.mu: 1.07933
/quad/position_controller:
  ros__parameters:
    controller: ib
    ib.c8: 20.6051
    ib.c10: 3.17073
    ib.c12: 3.17073
    ib.zeta_x: 300.0
    ib.zeta_y: 300.0
    ib.c7: 1.43767
    ib.sigma_z: 19.955
    ib.zeta_z: 23.1054
    ib.c9: 3.15182
    ib.sigma_x: 2.5652
    ib.c11: 3.15182
    ib.sigma_y: 2.5652
/quad/mass_estimator:
  ros__parameters:
    method: lyapunov
    lyapunov.gamma: 1.0e-12
