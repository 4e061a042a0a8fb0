# PPO hyperparameters in rl-zoo3's format: one entry per env id and mode. The same file drives
#   python -m train --algo ppo --env quad_env/RandomTrack-v0 [--residual adaptive]
#   python -m rl_zoo3.train --algo ppo --env quad_env/RandomTrack-v0 --gym-packages quad_env -conf train/configs/ppo.yml
#   "<env id>"            learned from scratch          "<env id>:residual"   residual (--residual BASE)
#   "default" / "default:residual" apply to env ids without an entry of their own.
# n_envs, n_timesteps, policy, normalize and env_kwargs configure the run (as in rl-zoo3); every
# other key of an entry goes to stable_baselines3.PPO(...). Schedules: "lin_<x>" decays linearly
# from x to 0 (rl-zoo3's syntax). Keys only `python -m train` knows (eval_tracks, eval_freq,
# eval_env_kwargs, checkpoint_freq, residual_scale, include_estimates, residual_gate) stay out of
# the entries rl-zoo3 reads (env ids and "default"): they go in the top-level `train:` section,
# under the entry's key; rl-zoo3 reads only its env's entry and never sees that section.
# ":residual" entries are read by `python -m train` only and may hold them inline.

default:
  n_envs: 16
  n_timesteps: !!float 1e6
  policy: MlpPolicy
  normalize: "dict(norm_obs=True, norm_reward=True, clip_obs=10.0)"
  n_steps: 256
  batch_size: 1024
  n_epochs: 10
  gamma: 0.99
  gae_lambda: 0.95
  learning_rate: !!float 3e-4
  clip_range: 0.2
  ent_coef: 0.0
  max_grad_norm: 0.5
  policy_kwargs: "dict(net_arch=dict(pi=[64, 64], vf=[64, 64]), log_std_init=-0.5)"

default:residual:
  n_envs: 16
  n_timesteps: !!float 1e6
  policy: MlpPolicy
  normalize: "dict(norm_obs=True, norm_reward=True, clip_obs=10.0)"
  residual_scale: 0.1
  include_estimates: true
  n_steps: 256
  batch_size: 1024
  n_epochs: 10
  gamma: 0.99
  gae_lambda: 0.95
  learning_rate: !!float 3e-4
  clip_range: 0.2
  ent_coef: 0.0
  max_grad_norm: 0.5
  policy_kwargs: "dict(net_arch=dict(pi=[64, 64], vf=[64, 64]), log_std_init=-1.0)"

# The training env. env_kwargs.randomize keeps the motor time constant in 5-40 ms (the env's
# default; the shipped models were trained with it spelled out).
quad_env/RandomTrack-v0:
  n_envs: 64
  n_timesteps: !!float 2e7
  policy: MlpPolicy
  normalize: "dict(norm_obs=True, norm_reward=True, clip_obs=10.0)"
  env_kwargs: {randomize: {motor_time_constant: [0.005, 0.04]}}
  n_steps: 256
  batch_size: 2048
  n_epochs: 5
  gamma: 0.995
  gae_lambda: 0.95
  learning_rate: lin_3e-4
  clip_range: 0.2
  ent_coef: 0.0
  max_grad_norm: 0.5
  policy_kwargs: "dict(net_arch=dict(pi=[128, 128], vf=[128, 128]), log_std_init=-1.0)"

# The residual on the adaptive controller (the shipped residual-ppo). From short pilots (README,
# "Reinforcement learning"): a 2.5 s horizon (gamma 0.998 at 200 Hz; 0.99 sees 0.5 s, shorter
# than the transients the residual could improve), training starts with velocity errors
# (velocity_offset, up to 3 m/s per axis, at random inertia: like the figure-8 and helix
# starts), and the error gate, which fades the residual out within ~0.5 m / 1 m/s of the
# reference so that a learned bias cannot degrade steady tracking (ungated residuals doubled
# the helix MSE and held a 0.26 m hover offset). Full torque authority (scale 1 on roll and
# pitch) learned faster at first but drifted worse than the base within 10M steps.
quad_env/RandomTrack-v0:residual:
  n_envs: 64
  n_timesteps: !!float 2e7
  policy: MlpPolicy
  normalize: "dict(norm_obs=True, norm_reward=True, clip_obs=10.0)"
  env_kwargs: {randomize: {motor_time_constant: [0.005, 0.04], velocity_offset: 3.0}}
  residual_scale: 0.3
  residual_gate: [0.5, 1.0]
  include_estimates: true
  eval_tracks: [figure8-uncertain, figure8-randomized, helix-uncertain, hover]
  eval_freq: !!float 1e6
  checkpoint_freq: !!float 5e5
  n_steps: 256
  batch_size: 2048
  n_epochs: 5
  gamma: 0.998
  gae_lambda: 0.98
  learning_rate: lin_1e-4
  clip_range: 0.2
  ent_coef: 0.0
  max_grad_norm: 0.5
  policy_kwargs: "dict(net_arch=dict(pi=[64, 64], vf=[128, 128]), log_std_init=-1.5)"

