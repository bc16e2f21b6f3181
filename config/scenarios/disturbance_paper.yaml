# Paper Fig. 10 as the paper states it: "random disturbances (amplitude within 0.7 m)
# on three directions are created and removed in sequence". A length cannot size a
# force; the disturbance enters the paper's control laws as an acceleration (D/m in
# Eq. 24-29), so the project reads 0.7 as 0.7 m/s^2: force magnitudes uniform in
# [0.35, 0.7] m/s^2 times the 25 kg take-off mass, i.e. [8.75, 17.5] N, one axis at a
# time, with a random sign. `disturbance` is the harder test the tuning and the
# ablation use (10-30 N, up to 1.2 m/s^2).
scenario:
  description: random force steps of at most 0.7 m/s^2 on x, then y, then z (paper Fig. 10)
  controller: fo_ib
  duration_s: 45.0
  seed: 4
  initial_payload_kg: 16.0
  setpoints:
    - {t_s: 0.0, position_m: [1.0, 1.0, 1.0], yaw_rad: 0.0}
  disturbances:
    random: {axes: [x, y, z], first_s: 10.0, hold_s: 6.0, gap_s: 4.0, min_n: 8.75, max_n: 17.5}
  pass_criteria:
    final_position_error_m: 0.02
    max_missed_deadlines: 0
