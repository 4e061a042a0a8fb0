# Session 11, second round: the heavy airframe often in training and room to recover (episodes
# end at 4 m, a linear position term), with the action history of 4 and of 12 decisions: the
# entries `scratch-ctbr50-heavy4` and `scratch-ctbr50-heavy4-h12` of train/configs/ppo.yml,
# seed 0 of each, 30 minutes per model, 1 CPU per trial (both at once on 2 cores).
#
#   python -m train sweep --config train/configs/sweeps/learning7.yml --out runs/sweeps/learning7
#   python -m train sweep --out runs/sweeps/learning7 --resume       # after an interruption
name: learning7
base:
  algo: ppo
  env_id: quad_env/RandomTrack-v0
  max_wall_time: 1800
  timesteps: 100000000           # beyond reach: the 30-minute wall clock ends each run
grid:
  variant:
    - {entry: "quad_env/RandomTrack-v0:scratch-ctbr50-heavy4"}
    - {entry: "quad_env/RandomTrack-v0:scratch-ctbr50-heavy4-h12"}
  seed: [0]
cpus_per_trial: 1
evaluate:
  tracks: [hover, helix, figure8]
  conditions: [nominal, uncertain, randomized, wind, wind-storm]
  episodes: 10
