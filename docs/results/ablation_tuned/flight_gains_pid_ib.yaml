# gains of the pid_ib set: the best of tune_gains --stage flight.
# better than the shipped fo_ib.yaml gains: cost 12.07 vs 18.6 (35.1 % lower)
# Command: tune_gains --stage flight --controller fo_ib_kalman,fo_ib_nominal,fo_pid,pid_ib,pid_ib_kalman,pid_ib_nominal --algorithm gwo --budget 400 --runs 2 --seed 1 --jobs 2 --out /tmp/tune_ablation
# Winner: gwo, seed 1, 400 evaluations; cost 12.0673 under realistic (3.34007 under ideal).
# Flights, cost and bounds: /tmp/wt/config/tuning.yaml; other values from fo_ib.yaml.
# Use: run_scenario SCENARIO --controller pid_ib --params-file <this file>
/quad/attitude_controller:
  ros__parameters:
    controller: pid
    setpoint_timeout_s: 0.5
    fopid.roll_angle.ki: 14.0
    fopid.pitch_angle.ki: 14.0
    pid.roll_angle.kp: 21.46
    pid.roll_angle.ki: 29.8887
    pid.roll_rate.kp: 1.21806
    pid.roll_rate.ki: 0.482379
    pid.roll_rate.kd: 0.0130818
    pid.yaw_angle.kp: 23.8989
    pid.yaw_angle.ki: 7.2994
    pid.yaw_rate.kp: 0.291562
    pid.yaw_rate.ki: 0.459024
    pid.yaw_rate.kd: 0.00589273
    pid.pitch_angle.kp: 21.46
    pid.pitch_angle.ki: 29.8887
    pid.pitch_rate.kp: 1.21806
    pid.pitch_rate.ki: 0.482379
    pid.pitch_rate.kd: 0.0130818
/quad/position_controller:
  ros__parameters:
    controller: ib
    ib.c8: 14.2713
    ib.c10: 0.940156
    ib.c12: 0.940156
    ib.zeta_x: 275.215
    ib.zeta_y: 275.215
    ib.c7: 1.90097
    ib.sigma_z: 1.08565
    ib.zeta_z: 14.9802
    ib.c9: 10.1847
    ib.sigma_x: 4.19602
    ib.c11: 10.1847
    ib.sigma_y: 4.19602
/quad/mass_estimator:
  ros__parameters:
    method: lyapunov
    lyapunov.gamma: 46.9525
