# Session 12: the `thrust_torque` learner at 100 Hz (the interface through which the adaptive
# controller flies the 51x jump) with the heavy entry's 1 m episode end and no linear position
# term (`scratch-tt100-heavy` in train/configs/ppo.yml; learning8 gave it the 4 m end, which
# kept the `ctbr` learners of learning7 from learning to hover). Seed 0, 30 minutes per
# model, 1 CPU (beside seed 2 of learning11).
#
#   python -m train sweep --config train/configs/sweeps/learning10.yml --out runs/sweeps/learning10
#   python -m train sweep --out runs/sweeps/learning10 --resume       # after an interruption
name: learning10
base:
  algo: ppo
  env_id: quad_env/RandomTrack-v0
  max_wall_time: 1800
  timesteps: 100000000           # beyond reach: the 30-minute wall clock ends each run
grid:
  variant:
    - {entry: "quad_env/RandomTrack-v0:scratch-tt100-heavy"}
  seed: [0]
cpus_per_trial: 1
evaluate:
  tracks: [hover, helix, figure8]
  conditions: [nominal, uncertain, randomized, wind, wind-storm]
  episodes: 10
