# Session 13: learning13's catch-up learner with the paper's kind of jump more often and no
# helix below the ground (`scratch-tt100-catchup-light` in train/configs/ppo.yml: the initial
# inertia 0.7-2x, heavy airframes from the jumps; family helices above 1 m). Seeds 0 and 1,
# 30 minutes per model, 1 CPU per trial (two at a time on 2 cores).
#
#   python -m train sweep --config train/configs/sweeps/learning14.yml --out runs/sweeps/learning14
#   python -m train sweep --out runs/sweeps/learning14 --resume       # after an interruption
name: learning14
base:
  algo: ppo
  env_id: quad_env/RandomTrack-v0
  max_wall_time: 1800
  timesteps: 100000000           # beyond reach: the 30-minute wall clock ends each run
grid:
  variant:
    - {entry: "quad_env/RandomTrack-v0:scratch-tt100-catchup-light"}
  seed: [0, 1]
cpus_per_trial: 1
evaluate:
  tracks: [hover, helix, figure8]
  conditions: [nominal, uncertain, randomized, wind, wind-storm]
  episodes: 10
