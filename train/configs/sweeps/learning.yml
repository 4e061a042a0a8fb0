# Issue 14's learned models, 3 training seeds each, 30 minutes of wall clock per model:
# `scratch-ctbr50` (from scratch: ctbr at 50 Hz, preview, action history, asymmetric critic) and
# `residual-command` (a command-level residual on the adaptive controller), the entries of
# train/configs/ppo.yml (their 3e7 steps took ~13 min at 38k steps/s each, two at once, so
# the step budget is raised and the wall clock ends the runs). 6 trials of 1 CPU: on a 2-core machine three rounds of 30 min.
#
#   python -m train sweep --config train/configs/sweeps/learning.yml --out runs/sweeps/learning
#   python -m train sweep --out runs/sweeps/learning --resume       # after an interruption
name: learning
base:
  algo: ppo
  env_id: quad_env/RandomTrack-v0
  max_wall_time: 1800
  timesteps: 100000000           # beyond reach: the 30-minute wall clock ends each run
grid:
  variant:
    - {entry: "quad_env/RandomTrack-v0:scratch-ctbr50"}
    - {entry: "quad_env/RandomTrack-v0:residual-command", residual: adaptive}
  seed: [0, 1, 2]
cpus_per_trial: 1
evaluate:
  tracks: [hover, helix, figure8]
  conditions: [nominal, uncertain, randomized, wind, wind-storm]
  episodes: 10