# Settings of `python -m train` for the entries above that rl-zoo3 also reads.
train:
  quad_env/RandomTrack-v0:
    eval_tracks: [hover, helix-uncertain, figure8-uncertain]
    eval_freq: !!float 1e6
    checkpoint_freq: !!float 5e5
# Issue 14 infrastructure (not yet the shipped models; select with --entry KEY). The training
# distribution covers the evaluation: track families (random smooth, helices, figure-8s with
# random size, direction, start time and peak speeds of 1-8 m/s, beyond the figure-8's 6.3 m/s,
# each starting with its velocity step), randomized mass and inertia with mid-flight jumps and
# ramps, motor lag 5-40 ms, the IMU. The actor sees 5 reference points ahead in the body frame
# (0.1 s apart) and its last 4 actions; the critic also sees the privileged block (true
# parameters, time to the next event; AsymmetricMlpPolicy). 1024 envs x 64 steps = 65k samples
# per update, 3 epochs of 2 minibatches of 32k, a 64x64 actor and a 128x128 critic: sized for
# throughput on 2 cores (python -m train.bench --entries: 18-40k env steps/s against 6-8k for
# the shipped entry, alternately on the loaded machine; with 5 epochs, 16k minibatches and
# 128x128/256x256 nets the update took 80 % of the time and PPO saw 5-8k). The curriculum ramps the track aggressiveness 0.3 -> 1 and the smoothness weight
# over the first 10M steps (train.callbacks.CurriculumCallback).

# From scratch: collective thrust + body rates (ctbr) at 50 Hz decisions (action_repeat 4 over
# the 200 Hz control period / 1 kHz physics), bounded tracking reward exp(-|e_p|/0.5 m), episode
# end at 1 m of tracking error.
quad_env/RandomTrack-v0:scratch-ctbr50: &scratch_ctbr50
  n_envs: 1024
  n_timesteps: !!float 3e7
  policy: AsymmetricMlpPolicy
  normalize: "dict(norm_obs=True, norm_reward=True, clip_obs=10.0)"
  env_kwargs:
    action_type: ctbr
    action_repeat: 4
    obs_options: {preview_steps: 5, preview_dt: 0.1, action_history: 4, privileged: true}
    max_position_error: 1.0
    position_exp_scale: 0.5
    reward_weights: {alive: 0.5, position: 0.0, position_exp: 1.0, velocity: 0.05, smoothness: 0.05, termination: 50.0}
    track_options: {family_weights: [1.0, 1.0, 2.0], family_speed: [1.0, 8.0], family_acceleration: 8.0, family_start_time: [0.5, 3.0], family_size: [1.0, 10.0], v_max: 4.0, a_max: 6.0}
    randomize: {motor_time_constant: [0.005, 0.04], velocity_offset: 0.5}
  eval_env_kwargs:
    action_type: ctbr
    action_repeat: 4
    obs_options: {preview_steps: 5, preview_dt: 0.1, action_history: 4, privileged: true}
  curriculum: {steps: !!float 1e7, aggressiveness: [0.3, 1.0], reward_weights: {smoothness: [0.05, 0.5]}}
  eval_tracks: [hover, helix, figure8, figure8-uncertain, helix-uncertain]
  eval_freq: !!float 2e6
  checkpoint_freq: !!float 2e6
  n_steps: 64
  batch_size: 32768
  n_epochs: 3
  gamma: 0.99
  gae_lambda: 0.95
  learning_rate: lin_3e-4
  clip_range: 0.2
  ent_coef: 0.0
  max_grad_norm: 0.5
  policy_kwargs: "dict(net_arch=dict(pi=[64, 64], vf=[128, 128]), log_std_init=-1.0)"

# From scratch, smooth (session 10): scratch-ctbr50 with the smoothness weight ramped to 2
# (not 0.5) over the first 10M steps and half of the mid-flight mass/inertia changes at the
# track's velocity step; best/ chosen on the held-out validation set. A 25-minute pilot (seed
# 0, two runs at once) hovered without the limit cycle of the shipped ppo (scratch-ctbr50 seed
# 0, re-flown: torque sign flips at 24 % of the decisions against 100 %, mean |a_t - a_(t-1)|
# 0.039 against 0.34, RMS torque 1.5 against 7.4 mN m); with the weight kept at 0.5 the same
# change of events did not remove it. 3 seeds: docs/LEARNING.md, "Session 10".
quad_env/RandomTrack-v0:scratch-ctbr50-smooth: &scratch_ctbr50_smooth
  <<: *scratch_ctbr50
  env_kwargs:
    action_type: ctbr
    action_repeat: 4
    obs_options: {preview_steps: 5, preview_dt: 0.1, action_history: 4, privileged: true}
    max_position_error: 1.0
    position_exp_scale: 0.5
    reward_weights: {alive: 0.5, position: 0.0, position_exp: 1.0, velocity: 0.05, smoothness: 0.05, termination: 50.0}
    track_options: {family_weights: [1.0, 1.0, 2.0], family_speed: [1.0, 8.0], family_acceleration: 8.0, family_start_time: [0.5, 3.0], family_size: [1.0, 10.0], v_max: 4.0, a_max: 6.0}
    randomize: {motor_time_constant: [0.005, 0.04], velocity_offset: 0.5, event_at_start: 0.5}
  curriculum: {steps: !!float 1e7, aggressiveness: [0.3, 1.0], reward_weights: {smoothness: [0.05, 2.0]}}
  eval_tracks: [validation, hover, helix-uncertain, figure8-uncertain]
  eval_freq: !!float 5e6
  checkpoint_freq: !!float 5e6

