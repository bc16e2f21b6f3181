# gains of the fo_ib_nominal set: the best of tune_gains --stage flight.
# better than the shipped fo_ib.yaml gains: cost 13.27 vs 33.16 (60.0 % lower)
# Command: tune_gains --stage flight --controller fo_ib_kalman,fo_ib_nominal,fo_pid,pid_ib,pid_ib_kalman,pid_ib_nominal --algorithm gwo --budget 400 --runs 2 --seed 1 --jobs 2 --out /tmp/tune_ablation
# Winner: gwo, seed 1, 400 evaluations; cost 13.2667 under realistic (3.85155 under ideal).
# Flights, cost and bounds: /tmp/wt/config/tuning.yaml; other values from fo_ib.yaml.
# Use: run_scenario SCENARIO --controller fo_ib_nominal --params-file <this file>
/quad/attitude_controller:
  ros__parameters:
    controller: fopid
    setpoint_timeout_s: 0.5
    fopid.roll_angle.ki: 12.5347
    fopid.pitch_angle.ki: 12.5347
    fopid.roll_angle.kp: 35.7301
    fopid.roll_angle.lambda: 0.610749
    fopid.roll_rate.kp: 0.934942
    fopid.roll_rate.kd: 0.0103583
    fopid.roll_rate.mu: 1.02747
    fopid.yaw_angle.kp: 30.0
    fopid.yaw_angle.ki: 2.24493
    fopid.yaw_angle.lambda: 0.783967
    fopid.yaw_rate.kp: 0.953738
    fopid.yaw_rate.kd: 0.016525
    fopid.yaw_rate.mu: 1.20435
    fopid.pitch_angle.kp: 35.7301
    fopid.pitch_angle.lambda: 0.610749
    fopid.pitch_rate.kp: 0.934942
    fopid.pitch_rate.kd: 0.0103583
    fopid.pitch_rate.mu: 1.02747
/quad/position_controller:
  ros__parameters:
    controller: ib
    ib.c8: 22.902
    ib.c10: 1.71074
    ib.c12: 1.71074
    ib.zeta_x: 290.875
    ib.zeta_y: 290.875
    ib.c7: 1.12028
    ib.sigma_z: 31.772
    ib.zeta_z: 42.4547
    ib.c9: 5.78681
    ib.sigma_x: 1.85397
    ib.c11: 5.78681
    ib.sigma_y: 1.85397
/quad/mass_estimator:
  ros__parameters:
    method: lyapunov
    lyapunov.gamma: 1.0e-12
