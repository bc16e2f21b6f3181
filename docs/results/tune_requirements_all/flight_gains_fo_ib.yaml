# gains of the fo_ib set: the best of tune_gains --stage flight.
# better than the shipped fo_ib.yaml gains: cost 13.4 vs 19.45 (31.1 % lower)
# Command: tune_gains --stage flight --algorithm all --budget 400 --runs 2 --seed 1 --jobs 2 --out /tmp/tune_req_all
# Winner: gwo, seed 2, 400 evaluations; cost 13.4037 (the flights under realistic plus 1 x their cost under ideal); 3.80186 under ideal.
# Flights, cost and bounds: /work/main/config/tuning.yaml; other values from fo_ib.yaml.
# Use: run_scenario SCENARIO --controller fo_ib --params-file <this file>
/quad/attitude_controller:
  ros__parameters:
    controller: fopid
    setpoint_timeout_s: 0.5
    fopid.roll_angle.ki: 39.1087
    fopid.pitch_angle.ki: 39.1087
    fopid.roll_angle.kp: 8.60652
    fopid.roll_angle.lambda: 0.597615
    fopid.roll_rate.kp: 0.763429
    fopid.roll_rate.kd: 0.00386772
    fopid.roll_rate.mu: 0.671432
    fopid.yaw_angle.kp: 3.46719
    fopid.yaw_angle.ki: 4.97245
    fopid.yaw_angle.lambda: 1.23828
    fopid.yaw_rate.kp: 0.379547
    fopid.yaw_rate.kd: 0.0322619
    fopid.yaw_rate.mu: 0.165123
    fopid.pitch_angle.kp: 8.60652
    fopid.pitch_angle.lambda: 0.597615
    fopid.pitch_rate.kp: 0.763429
    fopid.pitch_rate.kd: 0.00386772
    fopid.pitch_rate.mu: 0.671432
/quad/position_controller:
  ros__parameters:
    controller: ib
    ib.c8: 9.85436
    ib.c10: 2.45882
    ib.c12: 2.45882
    ib.zeta_x: 300.0
    ib.zeta_y: 300.0
    ib.c7: 2.42227
    ib.sigma_z: 9.04525
    ib.zeta_z: 0.277662
    ib.c9: 3.30492
    ib.sigma_x: 2.58963
    ib.c11: 3.30492
    ib.sigma_y: 2.58963
/quad/mass_estimator:
  ros__parameters:
    method: lyapunov
    lyapunov.gamma: 19.063
