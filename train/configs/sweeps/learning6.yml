# Session 11: the from-scratch policy with the heavy airframe often in training (issue 14: every
# earlier from-scratch policy crashes at the paper's 51x inertia jump): the entry
# `scratch-ctbr50-heavy` of train/configs/ppo.yml, 2 seeds, 30 minutes per model, 1 CPU per
# trial. Stopped there (the sweep was started with a second entry, 60 % of the episodes jumping to 20-60x at the step, and seed 2 too):
# both seeds still crashed every paper track with the jump, which led to learning7.yml.
#
#   python -m train sweep --config train/configs/sweeps/learning6.yml --out runs/sweeps/learning6
#   python -m train sweep --out runs/sweeps/learning6 --resume       # after an interruption
name: learning6
base:
  algo: ppo
  env_id: quad_env/RandomTrack-v0
  max_wall_time: 1800
  timesteps: 100000000           # beyond reach: the 30-minute wall clock ends each run
grid:
  seed: [0, 1]
  variant:
    - {entry: "quad_env/RandomTrack-v0:scratch-ctbr50-heavy"}
cpus_per_trial: 1
evaluate:
  tracks: [hover, helix, figure8]
  conditions: [nominal, uncertain, randomized, wind, wind-storm]
  episodes: 10
