# Session 16: the oracle experiment `scratch-tt100-catchup-stop-oracle` (the actor reads the
# privileged block too), seeds 0 and 1, the same 30-minute budget as learning19 and learning20.
#
#   python -m train sweep --config train/configs/sweeps/learning21.yml --out runs/sweeps/learning21
#   python -m train sweep --out runs/sweeps/learning21 --resume       # after an interruption
name: learning21
base:
  algo: ppo
  env_id: quad_env/RandomTrack-v0
  max_wall_time: 1800
  timesteps: 100000000           # beyond reach: the 30-minute wall clock ends each run
grid:
  variant:
    - {entry: "quad_env/RandomTrack-v0:scratch-tt100-catchup-stop-oracle"}
  seed: [0, 1]
cpus_per_trial: 1
evaluate:
  tracks: [hover, helix, figure8]
  conditions: [nominal, uncertain, randomized, wind, wind-storm]
  episodes: 10
