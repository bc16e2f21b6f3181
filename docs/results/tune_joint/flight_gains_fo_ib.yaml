# gains of the fo_ib set: the best of tune_gains --stage flight.
# better than the shipped fo_ib.yaml gains: cost 13.98 vs 18.54 (24.6 % lower)
# Command: tune_gains --stage flight --algorithm all --budget 400 --runs 2 --seed 1 --jobs 2 --out /tmp/tune_joint
# Winner: de, seed 1, 400 evaluations; cost 13.9775 under realistic (3.5706 under ideal).
# Flights, cost and bounds: /work/main/config/tuning.yaml; other values from fo_ib.yaml.
# Use: run_scenario SCENARIO --controller fo_ib --params-file <this file>
/quad/attitude_controller:
  ros__parameters:
    controller: fopid
    setpoint_timeout_s: 0.5
    fopid.roll_angle.ki: 8.33005
    fopid.pitch_angle.ki: 8.33005
    fopid.roll_angle.kp: 27.1458
    fopid.roll_angle.lambda: 0.141536
    fopid.roll_rate.kp: 0.667034
    fopid.roll_rate.kd: 0.0196769
    fopid.roll_rate.mu: 0.661684
    fopid.yaw_angle.kp: 17.8569
    fopid.yaw_angle.ki: 12.8907
    fopid.yaw_angle.lambda: 0.937589
    fopid.yaw_rate.kp: 0.638796
    fopid.yaw_rate.kd: 0.0281502
    fopid.yaw_rate.mu: 1.23105
    fopid.pitch_angle.kp: 27.1458
    fopid.pitch_angle.lambda: 0.141536
    fopid.pitch_rate.kp: 0.667034
    fopid.pitch_rate.kd: 0.0196769
    fopid.pitch_rate.mu: 0.661684
/quad/position_controller:
  ros__parameters:
    controller: ib
    ib.c8: 33.6981
    ib.c10: 6.21996
    ib.c12: 6.21996
    ib.zeta_x: 100.59
    ib.zeta_y: 100.59
    ib.c7: 1.47697
    ib.sigma_z: 25.8937
    ib.zeta_z: 39.7657
    ib.c9: 1.59417
    ib.sigma_x: 4.66112
    ib.c11: 1.59417
    ib.sigma_y: 4.66112
/quad/mass_estimator:
  ros__parameters:
    method: lyapunov
    lyapunov.gamma: 55.5444
