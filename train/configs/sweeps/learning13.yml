# Session 13: the 100 Hz `thrust_torque` learner of learning10 with room for the catch-up
# after a velocity step (`scratch-tt100-catchup` in train/configs/ppo.yml: the episode end is
# 5 m for the first 3 s after the track's start, then 1 m). Seeds 0 and 1, 30 minutes per
# model, 1 CPU per trial (two at a time on 2 cores).
#
#   python -m train sweep --config train/configs/sweeps/learning13.yml --out runs/sweeps/learning13
#   python -m train sweep --out runs/sweeps/learning13 --resume       # after an interruption
name: learning13
base:
  algo: ppo
  env_id: quad_env/RandomTrack-v0
  max_wall_time: 1800
  timesteps: 100000000           # beyond reach: the 30-minute wall clock ends each run
grid:
  variant:
    - {entry: "quad_env/RandomTrack-v0:scratch-tt100-catchup"}
  seed: [0, 1]
cpus_per_trial: 1
evaluate:
  tracks: [hover, helix, figure8]
  conditions: [nominal, uncertain, randomized, wind, wind-storm]
  episodes: 10
