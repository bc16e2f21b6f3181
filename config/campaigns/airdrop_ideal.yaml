# The paper's airdrop claim over the mass envelope, under the paper's own
# assumptions (config/conditions/ideal.yaml: the truth measured, ideal rotors, the
# nominal vehicle): only the take-off mass and the release programme are sampled.
# run_campaign airdrop_ideal --out runs/campaign-airdrop-ideal  (docs/campaigns.md)
campaign:
  description: airdrop hover under the paper's assumptions, take-off mass 9-25 kg, 1-6 releases of 0.5-4 kg
  scenario: airdrop
  controllers: [fo_ib, pid]
  conditions: ideal
  flights: 1000
  seed: 3
  chunk_flights: 8
  settle_s: 5.0
  limits:
    max_error_m: 2.0
    ground_clearance_m: 0.05
    deviation_threshold_m: 0.01  # the paper's airdrop claim: less than 0.01 m
  sample:
    takeoff_mass_kg: {uniform: [9.0, 25.0]}
    drops.count: {uniform: [1, 6]}
    drops.mass_kg: {uniform: [0.5, 4.0]}
    drops.first_s: {uniform: [8.0, 14.0]}
    drops.every_s: {uniform: [6.0, 12.0]}
