"""The batched core shared by ``QuadrotorEnv`` (N = 1) and ``QuadrotorVectorEnv`` (any N).

``EnvConfig`` turns the environments' keyword arguments and the scenario into the packed
settings of the compiled kernels (``task.py``); ``BatchCore`` owns the per-vehicle arrays and
runs one compiled call per ``reset``/``step``; the ``*_info`` helpers turn the kernel's output
rows into the ``info`` dictionaries.
"""


from __future__ import annotations

import dataclasses
import math
import sys

from typing import Mapping, Sequence

import numpy as np

from quad_env import airframe, rng, scenarios, trajectories
from quad_env import records as rec
from quad_env import wind as wind_mod
from quad_env.dynamics import pack_params
from quad_env.envs import task as T
from quad_env.envs.options import EnvOptions
from quad_env.envs.registration import RANDOM_TRACK_SCENARIO
from quad_env.params import QuadrotorParams
from quad_env.params import airframe as airframe_by_name
from quad_env.scenarios import Scenario
from quad_env.sensors import CF_NPARAM, ImuConfig
from quad_env.threads import PARALLEL_MIN_VEHICLES, run_parallel
from quad_env.validate import count as _count, flag as _flag, number as _num
from quad_env.envs.settings import (DEFAULT_REWARD_WEIGHTS, INITIAL_STATE_BOUNDS,  # noqa: F401
                                    POSE_FILTER_GAIN, SEED_LIMIT, ObsOptions, Randomization,
                                    TrackOptions, check_seed)

__all__ = [
    "Randomization",
    "TrackOptions",
    "ObsOptions",
    "EnvConfig",
    "BatchCore",
    "DEFAULT_REWARD_WEIGHTS",
    "RANDOM_TRACK_SCENARIO",
    "SEED_LIMIT",
    "INITIAL_STATE_BOUNDS",
    "check_seed",
    "warn_late_events",
]