# The smooth entry with the heavy airframe often: every smooth-entry policy crashes at the
# paper's 51x inertia jump, which its training distribution gives about 1 % of the episodes at a
# velocity step. Here 70 % of the episodes have a mid-flight change, 70 % of those a jump,
# 70 % of those at the track's velocity step, its new inertia 10-60x (log-uniform): about a
# third of the episodes jump to a 10-60x airframe at the velocity step.
quad_env/RandomTrack-v0:scratch-ctbr50-heavy:
  <<: *scratch_ctbr50_smooth
  env_kwargs: &heavy_env
    action_type: ctbr
    action_repeat: 4
    obs_options: {preview_steps: 5, preview_dt: 0.1, action_history: 4, privileged: true}
    max_position_error: 1.0
    position_exp_scale: 0.5
    reward_weights: {alive: 0.5, position: 0.0, position_exp: 1.0, velocity: 0.05, smoothness: 0.05, termination: 50.0}
    track_options: {family_weights: [1.0, 1.0, 2.0], family_speed: [1.0, 8.0], family_acceleration: 8.0, family_start_time: [0.5, 3.0], family_size: [1.0, 10.0], v_max: 4.0, a_max: 6.0}
    randomize: {motor_time_constant: [0.005, 0.04], velocity_offset: 0.5, event_probability: 0.7, event_jump_probability: 0.7, event_at_start: 0.7, event_inertia: [10.0, 60.0]}

# The heavy entry with room to recover (session 11): with episodes ending at 1 m of error, a
# 51x jump at a 5 m/s velocity step ends every such episode (the adaptive controller's own
# catch-up reaches 3.2 m), so the policy never flies a recovery; the 2-seed pilot of
# `scratch-ctbr50-heavy` still crashed every paper track with the jump. Here episodes end at 4 m
# and a linear position term (0.1 per m) keeps a gradient where exp(-|e| / 0.5) has none.
quad_env/RandomTrack-v0:scratch-ctbr50-heavy4: &scratch_ctbr50_heavy4
  <<: *scratch_ctbr50_smooth
  env_kwargs: &heavy4_env
    action_type: ctbr
    action_repeat: 4
    obs_options: {preview_steps: 5, preview_dt: 0.1, action_history: 4, privileged: true}
    max_position_error: 4.0
    position_exp_scale: 0.5
    reward_weights: {alive: 0.5, position: 0.1, position_exp: 1.0, velocity: 0.05, smoothness: 0.05, termination: 50.0}
    track_options: {family_weights: [1.0, 1.0, 2.0], family_speed: [1.0, 8.0], family_acceleration: 8.0, family_start_time: [0.5, 3.0], family_size: [1.0, 10.0], v_max: 4.0, a_max: 6.0}
    randomize: {motor_time_constant: [0.005, 0.04], velocity_offset: 0.5, event_probability: 0.7, event_jump_probability: 0.7, event_at_start: 0.7, event_inertia: [10.0, 60.0]}

# ... and a longer action history (12 decisions, 0.24 s) to tell the heavy airframe from the
# light one by its response.
quad_env/RandomTrack-v0:scratch-ctbr50-heavy4-h12:
  <<: *scratch_ctbr50_heavy4
  env_kwargs:
    <<: *heavy4_env
    obs_options: &h12_obs {preview_steps: 5, preview_dt: 0.1, action_history: 12, privileged: true}
  eval_env_kwargs:
    action_type: ctbr
    action_repeat: 4
    obs_options: *h12_obs

# heavy4 with the oracle rate loop (session 11): `ctbr_inertia: "true"` gives the `ctbr` rate loop
# the true inertia in force, so its response does not slow down 51x at the jump (until the
# rotors saturate). Privileged: an experiment on what the nominal-inertia loop costs, not a
# model to compare with the adaptive controller as equals.
quad_env/RandomTrack-v0:scratch-ctbr50-heavy4-oracle:
  <<: *scratch_ctbr50_heavy4
  env_kwargs:
    <<: *heavy4_env
    ctbr_inertia: "true"
  eval_env_kwargs:
    action_type: ctbr
    action_repeat: 4
    ctbr_inertia: "true"
    obs_options: {preview_steps: 5, preview_dt: 0.1, action_history: 4, privileged: true}

