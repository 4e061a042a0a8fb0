# Issue 14, second round, third sweep (stopped at 15-18M steps, see docs/LEARNING.md): 3 training seeds of
# `residual-capped` (train/configs/ppo.yml: the command-level residual with the residual cost,
# the velocity-step events and the track aggressiveness capped at 0.75, on the base with the
# reference-jump absorption; docs/LEARNING.md), 20 minutes of wall clock per model, one CPU
# per trial (on a 2-core machine: two rounds, 40 minutes).
#
#   python -m train sweep --config train/configs/sweeps/learning3.yml --out runs/sweeps/learning3
#   python -m train sweep --out runs/sweeps/learning3 --resume       # after an interruption
#   python -m evaluate learning --sweep runs/sweeps/learning3        # issue 14's criteria
name: learning3
base:
  algo: ppo
  env_id: quad_env/RandomTrack-v0
  entry: "quad_env/RandomTrack-v0:residual-capped"
  residual: adaptive
  max_wall_time: 1200
  timesteps: 100000000           # beyond reach: the wall clock ends each run
grid:
  seed: [0, 1, 2]
cpus_per_trial: 1
evaluate:
  tracks: [hover, helix, figure8]
  conditions: [nominal, uncertain, randomized, wind, wind-storm]
  episodes: 10
