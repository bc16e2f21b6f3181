# The discrete schedule shared by every node and the offline engine
# (docs/design.md section 4). The one place the rates are defined.
schedule:
  tick_period_s: 0.002          # base tick = odometry rate (500 Hz)
  physics_substeps: 2           # RK4 substeps per tick (1 kHz physics)
  attitude_every_ticks: 1       # attitude controller at 500 Hz
  position_every_ticks: 5       # position controller at 100 Hz
  estimator_every_ticks: 5      # mass estimator at 100 Hz
  truth_every_ticks: 10         # true mass / disturbance at 50 Hz (and on change)
  deadline_timeout_s: 2.0       # lockstep wall-clock wait before a missed deadline
