# SAC hyperparameters in rl-zoo3's format (see ppo.yml for the key conventions and the
# `train:` section of settings only `python -m train` knows).

default:
  n_envs: 8
  n_timesteps: !!float 5e5
  policy: MlpPolicy
  normalize: "dict(norm_obs=True, norm_reward=False, clip_obs=10.0)"
  buffer_size: 300000
  learning_starts: 10000
  batch_size: 256
  gamma: 0.99
  tau: 0.005
  train_freq: 1
  gradient_steps: 1
  learning_rate: !!float 3e-4
  ent_coef: auto
  policy_kwargs: "dict(net_arch=[128, 128], log_std_init=-1.0)"

default:residual:
  n_envs: 8
  n_timesteps: !!float 5e5
  policy: MlpPolicy
  normalize: "dict(norm_obs=True, norm_reward=False, clip_obs=10.0)"
  residual_scale: 0.1
  include_estimates: true
  buffer_size: 300000
  learning_starts: 10000
  batch_size: 256
  gamma: 0.99
  tau: 0.005
  train_freq: 1
  gradient_steps: 1
  learning_rate: !!float 3e-4
  ent_coef: auto
  policy_kwargs: "dict(net_arch=[128, 128], log_std_init=-2.0)"

quad_env/RandomTrack-v0:
  n_envs: 8
  n_timesteps: !!float 1e6
  policy: MlpPolicy
  normalize: "dict(norm_obs=True, norm_reward=False, clip_obs=10.0)"
  buffer_size: 300000
  learning_starts: 10000
  batch_size: 256
  gamma: 0.99
  tau: 0.005
  train_freq: 1
  gradient_steps: 1
  learning_rate: !!float 3e-4
  ent_coef: auto
  policy_kwargs: "dict(net_arch=[256, 256], log_std_init=-1.0)"

train:
  quad_env/RandomTrack-v0:
    eval_tracks: [figure8-uncertain, helix-uncertain, hover]
    eval_freq: !!float 2e5
    checkpoint_freq: !!float 1e5

# Fourth round (issue 14): the third round's residual (residual-validated in ppo.yml: command
# level, gate, residual cost, tracks beyond the figure-8's speeds, half of the inertia jumps at
# the velocity step, validation-set selection) with an off-policy learner. The PPO residuals
# degraded on their own training distribution after 4-8M steps with tiny per-update KL, and the
# rare catch-up transients where the base leaves room are a small share of each rollout; SAC
# replays them (a buffer of 1M transitions: the last 83 minutes of flight of the 16 envs) and
# its critics, twin Q on the full observation with the privileged block
# (AsymmetricSACPolicy), see what the actor does not. The actor's mean head starts at zero.
# 16 envs, two gradient steps per vector step (one update per 8 transitions); SB3 flies random
# actions before learning_starts, kept short (a random residual of up to 3 m/s^2 crashes the base).
quad_env/RandomTrack-v0:residual-sac:
  n_envs: 16
  n_timesteps: !!float 1e8
  policy: AsymmetricMlpPolicy
  normalize: "dict(norm_obs=True, norm_reward=False, clip_obs=10.0)"
  residual_level: command
  residual_smoothing: 0.05
  residual_scale: [3.0, 3.0, 3.0, 1.0]
  residual_gate: [0.5, 1.0]
  residual_penalty: 0.1
  include_estimates: true
  env_kwargs:
    obs_options: {preview_steps: 5, preview_dt: 0.1, action_history: 4, privileged: true}
    max_position_error: 10.0
    position_exp_scale: 0.5
    reward_weights: {alive: 1.0, position: 0.5, position_exp: 1.0, position_squared: 1.0, velocity: 0.1, smoothness: 0.05, termination: 100.0}
    track_options: {family_weights: [1.0, 1.0, 2.0], family_speed: [1.0, 8.0], family_acceleration: 8.0, family_start_time: [0.5, 3.0], family_size: [1.0, 10.0], v_max: 4.0, a_max: 6.0}
    randomize: {motor_time_constant: [0.005, 0.04], velocity_offset: 1.0, event_at_start: 0.5}
  eval_env_kwargs:
    obs_options: {preview_steps: 5, preview_dt: 0.1, action_history: 4, privileged: true}
  curriculum: {steps: !!float 1e6, aggressiveness: [0.5, 1.0]}
  eval_tracks: [validation, figure8-uncertain]
  validation_episodes: 32
  eval_freq: !!float 1e5
  checkpoint_freq: !!float 1e5
  buffer_size: 1000000
  learning_starts: 2000
  batch_size: 512
  gamma: 0.995
  tau: 0.005
  train_freq: 1
  gradient_steps: 2
  learning_rate: !!float 3e-4
  ent_coef: auto
  policy_kwargs: "dict(net_arch=[256, 256], log_std_init=-2.0, zero_action_init=True)"
