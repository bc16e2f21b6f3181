# Paper Fig. 9 with Eq. (33)'s known mass rate: `spraying`, except that the
# mass estimator takes the commanded flow (/quad/payload/flow) as a, the rate
# of mass change, instead of a = 0. `make paper` flies both and compares them.
# Lockstep ROS runs only: the offline engine (tuning, campaigns) refuses it.
scenario:
  description: spraying, with the estimator told the commanded flow (Eq. 33's a)
  controller: fo_ib
  duration_s: 105.0
  seed: 3
  initial_payload_kg: 16.0
  setpoints:
    - {t_s: 0.0, position_m: [1.0, 1.0, 1.0], yaw_rad: 0.0}
  flow: {t_s: 10.0, total_kg: 16.0, duration_s: 90.0, shape: sin2, points: 31}
  known_mass_rate: flow
  pass_criteria:
    final_position_error_m: 0.02
    max_altitude_deviation_after_mass_change_m: 0.02
    max_missed_deadlines: 0
