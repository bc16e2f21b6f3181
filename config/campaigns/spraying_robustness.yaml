# Spraying robustness: the paper's spraying hover flown by both shipped sets over
# sampled worlds: the tank filled to 8-16 kg, the flow's rate scaled (the tank
# empties earlier at a higher rate), a vehicle off its nominal model, slower or
# faster rotors and worse or better sensing, on top of the realistic conditions.
# run_campaign spraying_robustness --out runs/campaign-spraying  (docs/campaigns.md)
campaign:
  description: spraying hover, 8-16 kg in the tank, flow rate x0.6-1.6, model, rotor and sensing errors
  scenario: spraying
  controllers: [fo_ib, pid]
  conditions: realistic
  flights: 500
  seed: 2
  chunk_flights: 8
  settle_s: 5.0
  limits:
    max_error_m: 2.0
    ground_clearance_m: 0.05
    deviation_threshold_m: 0.02  # spraying's pass criterion (config/scenarios/spraying.yaml)
  sample:
    takeoff_mass_kg: {uniform: [17.0, 25.0]}
    flow.scale: {uniform: [0.6, 1.6]}
    plant.inertia_factor: {lognormal: {median: 1.0, sigma: 0.15, min: 0.6, max: 1.6}}
    plant.thrust_coeff_factor: {normal: {mean: 0.95, std: 0.03, min: 0.85, max: 1.05}}
    plant.drag_torque_coeff_factor: {normal: {mean: 1.10, std: 0.10, min: 0.8, max: 1.4}}
    actuators.motor_time_constant_s: {uniform: [0.015, 0.05]}
    sensors.noise_scale: {lognormal: {median: 1.0, sigma: 0.35, min: 0.5, max: 2.0}}
    sensors.latency_ticks: {uniform: [1, 5]}
