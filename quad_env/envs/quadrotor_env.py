"""``QuadrotorEnv``: one quadrotor, the N = 1 case of the batched core (``core.py``)."""

from __future__ import annotations

import inspect
from typing import Any

import gymnasium as gym
import numpy as np
from gymnasium import spaces

from quad_env.envs import task as T

from quad_env import records as rec
from quad_env.envs.contract import EnvContract
from quad_env.envs.core import BatchCore, EnvConfig, check_seed, warn_late_events
from quad_env.envs.info import single_info
from quad_env.envs.options import EnvOptions, arguments_doc, env_signature

__all__ = ["QuadrotorEnv", "OBS_LAYOUT"]

OBS_LAYOUT = dict(rec.OBS_LAYOUT)

_DOC_COMMON = r"""
    ## Action Space

    `Box(-1, 1, (4,), float32)`, scaled by the **nominal** airframe (the scenario's airframe at
    t = 0, `env.nominal_params`), so an action means the same whatever the hidden true
    parameters are. Out-of-range values are clipped.

    | `action_type` | `a[0]` | `a[1:4]` |
    |---|---|---|
    | `"thrust_torque"` (default) | `f = (a0 + 1)/2 * max_thrust` (N) | `tau_k = a_k * max_torque[k]` (N m, FRD) |
    | `"motor_speeds"` | `n_i = n_min + (a_i + 1)/2 (n_max - n_min)` (rad/s), all four entries: `a_i` is rotor `i`, PX4 motor `i + 1` of `quad_x` (front-right CCW, rear-left CCW, front-left CW, rear-right CW seen from above; `quad_env.params.quad_x_geometry`) | |
    | `"ctbr"` | `f` as above | rate command `a_k * ctbr_max_rates[k]` (rad/s) through the inner loop `tau = J K (w_c - w_m) + w_m x J w_m` (`J` the nominal inertia; the true one with `ctbr_inertia="true"`) |

    The wrench goes through the mixer with the documented saturation priority (roll/pitch,
    then yaw, then thrust) and the motor lag; `info["saturated"]` says when it was changed.
    `env.action_to_wrench(a)` and `env.wrench_to_action(f, tau)` convert (for `"ctbr"` at the
    current measured rates `w_m`; for `"motor_speeds"` through the nominal allocation matrix).

    ## Observation Space

    `Box(low, high, (50,), float32)`, layout `env.obs_layout` (name -> slice):

    | slice | name | meaning |
    |---|---|---|
    | 0:3 | `position_error` | `p - p_ref` (inertial NED, m) |
    | 3:6 | `velocity_error` | `v - p_ref_dot` (m/s) |
    | 6:15 | `rotation` | `R` body->inertial, row-major (the estimate with `estimator="complementary"`) |
    | 15:18 | `body_rates` | `w` (rad/s, body FRD); the gyro (minus the filter's bias estimate) when the IMU is on |
    | 18:21 | `ref_acceleration` | `p_ref_ddot` (m/s^2) |
    | 21:24 | `ref_jerk` | `p_ref^(3)` |
    | 24:27 | `ref_snap` | `p_ref^(4)` |
    | 27:30 | `ref_yaw` | `psi_ref, psi_ref_dot, psi_ref_ddot` |
    | 30:39 | `att_ref_rotation` | `R_d` of attitude-only segments (identity otherwise) |
    | 39:42 | `att_ref_rates` | `w_d` (desired frame, rad/s) |
    | 42:45 | `att_ref_acc` | `w_d_dot` (rad/s^2) |
    | 45:46 | `attitude_mode` | 1.0 in attitude-only segments (flip), else 0.0 |
    | 46:50 | `previous_action` | last (clipped) action; zeros after a reset |

    Optional blocks (`obs_options`, off by default), appended in this order and named in
    `env.obs_layout`: `preview_position` and `preview_velocity` (K points each,
    `R^T (p_ref(t + j dt) - p)` and `R^T (v_ref(t + j dt) - v)`, j = 1..K, body frame, `R` the
    observed attitude; bounds +-100), `action_history` (H actions, most recent first: its first
    4 entries equal `previous_action`), `rate_history` (H_w past `body_rates` entries, most
    recent first, rad/s: with the action history the angular acceleration a torque gave, so the
    inertia in force), and the `privileged` block for critics only
    (`privileged_mass` `log(m/m_nom)`, `privileged_inertia` `log(J_kk/J_nom_kk)`,
    `privileged_motor_lag` (s), `privileged_time_to_event` (s to the next parameter event, 30 if
    none), `privileged_wind` (3, the wind in force, NED m/s; zero without `wind=`)).

    Bounds: `+-max_position_error` (`+-catch_up_error` if larger), `+-max_velocity_error`,
    `+-1` for rotations and actions, `+-1.5 max_body_rate` for the rates, and fixed generous
    bounds for the reference terms
    (50 m/s^2, 500 m/s^3, 5000 m/s^4, yaw 100 rad / 50 rad/s / 500 rad/s^2, `w_d` 50 rad/s,
    `w_d_dot` 1000 rad/s^2). Values are clipped into the box (only sensor noise or an exotic
    reference can reach its edges: the episode terminates when the true errors or rates leave
    the region), and a non-finite entry reads 0, so the observation is always finite and inside
    the space. True parameters are never observed; they are in `info`.

    ## Rewards

    Per step `r = alive - w_p |p - p_ref| - w_p2 |p - p_ref|^2 + w_pe exp(-|p - p_ref| / s)
    - w_v |v - p_ref_dot| - w_a angle(R_d^T R) [attitude segments] - w_s |a - a_prev|^2
    - w_t max(0, tilt - tilt_cost_angle)`, and `- termination` on the step that terminates
    (`tilt = acos(R[2, 2])`, the body z axis's angle from the vertical; with
    `tilt_cost_stopping=True`, while the tilt grows, the tilt plus the angle it grows by before
    the rotors' full differential torque stops it, `w_t^2 / (2 alpha)` with the true inertia).
    Weights
    `reward_weights` (defaults `alive=1, position=1, position_squared=0, position_exp=0,
    velocity=0.1, attitude=0.5, smoothness=0.05, tilt=0, termination=100`; the squared term, off by default, makes the return the negative tracking
    MSE up to constants; `position_exp` is a bounded tracking term in (0, w_pe], scale
    `s = position_exp_scale`); each signed term is in `info["reward_terms"]` (their sum is the
    reward). With `action_repeat` r > 1 every term is the mean over the r control periods flown
    (so `|a - a_prev|^2` is paid once per decision) and the termination term is its value.
    `set_curriculum(reward_weights=..., aggressiveness=...)` changes the weights (and the track
    aggressiveness of random tracks) between steps.

    ## Starting State

    At rest at the scenario's initial state (the reference's first point when `trajectory` is
    given), rotors at the hover speed of the true airframe; with randomization, uniform
    perturbations of position, velocity, attitude and rates. `reset(options={"initial_state":
    {"position", "velocity", "rotation", "body_rates"}})` (any subset) overrides it.
    All randomness is a function of the seed: per-vehicle counter-based streams keyed by
    `reset(seed=...)` and advanced by each later `reset()` without a seed.

    ## Episode End

    `terminated` with `info["termination"]` naming the reason (None while flying):
    `"non_finite"` (state not finite), `"crash"` (altitude below `ground_altitude`),
    `"body_rate_limit"` (a true body rate beyond `max_body_rate`), `"out_of_bounds"`
    (`|p - p_ref| > max_position_error` or `|v - p_ref_dot| > max_velocity_error`; for
    `catch_up_time` after the reference leaves its start, `catch_up_error` in place of
    `max_position_error`),
    `"invalid_action"` (vector env only: the single env raises `ValueError`).
    `truncated` from the time limit: `max_episode_steps` of the registration is the scenario's
    duration times `ctrl_freq` (pass `max_episode_steps` to `gym.make` with another
    `ctrl_freq`).

    ## Info

    `reward_terms` (dict of floats), `termination` (str or None), `time` (s),
    `true_mass` (kg), `true_inertia` (3x3), `applied_wrench` ([f, tau], from the rotor speeds
    at the end of the step), `saturated` (bool), `position_error` (3,), `state` (dict:
    `position`, `velocity`, `rotation` 3x3, `body_rates`, `rotor_speeds`, all true), and
    `reference` (dict: `position`, `velocity`, `acceleration`, `jerk`, `snap`, `yaw`,
    `yaw_rate`, `yaw_acc`, `attitude_mode`, `R_d` 3x3, `w_d`, `w_d_dot`), `wind` (3,) (m/s,
    NED, over the last step), `aero_force` (3,) (N) and `aero_torque` (3,) (N m), body axes, at
    the end of the step (zero without aerodynamic coefficients). The true parameters
    are the ones in force from `time` on (events take effect at the first control step at or
    after their time).

    ## Arguments

""" + arguments_doc() + """
    - `render_mode`: None or `"rgb_array"`.
"""


