# Issue 14, second round, the run that gives the shipped residual: 3 training seeds of
# `residual-wide` (train/configs/ppo.yml: the command-level residual with the residual cost,
# the velocity-step events and episodes ending at 10 m of error, on the base with the
# reference-jump absorption; docs/LEARNING.md), 20 minutes of wall clock per model, one CPU
# per trial (on a 2-core machine: two rounds, 40 minutes).
#
#   python -m train sweep --config train/configs/sweeps/learning4.yml --out runs/sweeps/learning4
#   python -m train sweep --out runs/sweeps/learning4 --resume       # after an interruption
#   python -m evaluate learning --sweep runs/sweeps/learning4        # issue 14's criteria
name: learning4
base:
  algo: ppo
  env_id: quad_env/RandomTrack-v0
  entry: "quad_env/RandomTrack-v0:residual-wide"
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
