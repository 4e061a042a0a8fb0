# Session 14: the catch-up learner of learning13 with a tilt cost beyond 30 degrees
# (`scratch-tt100-catchup-tilt` in train/configs/ppo.yml), and the same with the family
# tracks' acceleration capped at 4 m/s^2 (`-gentle`). Seed 0 of each, 30 minutes per model,
# 1 CPU per trial (two at a time on 2 cores).
#
#   python -m train sweep --config train/configs/sweeps/learning15.yml --out runs/sweeps/learning15
#   python -m train sweep --out runs/sweeps/learning15 --resume       # after an interruption
name: learning15
base:
  algo: ppo
  env_id: quad_env/RandomTrack-v0
  max_wall_time: 1800
  timesteps: 100000000           # beyond reach: the 30-minute wall clock ends each run
grid:
  variant:
    - {entry: "quad_env/RandomTrack-v0:scratch-tt100-catchup-tilt"}
    - {entry: "quad_env/RandomTrack-v0:scratch-tt100-catchup-tilt-gentle"}
  seed: [0]
cpus_per_trial: 1
evaluate:
  tracks: [hover, helix, figure8]
  conditions: [nominal, uncertain, randomized, wind, wind-storm]
  episodes: 10
