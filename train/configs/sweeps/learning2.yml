# Issue 14, second round, first sweep (two of its three trials run; docs/LEARNING.md): 3 training seeds of `residual-cost` (train/configs/ppo.yml: the first
# round's command-level residual with the residual cost and the velocity-step events, on the
# base with reference-jump absorption; docs/LEARNING.md), 25 minutes of wall clock per model,
# one CPU per trial (on a 2-core machine: two rounds, 50 minutes).
#
#   python -m train sweep --config train/configs/sweeps/learning2.yml --out runs/sweeps/learning2
#   python -m train sweep --out runs/sweeps/learning2 --resume       # after an interruption
#   python -m evaluate learning --sweep runs/sweeps/learning2        # issue 14's criteria
name: learning2
base:
  algo: ppo
  env_id: quad_env/RandomTrack-v0
  entry: "quad_env/RandomTrack-v0:residual-cost"
  residual: adaptive
  max_wall_time: 1500
  timesteps: 100000000           # beyond reach: the wall clock ends each run
grid:
  seed: [0, 1, 2]
cpus_per_trial: 1
evaluate:
  tracks: [hover, helix, figure8]
  conditions: [nominal, uncertain, randomized, wind, wind-storm]
  episodes: 10
