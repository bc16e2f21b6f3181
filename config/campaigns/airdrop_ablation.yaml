# Which part earns the robustness: the eight ablation combinations (attitude
# FOPI/FOPD or PID x position and mass IB + Lyapunov, IB + Kalman, IB + nominal
# mass, PID), each with its own tuned gains (docs/results/ablation_heading/: the
# same algorithm, budget, seeds and cost as the shipped sets; fo_ib and pid fly
# the shipped config/ files, that run's winners), over the first 500 worlds of
# airdrop_robustness (worlds_of: the same seed and sampling, so the same worlds).
# run_campaign airdrop_ablation --out runs/campaign-ablation  (docs/campaigns.md)
campaign:
  description: the eight ablation combinations, each with its own tuned gains, over airdrop_robustness's first 500 worlds
  worlds_of: airdrop_robustness
  controllers: [fo_ib, fo_ib_kalman, fo_ib_nominal, fo_pid, pid_ib, pid_ib_kalman, pid_ib_nominal, pid]
  flights: 500
  chunk_flights: 4
  gains:
    fo_ib_kalman: ../../docs/results/ablation_heading/flight_gains_fo_ib_kalman.yaml
    fo_ib_nominal: ../../docs/results/ablation_heading/flight_gains_fo_ib_nominal.yaml
    fo_pid: ../../docs/results/ablation_heading/flight_gains_fo_pid.yaml
    pid_ib: ../../docs/results/ablation_heading/flight_gains_pid_ib.yaml
    pid_ib_kalman: ../../docs/results/ablation_heading/flight_gains_pid_ib_kalman.yaml
    pid_ib_nominal: ../../docs/results/ablation_heading/flight_gains_pid_ib_nominal.yaml
