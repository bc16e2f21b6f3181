# Gain tuning of the attitude cascades by metaheuristics (paper section 3.1,
# Fig. 4): `tune_gains` (src/quad_sim/quad_sim/tuning/, README there).
# Read by quad_sim.tuning.config.load_tuning_config; every key is validated
# and an error names this file and the key. SI units unless a key says _deg.
tuning:
  # What every candidate flies, from hover at rest (level, yaw 0), 500 Hz
  # schedule, thrust m g / (cos(phi) cos(theta)). Cost = sum over the
  # experiments of ITAE = int_0^T t (|e_phi| + |e_theta| + |e_psi|) dt
  # (rad s^2), plus the penalties below.
  experiment:
    payload_kg: 16.0            # 25 kg: the full-load vehicle
    # Every experiment is flown on one plant per entry: the vehicle with this
    # rotor lag, s (null: config/vehicle.yaml's own, ideal rotors). With ideal
    # rotors alone nothing in the plant limits the gains, the ITAE optimum sits
    # on the gain bounds below and the FOPID vs PID comparison says more about
    # the bounds than about the controllers; with a 20 ms lag alone (the margin
    # the default gains are designed for, fo_attitude_controller/gains.py) the
    # tuned gains used the lag as a low-pass and chattered at the torque limit
    # on the ideal rotors that the scenarios fly. Both: robust gains, an
    # interior optimum.
    rotor_lags_s: [null, 0.02]
    # Flight conditions of every plant (config/conditions/; tune_gains
    # --conditions overrides): their vehicle deviations, their rotor lag (when
    # set it replaces each entry above) and their state estimate on the
    # attitude and rates the candidate gets. ideal: the paper's assumptions.
    conditions: ideal
    duration_s: 1.5             # T of each experiment
    step_deg: 10.0              # one step experiment per axis listed
    step_axes: [roll, pitch, yaw]
    # A constant body moment from t = 0, one experiment per axis listed: the
    # FOPD rate loop has no integrator, so only the angle loop's fractional
    # integral rejects it (test_closed_loop_attitude.py); without this the
    # tuner throws that integral away (on this plant the best step response
    # of either cascade is plain P-P). 0.5 N m is a 2 cm CG offset of a 2.5 kg
    # drop: proportional action alone leaves ~0.4 deg. A requirement, the same
    # for FOPID and PID: from within_s on, the error stays within band_deg
    # (else the penalty moment_band_per_rad_s); moment_weight > 0 also adds
    # their ITAE to the cost.
    moment_n_m: {roll: 0.5, pitch: 0.5, yaw: 0.1}
    moment_requirement: {band_deg: 0.2, within_s: 1.0}
    moment_weight: 0.0
    # Optional full closed loop: the scenario with the whole controller set
    # on the offline engine, the population in one compiled batch (6 s of
    # constant_mass: 9 ms per candidate, against 22 ms for the attitude
    # experiments; 149 ms each on the Python engine; measured 2026-12-15).
    position_step:
      enabled: false
      scenario: constant_mass
      duration_s: 6.0
      weight: 1.0               # times the ITAE of the position-error norm, m s^2
  penalties:
    max_angle_error_deg: 45.0   # beyond this (any axis) an experiment has diverged
    max_rate_rad_s: 30.0        # so has it beyond this body rate (or a non-finite state)
    diverged: 1.0               # added per diverged experiment (+ the ITAE of e_max to T)
    rotor_saturation_per_s: 1.0 # per second with any rotor clipped to its speed limits
    torque_limit_per_s: 0.0     # per second with a rate loop at its torque limit
    moment_band_per_rad_s: 100.0  # per rad s of moment-experiment error outside the band
    # Per N m of total variation of the torque command over the second half of
    # an experiment: ~0 for a settled loop, ~1e3 N m for a limit cycle reversing
    # the torque every tick (a tuned FOPD yaw loop did that on ideal rotors with
    # an ITAE hardly worse than a smooth one).
    chatter_per_n_m: 1.0e-4
  search:
    budget: 800                 # objective evaluations per run, the same for every algorithm
    runs: 3                     # seeds per algorithm (seed, seed + 1, ...)
    # lambda and mu are searched on this grid: a converging population then
    # reuses the Oustaloup filters (1 ms to design each) instead of redesigning them.
    order_resolution: 0.001
  # Hyper-parameter overrides per algorithm (names: each function's docstring
  # in optimizers.py); empty = the published defaults.
  algorithms:
    abc: {}
    gwo: {}
    cs: {}
    msa: {}
    mfpa: {}
    de: {}
  # Search ranges [lower, upper] per controller, axis and loop. The FOPI angle
  # loop turns angle error into an Euler-rate setpoint ((rad/s)/rad,
  # (rad/s)/(rad s^lambda)); the FOPD rate loop turns body-rate error into
  # torque (N m/(rad/s), N m s^mu/(rad/s)). Orders stay in (0, 2). Parameters
  # not listed keep the controller set's file (config/fo_ib.yaml, pid.yaml).
  bounds:
    fopid:
      roll:
        angle: {kp: [4.0, 150.0], ki: [0.0, 100.0], lambda: [0.05, 1.5]}
        rate: {kp: [0.1, 5.0], kd: [0.0, 0.05], mu: [0.05, 1.5]}
      pitch:
        angle: {kp: [4.0, 150.0], ki: [0.0, 100.0], lambda: [0.05, 1.5]}
        rate: {kp: [0.1, 5.0], kd: [0.0, 0.05], mu: [0.05, 1.5]}
      yaw:
        angle: {kp: [2.0, 100.0], ki: [0.0, 60.0], lambda: [0.05, 1.5]}
        rate: {kp: [0.1, 8.0], kd: [0.0, 0.1], mu: [0.05, 1.5]}
    pid:
      roll:
        angle: {kp: [4.0, 150.0], ki: [0.0, 100.0]}
        rate: {kp: [0.1, 5.0], ki: [0.0, 10.0], kd: [0.0, 0.05]}
      pitch:
        angle: {kp: [4.0, 150.0], ki: [0.0, 100.0]}
        rate: {kp: [0.1, 5.0], ki: [0.0, 10.0], kd: [0.0, 0.05]}
      yaw:
        angle: {kp: [2.0, 100.0], ki: [0.0, 60.0]}
        rate: {kp: [0.1, 8.0], ki: [0.0, 10.0], kd: [0.0, 0.1]}
  # The flight stage (`tune_gains --stage flight`, quad_sim/tuning/flight.py):
  # every gain of each controller set in one search, the attitude cascade
  # with the position loop and estimator it serves, scored on whole scenarios
  # on the batch engine, judged on the truth. Both sets fly the same flights,
  # conditions, noise seeds, cost and (with the search section above) budget.
  flight:
    # Sensor noise, latency, rotor lag and model mismatch are what bound the
    # gains: with perfect state feedback every gain runs to its bound.
    conditions: realistic
    noise_seeds: [1, 2]           # each flight once per seed; terms averaged
    # The same flights once more under ideal conditions, their cost times
    # this added: tuned under realistic alone, the fo_ib winner moved 16 mm per
    # drop under ideal (the paper's bound is 10; hand-set gains 5.5 mm).
    ideal_weight: 1.0
    settle_s: 8.0                 # take-off over: deviation, path, chatter from here
    # Weights: one unit of cost for a requirement-sized figure: 1 m s^2 of
    # take-off ITAE (a (1, 1, 1) m step settled in about 1.5 s), 10 mm per
    # drop (the paper's airdrop criterion), 5 cm under a 10-30 N force step,
    # 5 cm RMS along a path. The airdrop is flown whole (six drops, 25 kg
    # down to 10 kg): tuned on its first three drops (32 s), the winner held
    # them to 18 mm but let m-hat end 80 % off and the body rates reach
    # 4.8 rad/s at 10 kg.
    flights:
      - {scenario: constant_mass, duration_s: 8.0, term: takeoff_itae, weight: 1.0}
      - {scenario: airdrop, duration_s: 80.0, term: drop_deviation, weight: 100.0}
      - {scenario: disturbance, duration_s: 40.0, term: disturbance_deviation, weight: 20.0}
      - {scenario: rectangle, duration_s: 30.0, term: path_error, weight: 20.0}
      - {scenario: spiral, duration_s: 30.0, term: path_error, weight: 20.0}
      # Two heading steps in hover (+0.5 rad, then -1 rad): no other flight
      # turns, and tuned without this one the fo_ib winner's yaw overshot a
      # heading step by 26 % (heading ITAE 0.83 rad s^2; the pid winner's
      # 0.13). 10 per rad s^2: a yaw loop settled in ~0.5 s costs about as
      # much as the take-off.
      - {scenario: heading, duration_s: 18.0, term: heading_itae, weight: 10.0}
    penalties:
      # Per N of std of the thrust command's tick-to-tick change: the
      # realistic sensor noise through a high-gain loop into the rotors
      # (the shipped fo_ib set's c8 of 60 made 34 N of thrust chatter).
      chatter_per_n: 0.2
      # The next three were not in the cost of the runs documented on
      # 2026-12-24 (commit 4cbf7ef's tuning.yaml reproduces those). Flown
      # beyond that cost, their winners showed what these weigh:
      # Per N m of the torque commands' tick-to-tick std (sum of the axes):
      # the fo_ib winners' yaw torque reversed between its +-2 N m limits
      # every tick on ideal rotors (4 N m), which moves neither the
      # position nor the thrust; a settled loop under realistic: 0.1-0.9.
      torque_chatter_per_n_m: 1.0
      # Per % of take-off overshoot beyond max_overshoot_pct, each axis (and
      # of each heading step's on the heading flight):
      # the tuned PID overshot the (1, 1, 1) step by 24-39 % (a fast,
      # overshooting rise keeps the take-off ITAE small).
      overshoot_per_pct: 0.05
      max_overshoot_pct: 10.0
      # Sets with an estimator, per unit of the worst end-of-flight relative
      # m-hat error beyond the tolerance: the lowest-cost fo_ib run left m-hat
      # 30 % off (the backstepping loop flies well on a wrong m-hat). 5 %:
      # the realistic thrust coefficient alone biases m-hat by 1/0.95.
      mass_error_per_unit: 20.0
      mass_error_tolerance: 0.05
      tilt_limit_per_s: 1.0       # per second at the position controller's tilt limit
      diverged: 100.0             # per flight that left max_error_m
      max_error_m: 3.0
    # Ranges per set, node and parameter (node parameter names); a name
    # instead of a range ties the parameter to that one (y flies x's gains,
    # as the PID's x and y share theirs; pitch flies roll's, Ix = Iy).
    # Position: wide enough to contain each other's PID equivalents
    # (Kp = sigma + 1 + c c', Ki = sigma c', Kd = c + c'). Attitude: the same
    # ranges for a gain both cascades have; around the bandwidth-designed
    # defaults (rate loop 72 rad/s) up to 3x their rate-loop kp, past which
    # realistic latency and rotor lag made both limit-cycle (docs/conditions.md).
    # Parameters not listed keep the set's file.
    bounds:
      fo_ib:
        attitude_controller:
          fopid.roll_angle.kp: [2.0, 40.0]
          fopid.roll_angle.ki: [0.0, 40.0]
          fopid.roll_angle.lambda: [0.05, 1.5]
          fopid.roll_rate.kp: [0.05, 1.5]
          fopid.roll_rate.kd: [0.0, 0.02]
          fopid.roll_rate.mu: [0.05, 1.5]
          fopid.yaw_angle.kp: [1.0, 30.0]
          fopid.yaw_angle.ki: [0.0, 20.0]
          fopid.yaw_angle.lambda: [0.05, 1.5]
          fopid.yaw_rate.kp: [0.05, 2.5]
          fopid.yaw_rate.kd: [0.0, 0.04]
          fopid.yaw_rate.mu: [0.05, 1.5]
          fopid.fractional.oustaloup_low_rad_s: [1.0e-4, 0.1]
          fopid.fractional.oustaloup_high_rad_s: [500.0, 20000.0]
          fopid.pitch_angle.kp: fopid.roll_angle.kp
          fopid.pitch_angle.ki: fopid.roll_angle.ki
          fopid.pitch_angle.lambda: fopid.roll_angle.lambda
          fopid.pitch_rate.kp: fopid.roll_rate.kp
          fopid.pitch_rate.kd: fopid.roll_rate.kd
          fopid.pitch_rate.mu: fopid.roll_rate.mu
        position_controller:
          ib.c7: [0.5, 20.0]
          ib.c8: [0.5, 60.0]
          ib.sigma_z: [0.1, 40.0]
          ib.zeta_z: [0.0, 50.0]
          ib.c9: [0.5, 15.0]
          ib.c10: [0.5, 40.0]
          ib.sigma_x: [0.1, 30.0]
          ib.zeta_x: [0.0, 300.0]
          ib.c11: ib.c9
          ib.c12: ib.c10
          ib.sigma_y: ib.sigma_x
          ib.zeta_y: ib.zeta_x
        mass_estimator:
          lyapunov.gamma: [1.0, 100.0]
          # Searched by the combinations that fly the Kalman filter instead
          # (tune_gains --controller fo_ib_kalman, quad_sim.analysis.ablation);
          # each combination searches only its own estimator's parameters.
          kalman.process_noise_inv_kg_sqrt_s: [1.0e-4, 2.0e-2]
          kalman.accel_noise_std_m_s2: [0.05, 5.0]
      pid:
        attitude_controller:
          pid.roll_angle.kp: [2.0, 40.0]
          pid.roll_angle.ki: [0.0, 40.0]
          pid.roll_rate.kp: [0.05, 1.5]
          pid.roll_rate.ki: [0.0, 5.0]
          pid.roll_rate.kd: [0.0, 0.02]
          pid.yaw_angle.kp: [1.0, 30.0]
          pid.yaw_angle.ki: [0.0, 20.0]
          pid.yaw_rate.kp: [0.05, 2.5]
          pid.yaw_rate.ki: [0.0, 5.0]
          pid.yaw_rate.kd: [0.0, 0.04]
          pid.pitch_angle.kp: pid.roll_angle.kp
          pid.pitch_angle.ki: pid.roll_angle.ki
          pid.pitch_rate.kp: pid.roll_rate.kp
          pid.pitch_rate.ki: pid.roll_rate.ki
          pid.pitch_rate.kd: pid.roll_rate.kd
        position_controller:
          pid.kp_z: [1.0, 400.0]
          pid.ki_z: [0.0, 400.0]
          pid.kd_z: [0.5, 80.0]
          pid.kp_xy: [1.0, 200.0]
          pid.ki_xy: [0.0, 200.0]
          pid.kd_xy: [0.5, 50.0]
          pid.integral_limit_z_m_s: [0.1, 16.0]
          pid.integral_limit_xy_m_s: [0.1, 16.0]