# heavy4 with the collective thrust and body torques as the action (session 11): the adaptive
# controller flies the 51x jump through the `thrust_torque` interface but crashes through `ctbr`
# (nominal or true inertia in the rate loop), so the `ctbr` policies may be held back by their
# interface. Decisions at 100 Hz (action_repeat 2) and 200 Hz (1); the smoothness weight ramps
# to 0.5 (scratch-ctbr50's), not 2: a torque action must change fast to hold the attitude.
quad_env/RandomTrack-v0:scratch-tt100-heavy4:
  <<: *scratch_ctbr50_heavy4
  env_kwargs:
    <<: *heavy4_env
    action_type: thrust_torque
    action_repeat: 2
  eval_env_kwargs:
    action_type: thrust_torque
    action_repeat: 2
    obs_options: {preview_steps: 5, preview_dt: 0.1, action_history: 4, privileged: true}
  curriculum: {steps: !!float 1e7, aggressiveness: [0.3, 1.0], reward_weights: {smoothness: [0.05, 0.5]}}

# The same with the heavy entry's 1 m episode end and no linear position term (session 12):
# learning8 gave the `thrust_torque` learner the 4 m end, with which the `ctbr` learners of
# learning7 never learned to hover; the 1 m end is the setting under which the `ctbr` learner
# flew the nominal tracks (learning6). Seeds 0 and 1 fly helix-uncertain through the 51x jump
# (0/20 crashed) and crash every figure8-uncertain flight (docs/LEARNING.md, "Session 12").
quad_env/RandomTrack-v0:scratch-tt100-heavy:
  <<: *scratch_ctbr50_heavy4
  env_kwargs:
    <<: *heavy_env
    action_type: thrust_torque
    action_repeat: 2
  eval_env_kwargs:
    action_type: thrust_torque
    action_repeat: 2
    obs_options: {preview_steps: 5, preview_dt: 0.1, action_history: 4, privileged: true}
  curriculum: {steps: !!float 1e7, aggressiveness: [0.3, 1.0], reward_weights: {smoothness: [0.05, 0.5]}}

# ... and room for the catch-up after a velocity step (session 13): every figure8-uncertain
# flight of scratch-tt100-heavy crashes right at the 5.6 m/s step with the 51x jump (the
# training-time evaluation's reward there is that of the 10 s hover before it). Behind a
# 5.6 m/s step a vehicle falls ~2.8 m back before its first half second is out; the adaptive
# controller's own catch-up on figure8-uncertain peaks at 3.4 m (t = 11 s) and is back under
# 1 m at 12.1 s. In its own training env (`python -m evaluate.episode_ends RUN`: 512
# episodes at the final aggressiveness), learning10's seed-0 model ended 80 % of the 127
# episodes with a 4-6 m/s step by the 1 m bound (median 1.15 s after the step; 7 of the 9 with a
# light-to-heavy jump at it, 1.5 s) and 88 % above 6 m/s (0.52 s): the catch-up is cut short
# before it can be learned. Here the end is 5 m for the first 3 s after the track's start
# (`catch_up_error`, `catch_up_time`), then 1 m again.
quad_env/RandomTrack-v0:scratch-tt100-catchup: &scratch_tt100_catchup
  <<: *scratch_ctbr50_heavy4
  env_kwargs: &catchup_env
    <<: *heavy_env
    action_type: thrust_torque
    action_repeat: 2
    catch_up_error: 5.0
    catch_up_time: 3.0
  eval_env_kwargs:
    action_type: thrust_torque
    action_repeat: 2
    obs_options: {preview_steps: 5, preview_dt: 0.1, action_history: 4, privileged: true}
  curriculum: {steps: !!float 1e7, aggressiveness: [0.3, 1.0], reward_weights: {smoothness: [0.05, 0.5]}}

# ... with the paper's kind of jump more often and no helix below the ground (session 13).
# learning13's models crash every figure8-uncertain flight into the ground 2.3-3.8 s after the
# step (helix-uncertain: 0/20 crashed). Two things in the heavy entries' distribution: the
# initial inertia is drawn over 0.7-60x (log-uniform), so three quarters of the episodes start
# heavy and a light airframe jumping to a heavy one at a 4-6 m/s step (the paper's case) is 9
# of 512 episodes (`python -m evaluate.episode_ends`); and a third of the family helices
# (descending by twice their vertical semi-axis from 4 m) go below the ground. Here the
# initial inertia is 0.7-2x (heavy airframes come from the jumps: about a third of the
# episodes at the velocity step) and the helices stay above 1 m (`family_min_altitude`).
quad_env/RandomTrack-v0:scratch-tt100-catchup-light:
  <<: *scratch_ctbr50_heavy4
  env_kwargs:
    action_type: thrust_torque
    action_repeat: 2
    obs_options: {preview_steps: 5, preview_dt: 0.1, action_history: 4, privileged: true}
    max_position_error: 1.0
    catch_up_error: 5.0
    catch_up_time: 3.0
    position_exp_scale: 0.5
    reward_weights: {alive: 0.5, position: 0.0, position_exp: 1.0, velocity: 0.05, smoothness: 0.05, termination: 50.0}
    track_options: {family_weights: [1.0, 1.0, 2.0], family_speed: [1.0, 8.0], family_acceleration: 8.0, family_start_time: [0.5, 3.0], family_size: [1.0, 10.0], v_max: 4.0, a_max: 6.0, family_min_altitude: 1.0}
    randomize: {motor_time_constant: [0.005, 0.04], velocity_offset: 0.5, inertia: [0.7, 2.0], event_probability: 0.7, event_jump_probability: 0.7, event_at_start: 0.7, event_inertia: [10.0, 60.0]}
  eval_env_kwargs:
    action_type: thrust_torque
    action_repeat: 2
    obs_options: {preview_steps: 5, preview_dt: 0.1, action_history: 4, privileged: true}
  curriculum: {steps: !!float 1e7, aggressiveness: [0.3, 1.0], reward_weights: {smoothness: [0.05, 0.5]}}

