# Session 14, second round: the end at 2 m outside the catch-up window, with the tilt cost
# (`scratch-tt100-catchup-tilt-end2`) and without it (`scratch-tt100-catchup-end2`): the
# adaptive controller's own figure8-uncertain flight would end at the 1 m end at 13.0 s.
# Seed 0 of each, 30 minutes per model, 1 CPU per trial (two at a time on 2 cores).
#
#   python -m train sweep --config train/configs/sweeps/learning16.yml --out runs/sweeps/learning16
#   python -m train sweep --out runs/sweeps/learning16 --resume       # after an interruption
name: learning16
base:
  algo: ppo
  env_id: quad_env/RandomTrack-v0
  max_wall_time: 1800
  timesteps: 100000000           # beyond reach: the 30-minute wall clock ends each run
grid:
  variant:
    - {entry: "quad_env/RandomTrack-v0:scratch-tt100-catchup-tilt-end2"}
    - {entry: "quad_env/RandomTrack-v0:scratch-tt100-catchup-end2"}
  seed: [0]
cpus_per_trial: 1
evaluate:
  tracks: [hover, helix, figure8]
  conditions: [nominal, uncertain, randomized, wind, wind-storm]
  episodes: 10
