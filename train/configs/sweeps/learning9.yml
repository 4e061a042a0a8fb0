# Session 11, fourth round: `scratch-ctbr50-heavy4` with the oracle rate loop (`ctbr_inertia:
# "true"`, the true inertia in the `ctbr` loop: privileged), the entry `scratch-ctbr50-heavy4-oracle`
# of train/configs/ppo.yml, seeds 0 and 1, 30 minutes per model, 1 CPU per trial (both at once).
# An experiment on what the nominal-inertia rate loop costs at the 51x jump, not a shipped model.
# Stopped at 15M steps (about a third of each run): neither seed had learned to hover.
#
#   python -m train sweep --config train/configs/sweeps/learning9.yml --out runs/sweeps/learning9
#   python -m train sweep --out runs/sweeps/learning9 --resume       # after an interruption
name: learning9
base:
  algo: ppo
  env_id: quad_env/RandomTrack-v0
  max_wall_time: 1800
  timesteps: 100000000           # beyond reach: the 30-minute wall clock ends each run
grid:
  variant:
    - {entry: "quad_env/RandomTrack-v0:scratch-ctbr50-heavy4-oracle"}
  seed: [0, 1]
cpus_per_trial: 1
evaluate:
  tracks: [hover, helix, figure8]
  conditions: [nominal, uncertain, randomized, wind, wind-storm]
  episodes: 10
