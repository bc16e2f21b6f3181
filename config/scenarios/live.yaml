# A live session (run_scenario --live): full payload, take off to 1 m and hover;
# from then on the vehicle goes where quad_cmd sends it, until Ctrl-C.
scenario:
  description: live session - take off to (0, 0, 1) and hover; commands come from quad_cmd
  controller: fo_ib
  duration_s: 3600.0
  initial_payload_kg: 16.0
  setpoints:
    - {t_s: 0.0, position_m: [0.0, 0.0, 1.0], yaw_rad: 0.0}