quad_env/RandomTrack-v0:scratch-tt200-heavy4:
  <<: *scratch_ctbr50_heavy4
  env_kwargs:
    <<: *heavy4_env
    action_type: thrust_torque
    action_repeat: 1
  eval_env_kwargs:
    action_type: thrust_torque
    action_repeat: 1
    obs_options: {preview_steps: 5, preview_dt: 0.1, action_history: 4, privileged: true}
  curriculum: {steps: !!float 1e7, aggressiveness: [0.3, 1.0], reward_weights: {smoothness: [0.05, 0.5]}}

# Residual at the command level on the adaptive controller (--residual adaptive): the residual
# shifts the base's reference acceleration (up to 3 m/s^2 per axis) and yaw rate (1 rad/s)
# before its attitude loop and allocation, so the base's saturation logic realizes it; the
# action head starts at zero (the base exactly); the gate fades it out on the reference (the
# preview gate, [0.5, 1.0, 1], which opens 0.5 s before a velocity step, did worse in an 8-minute
# pilot: figure8-uncertain 0.328 and helix-uncertain 0.0056 m^2 at 5M steps against 0.306 and
# 0.0030 with this gate, seed 9, both beside the sweep on the loaded machine). 200 Hz
# decisions (the base runs every control period); the residual is low-passed (0.05 s: the
# adaptive base crashes after the inertia jump under white noise of 0.09 m/s^2 on its reference
# acceleration, as the first pilot's exploring residual made it, but not under the filtered
# noise). Rewards: the MSE-aligned squared error plus
# the bounded term; episodes end at 3 m of error (the base's transients stay inside).
quad_env/RandomTrack-v0:residual-command: &residual_command
  n_envs: 1024
  n_timesteps: !!float 3e7
  policy: AsymmetricMlpPolicy
  normalize: "dict(norm_obs=True, norm_reward=True, clip_obs=10.0)"
  residual_level: command
  residual_smoothing: 0.05
  residual_scale: [3.0, 3.0, 3.0, 1.0]
  residual_gate: [0.5, 1.0]
  include_estimates: true
  env_kwargs:
    obs_options: {preview_steps: 5, preview_dt: 0.1, action_history: 4, privileged: true}
    max_position_error: 3.0
    position_exp_scale: 0.5
    reward_weights: {alive: 1.0, position: 0.5, position_exp: 1.0, position_squared: 1.0, velocity: 0.1, smoothness: 0.05, termination: 100.0}
    track_options: {family_weights: [1.0, 1.0, 2.0], family_speed: [1.0, 8.0], family_acceleration: 8.0, family_start_time: [0.5, 3.0], family_size: [1.0, 10.0], v_max: 4.0, a_max: 6.0}
    randomize: {motor_time_constant: [0.005, 0.04], velocity_offset: 1.0}
  eval_env_kwargs:
    obs_options: {preview_steps: 5, preview_dt: 0.1, action_history: 4, privileged: true}
  curriculum: {steps: !!float 1e7, aggressiveness: [0.5, 1.0]}
  eval_tracks: [figure8-uncertain, figure8-randomized, helix-uncertain, hover]
  eval_freq: !!float 2e6
  checkpoint_freq: !!float 2e6
  n_steps: 64
  batch_size: 32768
  n_epochs: 3
  gamma: 0.995
  gae_lambda: 0.95
  learning_rate: lin_1e-4
  clip_range: 0.2
  ent_coef: 0.0
  max_grad_norm: 0.5
  policy_kwargs: "dict(net_arch=dict(pi=[64, 64], vf=[128, 128]), log_std_init=-1.5, zero_action_init=True)"

