# Session 12: the validated residual trained in wind with its gate kept (`residual-wind-gated`
# in train/configs/ppo.yml; learning11's ungated one made the nominal helix 4.6x worse). Seed 0,
# 30 minutes, 1 CPU (beside learning10); the final evaluation flies the trial's best/ model.
#
#   python -m train sweep --config train/configs/sweeps/learning12.yml --out runs/sweeps/learning12
#   python -m train sweep --out runs/sweeps/learning12 --resume       # after an interruption
#   python -m evaluate learning --sweep runs/sweeps/learning12 --best # issue 14's criteria
name: learning12
base:
  algo: ppo
  env_id: quad_env/RandomTrack-v0
  residual: adaptive
  max_wall_time: 1800
  timesteps: 100000000           # beyond reach: the 30-minute wall clock ends each run
grid:
  variant:
    - {entry: "quad_env/RandomTrack-v0:residual-wind-gated"}
  seed: [0]
cpus_per_trial: 1
evaluate:
  tracks: [hover, helix, figure8]
  conditions: [nominal, uncertain, randomized, wind, wind-storm]
  episodes: 10
  best: true
