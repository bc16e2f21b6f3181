# Vehicle parameters: the one place they are defined (docs/design.md section 2).
# Table 1 of the paper, plus documented defaults for what the paper leaves open.
# SI units; every key is required (a missing key is an error naming it).
vehicle:
  name: paper_table1_quad
  # Table 1
  inertia_kg_m2: [6.228e-3, 6.228e-3, 11.21e-3]   # Ix, Iy, Iz about base_link axes
  airframe_mass_kg: 9.0                           # net weight, the mass floor
  max_takeoff_mass_kg: 25.0                       # full load
  arm_length_m: 0.232                             # l, rotor centre to body centre
  thrust_coeff_n_s2: 3.13e-5                      # b: F_i = b Omega_i^2
  drag_torque_coeff_n_m_s2: 7.5e-7                # d: Q_i = d Omega_i^2
  # Left open by the paper (documented defaults)
  rotor_speed_min_rad_s: 0.0
  # 4 b Omega_max^2 = 490.2 N = 2.0 x the full-load weight 245.2 N
  rotor_speed_max_rad_s: 1979.0
  motor_time_constant_s: 0.0                      # first-order rotor lag; 0 = ideal motors
  rotor_inertia_kg_m2: 6.0e-5                     # I_r, for the gyroscopic moment of Eq. (8)
  linear_drag_n_s_m: [0.25, 0.25, 0.25]           # K_dx, K_dy, K_dz of Eq. (3), world axes
  gravity_m_s2: 9.81
