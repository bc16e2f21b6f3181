# Heading changes in hover, full payload: what a sprayer does at the end of
# each row. The flight stage of tune_gains scores the yaw loop on it
# (heading_itae): no other scenario turns, so without it the yaw gains were
# tuned on disturbance rejection alone and a 10 deg heading step overshot
# by 26 % (src/quad_sim/test/test_closed_loop_attitude.py).
scenario:
  description: take off to (1, 1, 1), turn to +0.5 rad at 8 s, to -0.5 rad at 13 s
  controller: fo_ib
  duration_s: 18.0
  seed: 7
  initial_payload_kg: 16.0
  setpoints:
    - {t_s: 0.0, position_m: [1.0, 1.0, 1.0], yaw_rad: 0.0}
    - {t_s: 8.0, position_m: [1.0, 1.0, 1.0], yaw_rad: 0.5}
    - {t_s: 13.0, position_m: [1.0, 1.0, 1.0], yaw_rad: -0.5}
  pass_criteria:
    final_position_error_m: 0.02
    max_missed_deadlines: 0
