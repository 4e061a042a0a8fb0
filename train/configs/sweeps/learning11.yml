# Session 12: the validated residual in wind, ungated (`residual-wind-validated` in
# train/configs/ppo.yml: the gate holds the residual to a correction that fades with the error,
# about 0.27 m of the base's 0.78 m offset left in a 5 m/s wind). Seeds 0, 1 and 2, 30 minutes
# per model, 1 CPU per trial (two at a time on 2 cores); the final evaluation flies each trial's
# best/ model.
#
#   python -m train sweep --config train/configs/sweeps/learning11.yml --out runs/sweeps/learning11
#   python -m train sweep --out runs/sweeps/learning11 --resume       # after an interruption
#   python -m evaluate learning --sweep runs/sweeps/learning11 --best # issue 14's criteria
name: learning11
base:
  algo: ppo
  env_id: quad_env/RandomTrack-v0
  residual: adaptive
  max_wall_time: 1800
  timesteps: 100000000           # beyond reach: the 30-minute wall clock ends each run
grid:
  variant:
    - {entry: "quad_env/RandomTrack-v0:residual-wind-validated"}
  seed: [0, 1, 2]
cpus_per_trial: 1
evaluate:
  tracks: [hover, helix, figure8]
  conditions: [nominal, uncertain, randomized, wind, wind-storm]
  episodes: 10
  best: true
