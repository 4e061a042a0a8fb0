# Session 16: `scratch-tt100-catchup-stop` (the tilt cost counts the stopping tilt) and
# `scratch-tt100-catchup-stop-rates` (the same, the actor also observing the body rates of the
# last 4 decisions), seed 0 each, run side by side (session 15's learning18 was lost with its
# machine), against session 14's `scratch-tt100-catchup-tilt` (learning15, learning17).
# 30 minutes per model, 1 CPU per trial (two at a time on 2 cores).
#
#   python -m train sweep --config train/configs/sweeps/learning19.yml --out runs/sweeps/learning19
#   python -m train sweep --out runs/sweeps/learning19 --resume       # after an interruption
name: learning19
base:
  algo: ppo
  env_id: quad_env/RandomTrack-v0
  max_wall_time: 1800
  timesteps: 100000000           # beyond reach: the 30-minute wall clock ends each run
grid:
  variant:
    - {entry: "quad_env/RandomTrack-v0:scratch-tt100-catchup-stop"}
    - {entry: "quad_env/RandomTrack-v0:scratch-tt100-catchup-stop-rates"}
  seed: [0]
cpus_per_trial: 1
evaluate:
  tracks: [hover, helix, figure8]
  conditions: [nominal, uncertain, randomized, wind, wind-storm]
  episodes: 10