# The residual of the second round (issue 14), against the first round's measured failures
# (docs/LEARNING.md), on the base with reference-jump absorption (policies/README.md: the first
# base wound m_hat down to its bound in the figure-8's transient, after which a constant
# 0.6 m/s^2 on its reference acceleration crashed it; with the absorption it flies the same
# within 1 %):
# - the residual cost -0.1 |a_res|^2 of the raw output (policies/residual.py, "Residual cost"):
#   where the gate is closed the residual has no effect on the return, the policy gradient there
#   is noise, and the first models' output random-walked to a constant (0.13, 0.31, -0.47, 0) on
#   the nominal helix's reference, 1.4 m/s^2 once the gate opened, with which the vehicle ran
#   away from the reference (0.68 m^2 against the base's 0.0023);
# - half of the mid-flight mass/inertia changes at the track's velocity step
#   (randomize.event_at_start; the paper's uncertain scenarios put the 51x inertia jump there).
quad_env/RandomTrack-v0:residual-cost: &residual_cost
  <<: *residual_command
  residual_penalty: 0.1
  env_kwargs:
    obs_options: {preview_steps: 5, preview_dt: 0.1, action_history: 4, privileged: true}
    max_position_error: 3.0
    position_exp_scale: 0.5
    reward_weights: {alive: 1.0, position: 0.5, position_exp: 1.0, position_squared: 1.0, velocity: 0.1, smoothness: 0.05, termination: 100.0}
    track_options: {family_weights: [1.0, 1.0, 2.0], family_speed: [1.0, 8.0], family_acceleration: 8.0, family_start_time: [0.5, 3.0], family_size: [1.0, 10.0], v_max: 4.0, a_max: 6.0}
    randomize: {motor_time_constant: [0.005, 0.04], velocity_offset: 1.0, event_at_start: 0.5}

# The same in wind: the Mambo's aerodynamics with a per-episode scale (0: none, as on the
# paper's tracks) and a random wind of 0-8 m/s mean with Dryden turbulence (the first models
# never saw wind), both ramped with the curriculum's aggressiveness (0.5 -> 1).
quad_env/RandomTrack-v0:residual-wind:
  <<: *residual_command
  residual_penalty: 0.1
  env_kwargs:
    params: mambo-aero
    obs_options: {preview_steps: 5, preview_dt: 0.1, action_history: 4, privileged: true}
    max_position_error: 3.0
    position_exp_scale: 0.5
    reward_weights: {alive: 1.0, position: 0.5, position_exp: 1.0, position_squared: 1.0, velocity: 0.1, smoothness: 0.05, termination: 100.0}
    track_options: {family_weights: [1.0, 1.0, 2.0], family_speed: [1.0, 8.0], family_acceleration: 8.0, family_start_time: [0.5, 3.0], family_size: [1.0, 10.0], v_max: 4.0, a_max: 6.0}
    randomize: {motor_time_constant: [0.005, 0.04], velocity_offset: 1.0, event_at_start: 0.5, aero_scale: [0.0, 1.5], wind: [0.0, 8.0]}

# residual-cost with the track aggressiveness capped at 0.75 (peak speeds up to 6.25 m/s, the
# figure-8's 6.3; accelerations up to 6 m/s^2): both residual-cost seeds (and both first-round
# residuals, and the first-round scratch models) were at or near their base until the
# curriculum reached full aggressiveness at 10M steps and degraded from 11-12M on, crashing the
# base on figure8-uncertain and helix-uncertain, where it does not crash alone.
quad_env/RandomTrack-v0:residual-capped:
  <<: *residual_cost
  curriculum: {steps: !!float 1e7, aggressiveness: [0.5, 0.75]}

# residual-cost with episodes ending at 10 m of error instead of 3 (the env's default), the
# termination cost 100 as before. At 3 m the training distribution's velocity steps (up to 8 m/s)
# end most of the base's own episodes in their catch-up (the base alone peaks at 3.4 m on the
# paper's figure-8): the mean training return rose from -730 to +1400 while the residual learned
# to keep every catch-up inside 3 m, and from 11-12M steps on that residual crashed the base on
# figure8-uncertain and helix-uncertain (residual-cost and residual-capped alike).
quad_env/RandomTrack-v0:residual-wide:
  <<: *residual_cost
  env_kwargs:
    obs_options: {preview_steps: 5, preview_dt: 0.1, action_history: 4, privileged: true}
    max_position_error: 10.0
    position_exp_scale: 0.5
    reward_weights: {alive: 1.0, position: 0.5, position_exp: 1.0, position_squared: 1.0, velocity: 0.1, smoothness: 0.05, termination: 100.0}
    track_options: {family_weights: [1.0, 1.0, 2.0], family_speed: [1.0, 8.0], family_acceleration: 8.0, family_start_time: [0.5, 3.0], family_size: [1.0, 10.0], v_max: 4.0, a_max: 6.0}
    randomize: {motor_time_constant: [0.005, 0.04], velocity_offset: 1.0, event_at_start: 0.5}

