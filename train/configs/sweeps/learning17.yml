# Session 14, third round: seeds 1 and 2 of `scratch-tt100-catchup-tilt` (learning15 ran
# seed 0; together they are the entry's 3 seeds). 30 minutes per model, 1 CPU per trial (two at
# a time on 2 cores).
#
#   python -m train sweep --config train/configs/sweeps/learning17.yml --out runs/sweeps/learning17
#   python -m train sweep --out runs/sweeps/learning17 --resume       # after an interruption
name: learning17
base:
  algo: ppo
  env_id: quad_env/RandomTrack-v0
  max_wall_time: 1800
  timesteps: 100000000           # beyond reach: the 30-minute wall clock ends each run
grid:
  variant:
    - {entry: "quad_env/RandomTrack-v0:scratch-tt100-catchup-tilt"}
  seed: [1, 2]
cpus_per_trial: 1
evaluate:
  tracks: [hover, helix, figure8]
  conditions: [nominal, uncertain, randomized, wind, wind-storm]
  episodes: 10
