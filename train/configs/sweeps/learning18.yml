# Session 15: `scratch-tt100-catchup-stop` (the tilt cost counts the stopping tilt), seeds 0
# and 1, against session 14's `scratch-tt100-catchup-tilt` (learning15, learning17). 30 minutes
# per model, 1 CPU per trial (two at a time on 2 cores).
#
#   python -m train sweep --config train/configs/sweeps/learning18.yml --out runs/sweeps/learning18
#   python -m train sweep --out runs/sweeps/learning18 --resume       # after an interruption
name: learning18
base:
  algo: ppo
  env_id: quad_env/RandomTrack-v0
  max_wall_time: 1800
  timesteps: 100000000           # beyond reach: the 30-minute wall clock ends each run
grid:
  variant:
    - {entry: "quad_env/RandomTrack-v0:scratch-tt100-catchup-stop"}
  seed: [0, 1]
cpus_per_trial: 1
evaluate:
  tracks: [hover, helix, figure8]
  conditions: [nominal, uncertain, randomized, wind, wind-storm]
  episodes: 10