# Third round (issue 14): residual-wide with its checkpoint chosen on a held-out validation set
# (the "validation" eval track: the training distribution at full aggressiveness on 32 seeds of
# its own, the same episodes at every evaluation; train.run._eval_spec), never on a paper
# track. Both second-round residual-wide seeds were at or near the base for 10-22M steps and
# then degraded; the final model is what the sweep shipped. Here best/ is the model to ship.
# figure8-uncertain is flown beside it only to draw the curve (it selects nothing).
quad_env/RandomTrack-v0:residual-validated: &residual_validated
  <<: *residual_cost
  env_kwargs:
    obs_options: {preview_steps: 5, preview_dt: 0.1, action_history: 4, privileged: true}
    max_position_error: 10.0
    position_exp_scale: 0.5
    reward_weights: {alive: 1.0, position: 0.5, position_exp: 1.0, position_squared: 1.0, velocity: 0.1, smoothness: 0.05, termination: 100.0}
    track_options: {family_weights: [1.0, 1.0, 2.0], family_speed: [1.0, 8.0], family_acceleration: 8.0, family_start_time: [0.5, 3.0], family_size: [1.0, 10.0], v_max: 4.0, a_max: 6.0}
    randomize: {motor_time_constant: [0.005, 0.04], velocity_offset: 1.0, event_at_start: 0.5}
  eval_tracks: [validation, figure8-uncertain]
  validation_episodes: 32
  eval_freq: !!float 2e6

# Third-round pilots against the drift that the validation set shows in residual-validated
# (both seeds at their best at 4-8M steps, then worse on the validation set itself, i.e. on the
# training distribution at full aggressiveness, with approx_kl 1e-4..4e-4 and clip fraction 0
# per update: many small steps that add up): four times the samples per update (262k, as
# SimpleFlight), or a five times smaller step.
quad_env/RandomTrack-v0:residual-big-batch:
  <<: *residual_validated
  n_steps: 256
  batch_size: 65536
quad_env/RandomTrack-v0:residual-slow:
  <<: *residual_validated
  learning_rate: !!float 2e-5
# The small-step pilot degraded on the validation set sooner than the default step (34.5 against
# 22.0 at 10M steps, seed 0), which a drift of the policy's own steps does not explain; a drift of
# the observation normalization, which the policy must keep following, does (the curriculum moves
# the statistics for its first 10M steps). These pilots freeze the statistics after 1M steps.
quad_env/RandomTrack-v0:residual-frozen-norm:
  <<: *residual_validated
  normalize_freeze: !!float 1e6
quad_env/RandomTrack-v0:residual-frozen-norm-slow:
  <<: *residual_validated
  normalize_freeze: !!float 1e6
  learning_rate: !!float 2e-5

# The validated residual in wind, without the gate (session 12). The gate g = min(1, |e_p| / 0.5
# + |e_v| / 1) fades the residual out near the reference, so its correction shrinks with the
# error and cannot remove a steady offset. A mean wind of 5 m/s takes about 2.5 m/s^2 against the
# Mambo's drag (parasitic 0.11 N and rotor drag 0.05 N at hover speed, on 0.063 kg); the base,
# with no integral action in x and y, hovers 0.78 m downwind in it (flown: Hover-v0, mambo-aero,
# constant 5 m/s; 0.56 m at 4 m/s, the "gusty" mean). Its position loop's stiffness is about
# 3.1 m/s^2 per m, so a gated residual at the 3 m/s^2 scale holds 3.1 e + 3 min(1, e / 0.5) =
# 2.5 at e = 0.27 m; an ungated one can remove the offset.
# Here the residual is ungated and trained with the aerodynamics and a 0-8 m/s wind (the
# `residual-wind` pilot's distribution, ramped with the curriculum) and chosen on the validation
# set, which then has wind too.
quad_env/RandomTrack-v0:residual-wind-validated:
  <<: *residual_validated
  residual_gate: null
  env_kwargs: &wind_validated_env
    params: mambo-aero
    obs_options: {preview_steps: 5, preview_dt: 0.1, action_history: 4, privileged: true}
    max_position_error: 10.0
    position_exp_scale: 0.5
    reward_weights: {alive: 1.0, position: 0.5, position_exp: 1.0, position_squared: 1.0, velocity: 0.1, smoothness: 0.05, termination: 100.0}
    track_options: {family_weights: [1.0, 1.0, 2.0], family_speed: [1.0, 8.0], family_acceleration: 8.0, family_start_time: [0.5, 3.0], family_size: [1.0, 10.0], v_max: 4.0, a_max: 6.0}
    randomize: {motor_time_constant: [0.005, 0.04], velocity_offset: 1.0, event_at_start: 0.5, aero_scale: [0.0, 1.5], wind: [0.0, 8.0]}

# The same with the gate kept (session 12): the ungated residual-wind-validated made the nominal
# helix 4.6x worse (seeds 0 and 1, best/ models: a steady bias where the gate would have held it
# at zero), so here the residual keeps residual-validated's gate and is trained in the same wind;
# the gate still lets it take about two thirds of the base's steady wind offset.
quad_env/RandomTrack-v0:residual-wind-gated:
  <<: *residual_validated
  env_kwargs: *wind_validated_env

