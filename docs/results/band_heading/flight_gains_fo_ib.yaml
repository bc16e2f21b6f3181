# gains of the fo_ib set: the best of tune_gains --stage flight.
# better than the shipped fo_ib.yaml gains: cost 16.06 vs 23.72 (32.3 % lower)
# Command: tune_gains --stage flight --controller fo_ib --algorithm gwo --budget 400 --runs 2 --seed 1 --jobs 2 --config /tmp/tuning_band.yaml --out /tmp/tune_band
# Winner: gwo, seed 2, 400 evaluations; cost 16.0557 (the flights under realistic plus 1 x their cost under ideal); 4.86714 under ideal.
# Flights, cost and bounds: /tmp/tuning_band.yaml; other values from fo_ib.yaml.
# Use: run_scenario SCENARIO --controller fo_ib --params-file <this file>
/quad/attitude_controller:
  ros__parameters:
    controller: fopid
    setpoint_timeout_s: 0.5
    fopid.roll_angle.ki: 31.6158
    fopid.pitch_angle.ki: 31.6158
    fopid.roll_angle.kp: 8.62436
    fopid.roll_angle.lambda: 0.504613
    fopid.roll_rate.kp: 0.641935
    fopid.roll_rate.kd: 0.00638331
    fopid.roll_rate.mu: 0.34536
    fopid.yaw_angle.kp: 13.1725
    fopid.yaw_angle.ki: 4.10668
    fopid.yaw_angle.lambda: 0.631814
    fopid.yaw_rate.kp: 0.476884
    fopid.yaw_rate.kd: 0.00888448
    fopid.yaw_rate.mu: 0.202642
    fopid.fractional.oustaloup_low_rad_s: 0.0520932
    fopid.fractional.oustaloup_high_rad_s: 11996.3
    fopid.pitch_angle.kp: 8.62436
    fopid.pitch_angle.lambda: 0.504613
    fopid.pitch_rate.kp: 0.641935
    fopid.pitch_rate.kd: 0.00638331
    fopid.pitch_rate.mu: 0.34536
/quad/position_controller:
  ros__parameters:
    controller: ib
    ib.c8: 16.4778
    ib.c10: 5.43287
    ib.c12: 5.43287
    ib.zeta_x: 96.7577
    ib.zeta_y: 96.7577
    ib.c7: 1.56305
    ib.sigma_z: 3.57802
    ib.zeta_z: 24.569
    ib.c9: 1.87464
    ib.sigma_x: 3.94391
    ib.c11: 1.87464
    ib.sigma_y: 3.94391
/quad/mass_estimator:
  ros__parameters:
    method: lyapunov
    lyapunov.gamma: 29.3405
