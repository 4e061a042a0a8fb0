# Issue 14, third round: 3 training seeds of `residual-validated` (train/configs/ppo.yml:
# residual-wide with best/ chosen on the held-out validation set), 12 minutes of wall clock per
# model, one CPU per trial; the final evaluation flies each trial's best/ model.
#
#   python -m train sweep --config train/configs/sweeps/learning5.yml --out runs/sweeps/learning5
#   python -m train sweep --out runs/sweeps/learning5 --resume       # after an interruption
#   python -m evaluate learning --sweep runs/sweeps/learning5 --best # issue 14's criteria
name: learning5
base:
  algo: ppo
  env_id: quad_env/RandomTrack-v0
  entry: "quad_env/RandomTrack-v0:residual-validated"
  residual: adaptive
  max_wall_time: 720
  timesteps: 100000000           # beyond reach: the wall clock ends each run
grid:
  seed: [0, 1, 2]
cpus_per_trial: 1
evaluate:
  tracks: [hover, helix, figure8]
  conditions: [nominal, uncertain, randomized, wind, wind-storm]
  episodes: 10
  best: true