# The catch-up entry with a tilt cost (session 14). learning13's models fly the nominal
# figure-8 and its step but crash every figure8-uncertain flight into the ground 2.3-3.8 s after
# the step: they tilt harder than the adaptive controller's 30-degree limit, and after the 51x
# jump (roll acceleration about 9 rad/s^2 instead of 485) such a tilt cannot be taken back
# before the vehicle has lost its 4 m of altitude. `tilt` costs 1 per rad beyond 30 degrees
# (a 45-degree tilt: 0.26 per decision against up to 1.5 of alive and tracking). The session-14
# entries take the catch-up entry's evaluation keywords and curriculum as they are.
quad_env/RandomTrack-v0:scratch-tt100-catchup-tilt:
  <<: *scratch_tt100_catchup
  env_kwargs: &catchup_tilt_env
    <<: *catchup_env
    reward_weights: {alive: 0.5, position: 0.0, position_exp: 1.0, velocity: 0.05, smoothness: 0.05, termination: 50.0, tilt: 1.0}

# ... and training steps the reference controller can fly: the family tracks' acceleration
# capped at 4 m/s^2 (the paper's figure-8 asks for up to 3.98; the heavy entries' 8 m/s^2
# asks for tilts near 40 degrees).
quad_env/RandomTrack-v0:scratch-tt100-catchup-tilt-gentle:
  <<: *scratch_tt100_catchup
  env_kwargs:
    <<: *catchup_tilt_env
    track_options: {family_weights: [1.0, 1.0, 2.0], family_speed: [1.0, 8.0], family_acceleration: 4.0, family_start_time: [0.5, 3.0], family_size: [1.0, 10.0], v_max: 4.0, a_max: 6.0}

# ... with the end at 2 m outside the catch-up window (session 14). With the 1 m end the
# adaptive controller's own figure8-uncertain flight would end at 13.0 s, the window's close
# (its error is 1.42 m then and peaks at 1.63-1.70 m later), so the training episodes reward a
# catch-up harder than the one the reference controller flies; at 2 m it flies all 50 s.
quad_env/RandomTrack-v0:scratch-tt100-catchup-tilt-end2:
  <<: *scratch_tt100_catchup
  env_kwargs:
    <<: *catchup_tilt_env
    max_position_error: 2.0

# ... the same without the tilt cost.
quad_env/RandomTrack-v0:scratch-tt100-catchup-end2:
  <<: *scratch_tt100_catchup
  env_kwargs:
    <<: *catchup_env
    max_position_error: 2.0

# Session 15: the tilt cost counts the tilt the vehicle will reach before its rotors can stop
# the roll and pitch rate (`tilt_cost_stopping`: tilt + J w_t^2 / (2 tau_max) while the tilt
# grows, true inertia). Session 13's shipped model builds up a 3 rad/s roll rate after the
# figure8-uncertain jump, which the 51x airframe (9.5 rad/s^2) needs 0.47 rad to stop: the
# plain tilt cost charges for that only once the overshoot has happened.
quad_env/RandomTrack-v0:scratch-tt100-catchup-stop:
  <<: *scratch_tt100_catchup
  env_kwargs:
    <<: *catchup_tilt_env
    tilt_cost_stopping: true

# ... and the observed body rates of the last 4 decisions (`rate_history`, session 16). The
# actor sees the current rates and its past actions but not the rates those actions gave, so a
# memoryless MLP cannot measure the angular acceleration per unit torque, that is the inertia
# (0.7-60x). The shipped model (session 14's -tilt seed 0) re-flown on figure8-uncertain
# rolls and pitches with a growing ~1.2 s oscillation after the jump (tilt peaks 30, 25, 42,
# 64 degrees, rotors saturated from 12.2 s, down at 15 s): an attitude gain right for the
# light airframe and too high for the heavy one. With 4 past rates the finite differences
# show it (DATT's adaptation from history).
quad_env/RandomTrack-v0:scratch-tt100-catchup-stop-rates:
  <<: *scratch_tt100_catchup
  env_kwargs:
    <<: *catchup_tilt_env
    tilt_cost_stopping: true
    obs_options: &rates_obs {preview_steps: 5, preview_dt: 0.1, action_history: 4, rate_history: 4, privileged: true}
  eval_env_kwargs:
    action_type: thrust_torque
    action_repeat: 2
    obs_options: *rates_obs

# An oracle experiment, not a model to compare with the adaptive controller as equals
# (session 16): `-stop` with the actor reading the whole observation, the privileged block
# included (`privileged=None`: the true mass and inertia ratios, the motor lag, the wind and
# the time to the next parameter event). Does a policy that is told the inertia fly
# figure8-uncertain? If it does, an inertia estimate for the actor is what the other entries
# miss; if not, the rest of the training setup is.
quad_env/RandomTrack-v0:scratch-tt100-catchup-stop-oracle:
  <<: *scratch_tt100_catchup
  env_kwargs:
    <<: *catchup_tilt_env
    tilt_cost_stopping: true
  policy_kwargs: "dict(net_arch=dict(pi=[64, 64], vf=[128, 128]), log_std_init=-1.0, privileged=None)"
