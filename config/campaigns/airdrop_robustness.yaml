# Airdrop robustness: the paper's airdrop hover flown by both shipped sets over
# 1,000 sampled worlds. Each world draws a take-off mass over the whole envelope
# (9 kg airframe to the 25 kg maximum), a new release programme, a vehicle off its
# nominal model, slower or faster rotors, worse or better sensing and its own
# noise seed, on top of the realistic conditions (config/conditions/realistic.yaml).
# run_campaign airdrop_robustness --out runs/campaign-airdrop  (docs/campaigns.md)
campaign:
  description: airdrop hover, take-off mass 9-25 kg, 1-6 releases of 0.5-4 kg, model, rotor and sensing errors
  scenario: airdrop
  controllers: [fo_ib, pid]
  conditions: realistic
  flights: 1000
  seed: 1
  chunk_flights: 8
  settle_s: 5.0
  limits:
    max_error_m: 2.0             # flight-box exit: 2 m from the reference after take-off
    ground_clearance_m: 0.05     # ground strike: at or below 5 cm while asked to fly higher
    deviation_threshold_m: 0.01  # the paper's airdrop claim: less than 0.01 m
  sample:
    takeoff_mass_kg: {uniform: [9.0, 25.0]}
    drops.count: {uniform: [1, 6]}
    drops.mass_kg: {uniform: [0.5, 4.0]}
    drops.first_s: {uniform: [8.0, 14.0]}
    drops.every_s: {uniform: [6.0, 12.0]}
    # Table 1's inertia is a guess for a 25 kg vehicle (docs/conditions.md): +-40 %.
    plant.inertia_factor: {lognormal: {median: 1.0, sigma: 0.15, min: 0.6, max: 1.6}}
    # Propeller and air-density spread around realistic's 0.95 / 1.10.
    plant.thrust_coeff_factor: {normal: {mean: 0.95, std: 0.03, min: 0.85, max: 1.05}}
    plant.drag_torque_coeff_factor: {normal: {mean: 1.10, std: 0.10, min: 0.8, max: 1.4}}
    plant.arm_length_factor: {uniform: [0.99, 1.01]}
    # Small fast rotors to the slower end of 13 in propellers at this load.
    actuators.motor_time_constant_s: {uniform: [0.015, 0.05]}
    # Half to twice realistic's sensing errors (one factor on every sigma), 2-10 ms old.
    sensors.noise_scale: {lognormal: {median: 1.0, sigma: 0.35, min: 0.5, max: 2.0}}
    sensors.latency_ticks: {uniform: [1, 5]}