class EnvConfig:
    """Validated settings of an environment (from its keyword arguments and scenario).

    See ``QuadrotorEnv`` for the meaning of each argument. Attributes of interest:
    ``scenario`` (the resolved ``Scenario``, events included), ``trajectory`` (None for random
    tracks), ``track`` (``TrackOptions`` or None), ``randomization``, ``imu`` (``ImuConfig`` or
    None), ``estimator``, ``action_type``, ``ctrl_dt``, ``substeps``, ``nominal_params``,
    ``reward_weights``, ``duration``, ``default_max_episode_steps``, ``obs_low``/``obs_high``.
    """

    def __init__(self, options: "EnvOptions | str | Scenario" = "hover", /, **kwargs) -> None:
        """``EnvConfig(EnvOptions(...))``, or the options' fields as keyword arguments
        (``EnvConfig("helix-nominal", imu=True)``)."""
        if isinstance(options, EnvOptions):
            if kwargs:
                options = dataclasses.replace(options, **kwargs)
        else:
            options = EnvOptions.from_kwargs({"scenario": options, **kwargs}, "EnvConfig")
        self.options = options
        self._resolve_scenario(options)
        self._resolve_trajectory(options)
        self._resolve_sensors(options)
        self._resolve_timing(options)
        self._resolve_airframe(options)
        self._resolve_task(options)
        self._resolve_learning(options)

    def _resolve_scenario(self, o: EnvOptions) -> None:
        scenario, uncertainty, motor_lag = o.scenario, o.uncertainty, o.motor_lag
        params, wind = o.params, o.wind
        if isinstance(scenario, Scenario):
            sc = scenario
        elif isinstance(scenario, str):
            try:
                sc = scenarios.get(scenario)
            except KeyError as exc:
                raise ValueError(str(exc.args[0]) if exc.args else str(exc)) from None
        else:
            raise ValueError(f"scenario must be a scenario name or a Scenario, got {scenario!r}")
        if uncertainty is not None:
            if uncertainty not in scenarios.UNCERTAINTY_KINDS:
                raise ValueError(f"unknown uncertainty {uncertainty!r}; valid: "
                                 f"{', '.join(scenarios.UNCERTAINTY_KINDS)}")
            sc = sc.with_uncertainty(uncertainty)
        if params is not None:
            sc = sc.replace(params=airframe_by_name(params))
        if motor_lag is not None:
            sc = sc.replace(motor_time_constant=_num("motor_lag", motor_lag, lo=0.0))
        if len(sc.events) > rec.MAX_EVENTS - 1:
            raise ValueError(f"at most {rec.MAX_EVENTS - 1} parameter events are supported, "
                             f"scenario {sc.name!r} has {len(sc.events)}")
        if wind is not None:
            sc = sc.replace(wind=wind_mod.wind_from_any(wind))
        self.scenario = sc
        self.wind = sc.wind

    def _resolve_trajectory(self, o: EnvOptions) -> None:
        sc = self.scenario
        trajectory, track_options = o.trajectory, o.track_options
        self.track: TrackOptions | None = None
        self.trajectory: trajectories.Trajectory | None = None
        self.start_at_reference = False
        if trajectory is None:
            if sc.name == RANDOM_TRACK_SCENARIO:
                self.track = TrackOptions.from_any(track_options)
            else:
                self.trajectory = sc.trajectory
        elif isinstance(trajectory, str):
            if trajectory == "random":
                self.track = TrackOptions.from_any(track_options)
                self.start_at_reference = True
            else:
                try:
                    self.trajectory = trajectories.make_trajectory(trajectory)
                except KeyError as exc:
                    raise ValueError(str(exc.args[0])) from None
                self.start_at_reference = True
        elif isinstance(trajectory, trajectories.Trajectory):
            self.trajectory = trajectory
            self.start_at_reference = True
        else:
            raise ValueError(f"trajectory must be a Trajectory, a trajectory name or "
                             f"'random', got {trajectory!r}")
        if track_options is not None and self.track is None:
            raise ValueError("track_options needs random tracks (trajectory='random' or the "
                             "random-track scenario)")
        if self.track is not None and not T.HAVE_RANDOM_TRACKS:
            raise ValueError("random tracks need quad_env.trajectories._random_smooth_row")

    def _resolve_sensors(self, o: EnvOptions) -> None:
        sc = self.scenario
        imu, estimator = o.imu, o.estimator
        if imu is None:
            imu = sc.imu
        if imu is True:
            self.imu: ImuConfig | None = ImuConfig.paper()
        elif imu is False:
            self.imu = None
        elif isinstance(imu, ImuConfig):
            self.imu = imu
        else:
            raise ValueError(f"imu must be a bool or an ImuConfig, got {imu!r}")
        if estimator is None:
            estimator = sc.estimator
        if estimator not in scenarios.ESTIMATORS:
            raise ValueError(f"unknown estimator {estimator!r}; valid: "
                             f"{', '.join(scenarios.ESTIMATORS)}")
        self.estimator = estimator

    def _resolve_timing(self, o: EnvOptions) -> None:
        sc = self.scenario
        action_type, ctrl_freq, sim_freq = o.action_type, o.ctrl_freq, o.sim_freq
        if action_type not in rec.ACTION_TYPES:
            raise ValueError(f"unknown action_type {action_type!r}; valid: "
                             f"{', '.join(rec.ACTION_TYPES)}")
        self.action_type = action_type
        ctrl_freq = _num("ctrl_freq", ctrl_freq, positive=True)
        sim_freq = _num("sim_freq", sim_freq, positive=True)
        ratio = sim_freq / ctrl_freq
        substeps = int(round(ratio))
        if substeps < 1 or abs(ratio - substeps) > 1e-9 * ratio:
            raise ValueError(f"sim_freq ({sim_freq}) must be an integer multiple of ctrl_freq "
                             f"({ctrl_freq})")
        self.ctrl_freq = ctrl_freq
        self.sim_freq = sim_freq
        self.ctrl_dt = 1.0 / ctrl_freq
        self.substeps = substeps
        self.duration = sc.duration
        self.default_max_episode_steps = max(1, int(round(sc.duration * ctrl_freq)))

    def _resolve_airframe(self, o: EnvOptions) -> None:
        sc = self.scenario
        randomize = o.randomize
        self.nominal_params: QuadrotorParams = sc.base_params
        self.randomization = Randomization.from_any(sc.randomize if randomize is None else randomize)
        if self.randomization is not None:
            self.randomization.check_airframe(self.nominal_params)

    def _resolve_task(self, o: EnvOptions) -> None:
        reward_weights, max_position_error, max_velocity_error, max_body_rate = o.reward_weights, o.max_position_error, o.max_velocity_error, o.max_body_rate
        ground_altitude, ctbr_max_rates, ctbr_gains = o.ground_altitude, o.ctbr_max_rates, o.ctbr_gains
        if o.ctbr_inertia not in ("nominal", "true"):
            raise ValueError(f"ctbr_inertia must be 'nominal' or 'true', got {o.ctbr_inertia!r}")
        self.ctbr_inertia = o.ctbr_inertia
        weights = dict(DEFAULT_REWARD_WEIGHTS)
        if reward_weights is not None:
            bad = sorted(set(reward_weights) - set(weights))
            if bad:
                raise ValueError(f"unknown reward weights {bad}; known: {sorted(weights)}")
            for k, v in reward_weights.items():
                weights[k] = _num(f"reward_weights[{k!r}]", v)
        self.reward_weights = weights
        self.max_position_error = _num("max_position_error", max_position_error, positive=True)
        self.catch_up_time = _num("catch_up_time", o.catch_up_time, lo=0.0)
        if self.catch_up_time > 0.0:
            if o.catch_up_error is None:
                raise ValueError(f"catch_up_time={o.catch_up_time!r} needs catch_up_error (m)")
            self.catch_up_error = _num("catch_up_error", o.catch_up_error, positive=True)
            if self.catch_up_error < self.max_position_error:
                raise ValueError(f"catch_up_error must be >= max_position_error "
                                 f"({self.max_position_error!r}), got {o.catch_up_error!r}")
        elif o.catch_up_error is not None:
            raise ValueError(f"catch_up_error={o.catch_up_error!r} needs catch_up_time > 0 (s)")
        else:
            self.catch_up_error = self.max_position_error
        self.max_velocity_error = _num("max_velocity_error", max_velocity_error, positive=True)
        self.max_body_rate = _num("max_body_rate", max_body_rate, positive=True)
        self.ground_altitude = None if ground_altitude is None else _num(
            "ground_altitude", ground_altitude)
        if self.nominal_params.ground_effect and self.ground_altitude not in (None, 0.0):
            # the plant's ground effect measures height from p_z = 0 (quad_env.dynamics)
            raise ValueError(f"ground_altitude must be 0.0 (or None: no crash check) with "
                             f"ground_effect airframes (the ground effect acts at altitude 0), "
                             f"got {ground_altitude!r}")
        self.ctbr_max_rates = tuple(_num("ctbr_max_rates", v, positive=True)
                                    for v in np.broadcast_to(ctbr_max_rates, (3,)))
        self.ctbr_gains = tuple(_num("ctbr_gains", v, positive=True)
                                for v in np.broadcast_to(ctbr_gains, (3,)))

    def _resolve_learning(self, o: EnvOptions) -> None:
        self.obs_options = ObsOptions.from_any(o.obs_options)
        self.action_repeat = int(_count("action_repeat", o.action_repeat))
        # env steps of one scenario duration: each env step flies action_repeat control periods
        self.default_max_episode_steps = -(-self.default_max_episode_steps // self.action_repeat)
        self.position_exp_scale = _num("position_exp_scale", o.position_exp_scale, positive=True)
        self.tilt_cost_angle = _num("tilt_cost_angle", o.tilt_cost_angle, lo=0.0)
        if self.tilt_cost_angle >= math.pi:
            raise ValueError(f"tilt_cost_angle must be in [0, pi) rad, got {o.tilt_cost_angle!r}")
        self.tilt_cost_stopping = _flag("tilt_cost_stopping", o.tilt_cost_stopping)
        self.obs_layout = self.obs_options.layout()
        self.obs_dim = rec.OBS_DIM + self.obs_options.extra_dim
        self.obs_low, self.obs_high = self._bounds()

    @property
    def position_error_bound(self) -> float:
        """The observation's bound on the position error (m): the largest error an episode
        can reach before it ends."""
        return max(self.max_position_error, self.catch_up_error)

    # ------------------------------------------------------------------------------------------
    def _bounds(self) -> tuple[np.ndarray, np.ndarray]:
        o = self.obs_options
        return rec.obs_bounds(self, o.preview_steps, o.action_history, o.privileged, o.rate_history)

    def pack(self, autoreset: int, max_episode_steps: int | None) -> np.ndarray:
        """The float64 ``cfg`` vector of the kernels (``max_episode_steps`` in env steps), then
        the bounds of the optional observation entries."""
        e = self.obs_dim - rec.OBS_DIM
        g = np.zeros(rec.GD + 2 * e)
        g[rec.GD:rec.GD + e] = self.obs_low[rec.OBS_DIM:]
        g[rec.GD + e:] = self.obs_high[rec.OBS_DIM:]
        o = self.obs_options
        g[rec.CFG_PV_K] = o.preview_steps
        g[rec.CFG_PV_DT] = o.preview_dt
        g[rec.CFG_HIST], g[rec.CFG_RATE_HIST] = o.action_history, o.rate_history
        g[rec.CFG_PRIV] = 1.0 if o.privileged else 0.0
        g[rec.CFG_REPEAT] = self.action_repeat
        g[rec.CFG_EXP_SCALE] = self.position_exp_scale
        g[rec.CFG_TILT_COST_ANGLE], g[rec.CFG_TILT_STOPPING] = self.tilt_cost_angle, self.tilt_cost_stopping
        p = self.nominal_params
        g[rec.CFG_DT] = self.ctrl_dt
        g[rec.CFG_SUBSTEPS] = self.substeps
        g[rec.CFG_ACTION] = rec.ACTION_TYPES.index(self.action_type)
        g[rec.CFG_MAXSTEPS] = 0 if max_episode_steps is None else max_episode_steps * self.action_repeat
        g[rec.CFG_AUTORESET] = autoreset
        g[rec.CFG_MAX_THRUST] = p.max_thrust
        g[rec.CFG_MAX_TORQUE:rec.CFG_MAX_TORQUE + 3] = p.max_torque
        g[rec.CFG_NMIN] = p.rotor_speed_min
        g[rec.CFG_NMAX] = p.rotor_speed_max
        g[rec.CFG_JNOM:rec.CFG_JNOM + 9] = p.inertia.ravel()
        g[rec.CFG_CTBR_RATE:rec.CFG_CTBR_RATE + 3] = self.ctbr_max_rates
        g[rec.CFG_CTBR_GAIN:rec.CFG_CTBR_GAIN + 3] = self.ctbr_gains
        g[rec.CFG_CTBR_TRUE_J] = 1.0 if self.ctbr_inertia == "true" else 0.0
        pack_params(p, g[rec.CFG_PRM:rec.CFG_PRM + rec.PARAM_DIM])
        g[rec.CFG_SPIN:rec.CFG_SPIN + 4] = p.rotor_spins
        if self.imu is not None:
            g[rec.CFG_IMU_ON] = 1.0
            g[rec.CFG_IMU:rec.CFG_IMU + rec.IMU_NPARAM] = self.imu.pack(self.ctrl_dt)
        self._pack_estimator(g)
        g[rec.CFG_W:rec.CFG_W + rec.N_TERMS] = [self.reward_weights[k] for k in rec.REWARD_TERMS]
        g[rec.CFG_MAX_PERR] = self.max_position_error
        g[rec.CFG_CATCH_UP:rec.CFG_CATCH_UP + 2] = self.catch_up_error, self.catch_up_time
        g[rec.CFG_MAX_VERR] = self.max_velocity_error
        g[rec.CFG_MAX_RATE] = self.max_body_rate
        if self.ground_altitude is not None:
            g[rec.CFG_GROUND_ON] = 1.0
            g[rec.CFG_GROUND_Z] = -self.ground_altitude
        g[rec.CFG_LOW:rec.CFG_LOW + rec.OBS_DIM] = self.obs_low[:rec.OBS_DIM].astype(np.float64)
        g[rec.CFG_HIGH:rec.CFG_HIGH + rec.OBS_DIM] = self.obs_high[:rec.OBS_DIM].astype(np.float64)
        sc = self.scenario
        g[rec.CFG_INIT_P:rec.CFG_INIT_P + 3] = sc.initial_position
        g[rec.CFG_INIT_V:rec.CFG_INIT_V + 3] = sc.initial_velocity
        g[rec.CFG_INIT_R:rec.CFG_INIT_R + 9] = np.asarray(sc.initial_rotation).ravel()
        g[rec.CFG_INIT_W:rec.CFG_INIT_W + 3] = sc.initial_body_rates
        g[rec.CFG_INIT_REF] = 1.0 if self.start_at_reference else 0.0
        self.wind.pack(self.ctrl_dt, g[rec.CFG_WIND:rec.CFG_WIND + rec.WIND_DIM])
        g[rec.CFG_WIND_ON] = 0.0 if self.wind.is_calm else 1.0
        self._pack_randomization(g)
        self._pack_reference(g)
        rows = g[rec.CFG_EV:rec.CFG_EV + rec.MAX_EVENTS * rec.EVD].reshape(rec.MAX_EVENTS, rec.EVD)
        g[rec.CFG_NEV], _ = airframe.pack_events(sc.events, rows)
        return g

    def _pack_estimator(self, g: np.ndarray) -> None:
        """The attitude estimator's block of ``cfg`` (``estimator``; nothing for the truth)."""
        p = self.nominal_params
        if self.estimator == "complementary":
            from quad_env.sensors import (CF_ACCEL_GAIN, CF_ACCEL_GATE, CF_BIAS_GAIN,
                                          CF_BIAS_LIMIT, CF_DT, CF_GRAVITY, CF_HEADING_GAIN)
            cf = np.zeros(CF_NPARAM)
            cf[CF_DT] = self.ctrl_dt
            cf[CF_ACCEL_GAIN] = 1.0
            cf[CF_HEADING_GAIN] = 0.5
            cf[CF_BIAS_GAIN] = 0.0
            cf[CF_ACCEL_GATE] = 2.0
            cf[CF_GRAVITY] = p.gravity
            cf[CF_BIAS_LIMIT] = math.inf
            g[rec.CFG_EST] = 1.0
            g[rec.CFG_CF:rec.CFG_CF + CF_NPARAM] = cf
        elif self.estimator == "pose":
            from quad_env.sensors import (CF_BIAS_GAIN, CF_BIAS_LIMIT, CF_DT, CF_GRAVITY,
                                          CF_HEADING_GAIN)
            cf = np.zeros(CF_NPARAM)
            cf[CF_DT] = self.ctrl_dt
            cf[CF_HEADING_GAIN] = POSE_FILTER_GAIN
            cf[CF_BIAS_GAIN] = POSE_FILTER_GAIN**2 / 4.0  # critically damped bias loop
            cf[CF_GRAVITY] = p.gravity
            cf[CF_BIAS_LIMIT] = 0.5
            g[rec.CFG_EST] = 2.0
            g[rec.CFG_CF:rec.CFG_CF + CF_NPARAM] = cf

    def _pack_randomization(self, g: np.ndarray) -> None:
        """The per-episode randomization's block of ``cfg`` (nothing without ``randomize``)."""
        r = self.randomization
        if r is not None:
            g[rec.CFG_RAND] = 1.0
            g[rec.CFG_R_MASS:rec.CFG_R_MASS + 2] = r.mass
            g[rec.CFG_R_J:rec.CFG_R_J + 2] = r.inertia
            g[rec.CFG_R_JSPREAD] = r.inertia_spread
            g[rec.CFG_R_KF:rec.CFG_R_KF + 2] = r.motor_constant
            g[rec.CFG_R_TAU:rec.CFG_R_TAU + 2] = r.motor_time_constant
            g[rec.CFG_R_MIN_TW] = r.min_thrust_to_weight
            g[rec.CFG_R_EV_P] = r.event_probability
            g[rec.CFG_R_EV_T:rec.CFG_R_EV_T + 2] = r.event_time
            g[rec.CFG_R_EV_JUMP] = r.event_jump_probability
            g[rec.CFG_R_EV_RAMP:rec.CFG_R_EV_RAMP + 2] = r.ramp_duration
            g[rec.CFG_R_INIT:rec.CFG_R_INIT + 4] = (r.position_offset, r.velocity_offset,
                                            r.attitude_offset, r.body_rate_offset)
            if r.wind is not None:
                g[rec.CFG_R_WIND] = 1.0
                g[rec.CFG_WIND_ON] = 1.0
                g[rec.CFG_R_WIND_SPEED:rec.CFG_R_WIND_SPEED + 2] = r.wind
                g[rec.CFG_R_WIND_ALT] = r.wind_altitude
            g[rec.CFG_R_EV_START] = r.event_at_start
            g[rec.CFG_R_EV_J:rec.CFG_R_EV_J + 2] = (
                r.inertia if r.event_inertia is None else r.event_inertia)
            if r.aero_scale is not None:
                g[rec.CFG_R_AERO] = 1.0
                g[rec.CFG_R_AERO + 1:rec.CFG_R_AERO + 3] = r.aero_scale

    def _pack_reference(self, g: np.ndarray) -> None:
        """The reference's block of ``cfg``: the random-track generator's options, or the fixed
        trajectory's code and coefficients."""
        if self.track is not None:
            t = self.track
            g[rec.CFG_TRACK] = 1.0
            g[rec.CFG_T_VMAX] = t.v_max
            g[rec.CFG_T_AMAX] = t.a_max
            g[rec.CFG_T_P0:rec.CFG_T_P0 + 3] = t.start_position
            g[rec.CFG_T_YAW0] = t.yaw0
            g[rec.CFG_T_START] = t.start_time
            g[rec.CFG_T_EXTENT:rec.CFG_T_EXTENT + 3] = t.extent
            g[rec.CFG_T_OMIN] = t.omega_min
            g[rec.CFG_T_OMAX] = t.omega_max
            g[rec.CFG_T_YAWMAX] = t.yaw_max
            g[rec.CFG_T_YAWRATE] = t.yaw_rate_max
            g[rec.CFG_T_IMIN] = t.intensity_min
            g[rec.CFG_T_FAM:rec.CFG_T_FAM + 3] = t.family_weights
            g[rec.CFG_T_FSPEED:rec.CFG_T_FSPEED + 2] = t.family_speed
            g[rec.CFG_T_FACC] = t.family_acceleration
            g[rec.CFG_T_FSTART:rec.CFG_T_FSTART + 2] = t.family_start_time
            g[rec.CFG_T_FSCALE:rec.CFG_T_FSCALE + 2] = t.family_size
            g[rec.CFG_T_FMINALT] = np.nan if t.family_min_altitude is None else t.family_min_altitude
        else:
            code, coeffs = self.trajectory.encode()
            g[rec.CFG_CODE] = code
            g[rec.CFG_COEF:rec.CFG_COEF + rec.TRAJ_PARAMS] = coeffs


def warn_late_events(config: "EnvConfig", max_episode_steps: int | None,
                     single: bool = False) -> list[float]:
    """Warn (``UserWarning``, once per call) when parameter changes of the scenario (e.g. the
    paper's jumps at 10 s and 20 s that ``uncertainty=`` adds) come at or after the end of an
    episode of ``max_episode_steps`` steps, so that they are never flown (``Hover-v0`` lasts
    10 s). Returns the late event times."""
    if max_episode_steps is None or not config.scenario.events:
        return []
    end = max_episode_steps * config.ctrl_dt
    late = sorted({float(e.time) for e in config.scenario.events if e.time >= end - 1e-9})
    if late:
        import warnings

        last = max(float(e.time) + float(e.ramp_duration) for e in config.scenario.events)
        need = int(math.ceil((last + 5.0) / config.ctrl_dt))
        if single:  # a TimeLimit wrapper outside the env decides; the env cannot see it
            what = (f"episodes of scenario {config.scenario.name!r} are registered for {end:g} s "
                    f"({max_episode_steps} steps)")
            fix = f"unless you passed max_episode_steps >= {need} to gym.make"
        else:
            what = f"episodes end after {max_episode_steps} steps = {end:g} s"
            fix = f"pass max_episode_steps >= {need} to gym.make_vec to fly through them"
        warnings.warn(
            f"{what}: the parameter changes at t = {', '.join(f'{t:g}' for t in late)} s "
            f"(uncertainty / scenario events) come at or after that end and are never flown, "
            f"{fix}", UserWarning, stacklevel=3)
    return late


# ---------------------------------------------------------------------------------------------
class BatchCore:
    """N vehicles: per-vehicle arrays plus one compiled call per operation.

    Args:
        num_envs: N >= 1.
        config: the ``EnvConfig``.
        autoreset: ``task.AR_*``.
        max_episode_steps: truncation length (None: never truncate).
    """

    def __init__(self, num_envs: int, config: EnvConfig, autoreset: int,
                 max_episode_steps: int | None) -> None:
        n = int(num_envs)
        self.n = n
        self.config = config
        self.autoreset = autoreset
        self.max_episode_steps = max_episode_steps
        self.cfg = config.pack(autoreset, max_episode_steps)
        # the action and rate histories (ObsOptions) follow the fixed per-vehicle record
        self.X = np.zeros((n, rec.XD + config.obs_options.history_dim))
        self.C = np.zeros((n, rec.CD), dtype=np.uint64)
        self.act = np.zeros((n, 4))
        self.U = np.zeros((n, rec.UD))
        self._flags = (np.empty(n), np.empty(n, dtype=np.bool_), np.empty(n, dtype=np.bool_))
        self.keyed = np.zeros(n, dtype=bool)
        self.was_reset = np.zeros(n, dtype=bool)
        self.ops_step = np.full(n, T.OP_STEP, dtype=np.int8)
        same = autoreset == T.AR_SAME
        self.obs_dim = config.obs_dim
        self.fobs = np.zeros((n if same else 1, self.obs_dim), dtype=np.float32)
        self.fY = np.zeros((n if same else 1, rec.YD))
        self._parallel = n >= PARALLEL_MIN_VEHICLES
        # large outputs come from small pools of buffers that nothing outside references any
        # more (as good as fresh arrays, without the page faults of new megabytes every step)
        self._pools = ([], []) if n >= 64 else None

    def _take(self, k: int, shape: tuple, dtype) -> np.ndarray:
        pool = self._pools[k]
        for buf in pool:
            # references: the pool list, this loop variable, getrefcount's argument; any view
            # handed out (obs, info arrays) holds one more through its base
            if sys.getrefcount(buf) == 3:
                return buf
        buf = np.empty(shape, dtype=dtype)
        if len(pool) < 4:
            pool.append(buf)
        return buf

    def run(self, ops: np.ndarray, act: np.ndarray, fresh_flags: bool = True):
        """One compiled call; returns ``(obs, Y, rew, term, trunc)``, ``obs`` and ``Y`` fresh
        arrays (the info views point into ``Y``), the others fresh unless ``fresh_flags`` is
        False (the single env reads them at once)."""
        n = self.n
        if self._pools is None:
            obs = np.empty((n, self.obs_dim), dtype=np.float32)
            Y = np.empty((n, rec.YD))
        else:
            obs = self._take(0, (n, self.obs_dim), np.float32)
            Y = self._take(1, (n, rec.YD), np.float64)
        if fresh_flags:
            rew = np.empty(n)
            term = np.empty(n, dtype=np.bool_)
            trunc = np.empty(n, dtype=np.bool_)
        else:
            rew, term, trunc = self._flags
        if self._parallel:
            run_parallel(n, T.run_parallel, ops, self.X, self.C, self.cfg, act, obs, Y, rew,
                         term, trunc, self.fobs, self.fY, self.U)
        else:
            T.run_serial(ops, self.X, self.C, self.cfg, act, obs, Y, rew, term, trunc,
                         self.fobs, self.fY, self.U)
        return obs, Y, rew, term, trunc

    # ---- reset ---------------------------------------------------------------------------
    def set_counters(self, seeds: Sequence[int | None], mask: np.ndarray,
                     np_random: np.random.Generator) -> None:
        """Counters for the vehicles about to be reset: a given seed starts a new stream
        (key from the seed, episode 0); no seed advances the episode counter (a never-seeded
        vehicle gets a key from ``np_random``)."""
        C = self.C
        for i in np.flatnonzero(mask):
            s = seeds[i]
            if s is not None:
                C[i, rec.C_KEY] = rng.seed_to_key(s)
                C[i, rec.C_EPISODE] = 0
                self.keyed[i] = True
            elif not self.keyed[i]:
                C[i, rec.C_KEY] = rng.seed_to_key(None, np_random)
                C[i, rec.C_EPISODE] = 0
                self.keyed[i] = True
            else:
                C[i, rec.C_EPISODE] += np.uint64(1)

    def set_counters_fast(self, seed: int) -> None:
        """All vehicles: keys ``seed + i`` (as ``set_counters`` with seeds ``seed + i``)."""
        n = self.n
        if 0 <= seed and seed + n < 2**63:
            self.C[:, rec.C_KEY] = np.arange(seed, seed + n, dtype=np.uint64)
        else:
            self.C[:, rec.C_KEY] = [rng.seed_to_key(seed + i) for i in range(n)]
        self.C[:, rec.C_EPISODE] = 0
        self.keyed[:] = True

    def reset(self, mask: np.ndarray | None, initial_state: Mapping | None):
        """Reset the vehicles in ``mask`` (all if None; counters already set); re-emit the
        current observation of the others. ``initial_state``: the output of
        ``check_initial_state`` (validated before any state changed). Returns ``(obs, Y)``."""
        n = self.n
        if mask is None:
            ops = np.full(n, T.OP_RESET, dtype=np.int8)
        else:
            ops = np.where(mask, T.OP_RESET, T.OP_OBSERVE).astype(np.int8)
        obs, Y, _, _, _ = self.run(ops, self.act)
        if initial_state:
            idx = np.arange(n) if mask is None else np.flatnonzero(mask)
            self._override_state(idx, initial_state)
            ops2 = np.full(n, T.OP_OBSERVE, dtype=np.int8)
            ops2[idx] = T.OP_REMEASURE
            obs, Y2, _, _, _ = self.run(ops2, self.act)
            if mask is not None:
                Y2[~mask] = 0.0
            Y = Y2
        self.was_reset[mask if mask is not None else slice(None)] = True
        return obs, Y

    @staticmethod
    def check_initial_state(init, k: int) -> dict[str, np.ndarray] | None:
        """Validate ``options["initial_state"]`` for ``k`` vehicles before anything changes:
        known keys, shapes (the value or one per vehicle), finite values within
        ``INITIAL_STATE_BOUNDS``, a rotation matrix. Returns name -> (k, ...) float64 arrays
        (None for an empty or missing option); ``ValueError`` naming the key otherwise."""
        if init is None:
            return None
        if not isinstance(init, Mapping):
            raise ValueError(f"initial_state must be a dict of position, velocity, rotation, "
                             f"body_rates, got {init!r}")
        allowed = {"position", "velocity", "rotation", "body_rates"}
        bad = sorted(set(init) - allowed)
        if bad:
            raise ValueError(f"unknown initial_state keys {bad}; known: {sorted(allowed)}")
        shapes = {"position": (3,), "velocity": (3,), "rotation": (3, 3), "body_rates": (3,)}
        out = {}
        for name in sorted(init):
            shape = shapes[name]
            try:
                v = np.asarray(init[name], dtype=np.float64)
            except (TypeError, ValueError):
                raise ValueError(f"initial_state[{name!r}] must be numbers, got "
                                 f"{init[name]!r}") from None
            try:
                v = np.broadcast_to(v, (k,) + shape)
            except ValueError:
                raise ValueError(f"initial_state[{name!r}] must have shape {shape} or "
                                 f"({k},) + {shape}, got {v.shape}") from None
            if not np.all(np.isfinite(v)):
                raise ValueError(f"initial_state[{name!r}] must be finite")
            bound = INITIAL_STATE_BOUNDS.get(name)
            if bound is not None and k and np.abs(v).max() > bound:
                raise ValueError(
                    f"initial_state[{name!r}] beyond the physical bound: |component| "
                    f"{np.abs(v).max():.6g} > {bound:g} (quad_env.envs.core."
                    f"INITIAL_STATE_BOUNDS)")
            if name == "rotation" and k:
                err = np.abs(np.einsum("kji,kjl->kil", v, v) - np.eye(3)).max()
                if err > 1e-6 or np.any(np.linalg.det(v) <= 0):
                    raise ValueError("initial_state['rotation'] must be a rotation matrix")
            out[name] = v
        return out or None

    def _override_state(self, idx: np.ndarray, init: Mapping[str, np.ndarray]) -> None:
        k = len(idx)
        for name in ("position", "velocity", "rotation", "body_rates"):
            if name in init:
                sl = rec.PLANT_STATE.slice(name)
                self.X[idx, rec.X_STATE + sl.start:rec.X_STATE + sl.stop] = (
                    np.asarray(init[name]).reshape(k, sl.stop - sl.start))

    # ---- curriculum (shared settings changed between steps) -------------------------------
    def set_curriculum(self, reward_weights: Mapping[str, float] | None = None,
                       aggressiveness: float | None = None) -> None:
        """Change reward weights (from the next step on) and/or the track aggressiveness
        ``alpha`` in [0.05, 1] (from the next episode on): the family peak-speed range becomes
        ``(lo, lo + alpha (hi - lo))``, the family acceleration cap and the random smooth
        ``v_max``/``a_max`` are multiplied by ``alpha`` (1: the configured distribution), and
        so are the upper ends of the randomized wind speed and aerodynamic scale ranges
        (``randomize={"wind": ..., "aero_scale": ...}``, the same ``lo + alpha (hi - lo)``)."""
        g = self.cfg
        if reward_weights is not None:
            for k, v in reward_weights.items():
                if k not in rec.REWARD_TERMS:
                    raise ValueError(f"unknown reward weight {k!r}; known: {list(rec.REWARD_TERMS)}")
                g[rec.CFG_W + rec.REWARD_TERMS.index(k)] = _num(f"reward_weights[{k!r}]", v)
        if aggressiveness is not None:
            a = _num("aggressiveness", aggressiveness, lo=0.05, hi=1.0)
            t = self.config.track
            if t is None:
                raise ValueError("aggressiveness needs random tracks (track_options)")
            lo, hi = t.family_speed
            g[rec.CFG_T_FSPEED + 1] = lo + a * (hi - lo)
            g[rec.CFG_T_FACC] = a * t.family_acceleration
            g[rec.CFG_T_VMAX] = a * t.v_max
            g[rec.CFG_T_AMAX] = a * t.a_max
            r = self.config.randomization
            if r is not None and r.wind is not None:
                g[rec.CFG_R_WIND_SPEED + 1] = r.wind[0] + a * (r.wind[1] - r.wind[0])
            if r is not None and r.aero_scale is not None:
                g[rec.CFG_R_AERO + 2] = r.aero_scale[0] + a * (r.aero_scale[1] - r.aero_scale[0])

    # ---- action scaling (nominal airframe) ------------------------------------------------
    def measured_rates(self) -> np.ndarray:
        return self.X[:, rec.X_GYRO:rec.X_GYRO + 3]

    def action_to_wrench(self, a: np.ndarray, w_meas: np.ndarray):
        """(k, 4) normalized actions -> thrust (k,) N and torque (k, 3) N m (see the envs)."""
        g = self.cfg
        a = np.clip(np.asarray(a, dtype=np.float64), -1.0, 1.0)
        at = self.config.action_type
        if at == "motor_speeds":
            p = self.config.nominal_params
            n = g[rec.CFG_NMIN] + 0.5 * (a + 1.0) * (g[rec.CFG_NMAX] - g[rec.CFG_NMIN])
            w = (p.k_f * n * n) @ p.allocation_matrix.T
            return w[:, 0], w[:, 1:]
        f = 0.5 * (a[:, 0] + 1.0) * g[rec.CFG_MAX_THRUST]
        if at == "thrust_torque":
            return f, a[:, 1:] * g[rec.CFG_MAX_TORQUE:rec.CFG_MAX_TORQUE + 3]
        J = self._ctbr_inertia(a.shape[0])
        wc = a[:, 1:] * g[rec.CFG_CTBR_RATE:rec.CFG_CTBR_RATE + 3]
        e = g[rec.CFG_CTBR_GAIN:rec.CFG_CTBR_GAIN + 3] * (wc - w_meas)
        tau = np.einsum("nij,nj->ni", J, e) + np.cross(w_meas, np.einsum("nij,nj->ni", J, w_meas))
        return f, tau

    def _ctbr_inertia(self, k: int) -> np.ndarray:
        """(k, 3, 3) inertia of the ``ctbr`` rate loop: the nominal one, or each vehicle's true
        one (``ctbr_inertia="true"``; k must then be the number of vehicles)."""
        nominal = self.config.nominal_params.inertia
        if self.config.ctbr_inertia == "true":
            J = self.X[:, rec.X_PRM + rec.P_J:rec.X_PRM + rec.P_J + 9].reshape(-1, 3, 3).copy()
            J[J[:, 0, 0] <= 0.0] = nominal  # a row not reset yet holds no airframe
            return J
        return np.broadcast_to(nominal, (k, 3, 3))

    def wrench_to_action(self, f, tau, w_meas: np.ndarray) -> np.ndarray:
        """Inverse of ``action_to_wrench`` (clipped to [-1, 1]); float32 (k, 4)."""
        g = self.cfg
        f = np.asarray(f, dtype=np.float64).reshape(-1)
        tau = np.asarray(tau, dtype=np.float64).reshape(-1, 3)
        at = self.config.action_type
        k = max(f.shape[0], tau.shape[0])
        out = np.empty((k, 4))
        if at == "motor_speeds":
            p = self.config.nominal_params
            wr = np.concatenate([np.broadcast_to(f, (k,))[:, None],
                                 np.broadcast_to(tau, (k, 3))], axis=1)
            fi = np.clip(wr @ p.allocation_inverse.T, p.rotor_thrust_min, p.rotor_thrust_max)
            n = np.sqrt(fi / p.k_f)
            out[:] = 2.0 * (n - g[rec.CFG_NMIN]) / (g[rec.CFG_NMAX] - g[rec.CFG_NMIN]) - 1.0
        else:
            out[:, 0] = 2.0 * f / g[rec.CFG_MAX_THRUST] - 1.0
            if at == "thrust_torque":
                out[:, 1:] = tau / g[rec.CFG_MAX_TORQUE:rec.CFG_MAX_TORQUE + 3]
            else:
                J = self._ctbr_inertia(k)
                h = tau - np.cross(w_meas, np.einsum("nij,nj->ni", J, w_meas))
                e = np.linalg.solve(J, h[..., None])[..., 0]
                wc = w_meas + e / g[rec.CFG_CTBR_GAIN:rec.CFG_CTBR_GAIN + 3]
                out[:, 1:] = wc / g[rec.CFG_CTBR_RATE:rec.CFG_CTBR_RATE + 3]
        return np.clip(out, -1.0, 1.0).astype(np.float32)
