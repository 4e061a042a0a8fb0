# Session 16: seed 1 of learning19's two entries (`scratch-tt100-catchup-stop` and
# `scratch-tt100-catchup-stop-rates`), the same 30-minute budget, 1 CPU per trial.
#
#   python -m train sweep --config train/configs/sweeps/learning20.yml --out runs/sweeps/learning20
#   python -m train sweep --out runs/sweeps/learning20 --resume       # after an interruption
name: learning20
base:
  algo: ppo
  env_id: quad_env/RandomTrack-v0
  max_wall_time: 1800
  timesteps: 100000000           # beyond reach: the 30-minute wall clock ends each run
grid:
  variant:
    - {entry: "quad_env/RandomTrack-v0:scratch-tt100-catchup-stop"}
    - {entry: "quad_env/RandomTrack-v0:scratch-tt100-catchup-stop-rates"}
  seed: [1]
cpus_per_trial: 1
evaluate:
  tracks: [hover, helix, figure8]
  conditions: [nominal, uncertain, randomized, wind, wind-storm]
  episodes: 10
