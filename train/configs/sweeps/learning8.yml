# Session 11, third round: the heavy airframe often in training, episodes ending at 4 m, and the
# `thrust_torque` action at 100 and 200 Hz (the adaptive controller flies the 51x jump through
# that interface and crashes through `ctbr`): the entries `scratch-tt100-heavy4` and
# `scratch-tt200-heavy4` of train/configs/ppo.yml, seed 0 of each, 30 minutes per model, 1 CPU
# per trial (both at once on 2 cores).
#
#   python -m train sweep --config train/configs/sweeps/learning8.yml --out runs/sweeps/learning8
#   python -m train sweep --out runs/sweeps/learning8 --resume       # after an interruption
name: learning8
base:
  algo: ppo
  env_id: quad_env/RandomTrack-v0
  max_wall_time: 1800
  timesteps: 100000000           # beyond reach: the 30-minute wall clock ends each run
grid:
  variant:
    - {entry: "quad_env/RandomTrack-v0:scratch-tt100-heavy4"}
    - {entry: "quad_env/RandomTrack-v0:scratch-tt200-heavy4"}
  seed: [0]
cpus_per_trial: 1
evaluate:
  tracks: [hover, helix, figure8]
  conditions: [nominal, uncertain, randomized, wind, wind-storm]
  episodes: 10