class QuadrotorEnv(EnvContract, gym.Env):
    __doc__ = r"""
    ## Description

    One quadrotor (the Parrot Mambo of Gu, Primatesta & Rizzo by default) tracking a reference
    trajectory: RK4 rigid-body dynamics at `sim_freq`, a rotor mixer with saturation and motor
    lag, optional IMU noise and attitude estimation, and scheduled changes of the true mass and
    inertia the controller is not told about. Frames: inertial North-East-Down, body
    Front-Right-Down. It is the single-vehicle case of the same compiled batch kernel as
    `QuadrotorVectorEnv`, so sub-env i of a vector env equals this env seeded for sub-env i.
    """ + _DOC_COMMON + r"""
    ## Version History

    - v0: initial version.
    """

    metadata = {"render_modes": ["rgb_array"], "render_fps": 200}

    def __init__(self, scenario="hover", *, render_mode: str | None = None, **options) -> None:
        if render_mode is not None and render_mode not in self.metadata["render_modes"]:
            raise ValueError(f"render_mode must be None or one of "
                             f"{self.metadata['render_modes']}, got {render_mode!r}")
        self.config = EnvConfig(EnvOptions.from_kwargs({"scenario": scenario, **options},
                                                       "QuadrotorEnv"))
        self.render_mode = render_mode
        self.metadata = dict(self.metadata, render_fps=int(round(self.config.ctrl_freq)))
        self._core = BatchCore(1, self.config, T.AR_DISABLED, None)
        self.observation_space = spaces.Box(self.config.obs_low, self.config.obs_high,
                                            (self.config.obs_dim,), np.float32)
        self.action_space = spaces.Box(-1.0, 1.0, (4,), np.float32)
        self._renderer = None
        self._reset_done = False
        # the registered time limit is the scenario's duration (Hover-v0: 10 s)
        warn_late_events(self.config, self.config.default_max_episode_steps, single=True)
        self._seeds = [None]

    # ---- contract attributes: quad_env.envs.contract.EnvContract -----------------------------
    def action_to_wrench(self, action) -> tuple[float, np.ndarray]:
        """Collective thrust (N) and body torque (3,) (N m) that ``action`` (4,) commands
        (clipped first; for ``"ctbr"`` at the current measured rates)."""
        a = np.asarray(action, dtype=np.float64)
        if a.shape != (4,):
            raise ValueError(f"action must have shape (4,), got {a.shape}")
        f, tau = self._core.action_to_wrench(a[None], self._core.measured_rates())
        return float(f[0]), tau[0]

    def wrench_to_action(self, thrust, torque) -> np.ndarray:
        """The action (float32 (4,), clipped to [-1, 1]) commanding ``thrust`` (N) and
        ``torque`` (3,) (N m): the inverse of ``action_to_wrench`` inside the box. For
        ``"motor_speeds"`` the rotor thrusts come from the nominal allocation inverse
        (clipped to the rotor limits)."""
        tau = np.asarray(torque, dtype=np.float64)
        if np.shape(thrust) not in ((), (1,)) or tau.shape != (3,):
            raise ValueError("thrust must be a scalar and torque a 3-vector")
        return self._core.wrench_to_action(thrust, tau, self._core.measured_rates())[0]

    # ---- Gymnasium API ----------------------------------------------------------------------
    def reset(self, *, seed: int | None = None, options: dict[str, Any] | None = None):
        # validate every argument before anything changes (a failed reset leaves the env as
        # it was: same episode counter, same generator)
        seed = check_seed(seed)
        init = None
        if options:
            bad = sorted(set(options) - {"initial_state"})
            if bad:
                raise ValueError(f"unknown reset options {bad}; known: ['initial_state']")
            init = BatchCore.check_initial_state(options.get("initial_state"), 1)
        super().reset(seed=seed)
        core = self._core
        core.set_counters([seed], np.ones(1, bool), self.np_random)
        obs, Y = core.reset(None, init)
        self._reset_done = True
        return obs[0], single_info(Y)

    def step(self, action):
        if not self._reset_done:
            raise gym.error.ResetNeeded("call reset() before step()")
        a = np.asarray(action, dtype=np.float64)
        if a.shape != (4,):
            raise ValueError(f"action must have shape (4,), got {a.shape}")
        core = self._core
        core.act[0] = a
        obs, Y, rew, term, _ = core.run(core.ops_step, core.act, fresh_flags=False)
        if term[0] and Y[0, rec.Y_CODE] == T.TERM_INVALID:
            raise ValueError(f"action must be finite, got {a.tolist()}")
        return obs[0], float(rew[0]), bool(term[0]), False, single_info(Y)

    def render(self):
        if self.render_mode is None:
            gym.logger.warn("render() called without a render_mode; pass render_mode='rgb_array'")
            return None
        from quad_env.envs.rendering import Renderer

        if self._renderer is None:
            self._renderer = Renderer()
        return self._renderer.draw_vehicle(self._core, 0)

    def close(self):
        if self._renderer is not None:
            self._renderer.close()
            self._renderer = None


QuadrotorEnv.__init__.__signature__ = env_signature(trailing=(
    inspect.Parameter("render_mode", inspect.Parameter.KEYWORD_ONLY, default=None,
                      annotation="str | None"),))
