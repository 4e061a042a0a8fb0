"""Every packed record of the simulator, declared once (a leaf module: it imports nothing of the
project).

The compiled kernels pass per-vehicle data as packed float64 rows. Each row's layout is one
:class:`Record` below: an ordered list of named fields with their sizes, units and, for the
observation, their bounds. A record yields

- the integer offsets the kernels read as compile-time constants (``PLANT_STATE.offset("rotation")``,
  or the module constants derived here, e.g. ``S_ROT``),
- a name -> slice mapping (``PLANT_STATE.layout()``; the observation's is ``obs_layout()``),
- its size (``PLANT_STATE.size``), and for the observation its bounds (``OBSERVATION.bounds``).

Adding an entry to a record means adding its :class:`Field` here and writing it in the kernel
that fills it; every reader finds it by name. The records (``docs/DESIGN.md`` has the data flow):

``PLANT_STATE``   the rigid body and rotors (``quad_env.dynamics``)
``PLANT_PARAMS``  one airframe as the plant kernels read it (``dynamics.pack_params``)
``REFERENCE``     one sample of a trajectory (``quad_env.trajectories.eval_traj_into``)
``IMU_PARAMS`` / ``POSE_PARAMS`` / ``FILTER_PARAMS``  sensors and attitude filter
``WIND``          one vehicle's wind row (``quad_env.wind``)
``EVENT``         one parameter event (``quad_env.scenarios.ParamEvent``)
``OBSERVATION``   the environment's observation (float32), plus its optional blocks
``ENV_CONFIG``    the settings all vehicles of an env share (``envs.core`` packs it)
``VEHICLE``       everything an env keeps per vehicle between steps
``PLANT_INPUT``   one vehicle's plant command inside the env kernel
``COUNTERS``      one vehicle's RNG key and counters (uint64)
``INFO``          what an env step reports per vehicle (``info``)
"""

from __future__ import annotations

from typing import Any, Iterable, NamedTuple, Sequence

import numpy as np

__all__ = ["Field", "Record", "obs_layout"]


class Field(NamedTuple):
    """One named entry of a packed record.

    ``low`` / ``high`` (observation only) are numbers, or the name of an env-config attribute,
    optionally scaled: ``("max_body_rate", 1.5)``; ``high`` alone makes the bound symmetric.
    """

    name: str
    size: int
    doc: str = ""
    high: Any = None
    low: Any = None


class Record:
    """An ordered, named packed layout, declared once (offsets follow the declaration order)."""

    def __init__(self, name: str, fields: Iterable[Field | tuple]) -> None:
        self.name = name
        self.fields: tuple[Field, ...] = tuple(f if isinstance(f, Field) else Field(*f)
                                                for f in fields)
        self._offset: dict[str, int] = {}
        o = 0
        for f in self.fields:
            if f.name in self._offset:
                raise ValueError(f"record {name!r} declares {f.name!r} twice")
            if int(f.size) < 1:
                raise ValueError(f"record {name!r}: field {f.name!r} has size {f.size!r}")
            self._offset[f.name] = o
            o += int(f.size)
        #: number of floats in one row
        self.size = o

    def __repr__(self) -> str:
        return f"Record({self.name!r}, size={self.size}, fields={list(self.names)})"

    def __contains__(self, name: str) -> bool:
        return name in self._offset

    @property
    def names(self) -> tuple[str, ...]:
        return tuple(f.name for f in self.fields)

    def field(self, name: str) -> Field:
        return self.fields[self.names.index(self._known(name))]

    def _known(self, name: str) -> str:
        if name not in self._offset:
            raise KeyError(f"record {self.name!r} has no field {name!r}; "
                           f"fields: {', '.join(self.names)}")
        return name

    def offset(self, name: str) -> int:
        """Index of the field's first float in the row."""
        return self._offset[self._known(name)]

    def offsets(self, *names: str) -> tuple[int, ...]:
        """Offsets of the named fields (all fields, in order, when none is named)."""
        return tuple(self.offset(n) for n in (names or self.names))

    def slice(self, name: str) -> slice:
        o = self.offset(name)
        return slice(o, o + int(self.field(name).size))

    def layout(self, start: int = 0) -> dict[str, slice]:
        """name -> slice of every field (shifted by ``start``)."""
        return {f.name: slice(start + self._offset[f.name],
                              start + self._offset[f.name] + int(f.size)) for f in self.fields}

    def bounds(self, config: Any = None) -> tuple[np.ndarray, np.ndarray]:
        """(low, high) float64 arrays of the row: each field's declared bound, an attribute of
        ``config`` where the bound names one."""
        lo = np.zeros(self.size)
        hi = np.zeros(self.size)
        for f in self.fields:
            s = self.slice(f.name)
            h = _resolve(f.high, config, f.name)
            lo[s] = -h if f.low is None else _resolve(f.low, config, f.name)
            hi[s] = h
        return lo, hi



def _resolve(bound: Any, config: Any, field: str):
    if bound is None:
        return 0.0
    if isinstance(bound, str):
        bound = (bound, 1.0)
    if isinstance(bound, tuple) and bound and isinstance(bound[0], str):
        if config is None:
            raise ValueError(f"the bound of {field!r} needs the env config attribute {bound[0]!r}")
        return float(getattr(config, bound[0])) * float(bound[1])
    return np.asarray(bound, dtype=np.float64)


# ==============================================================================================
# Plant (quad_env.dynamics)
# ==============================================================================================
PLANT_STATE = Record("plant_state", [
    Field("position", 3, "p, inertial NED (m)"),
    Field("velocity", 3, "v, inertial NED (m/s)"),
    Field("rotation", 9, "R body FRD -> inertial, row-major"),
    Field("body_rates", 3, "w, body FRD (rad/s)"),
    Field("rotor_speeds", 4, "n_i (rad/s)"),
])
S_POS, S_VEL, S_ROT, S_RATE, S_ROTOR = PLANT_STATE.offsets()
STATE_DIM = PLANT_STATE.size

PLANT_PARAMS = Record("plant_params", [
    Field("mass", 1, "kg"),
    Field("inertia", 9, "J, body, row-major (kg m^2)"),
    Field("inertia_inverse", 9, "J^-1, row-major"),
    Field("k_f", 1, "rotor thrust coefficient (N s^2/rad^2)"),
    Field("k_tau", 1, "rotor drag-torque coefficient (N m s^2/rad^2)"),
    Field("rotor_speed_min", 1, "rad/s"),
    Field("rotor_speed_max", 1, "rad/s"),
    Field("motor_time_constant", 1, "s (0: no lag)"),
    Field("drag", 3, "linear body drag coefficients (kg/s)"),
    Field("allocation", 16, "A: rotor thrusts -> [f, tau], row-major"),
    Field("allocation_inverse", 16, "A^-1, row-major"),
    Field("gravity", 1, "m/s^2"),
    # aerodynamics (docs/AERODYNAMICS.md)
    Field("aero_on", 1, "1: the aerodynamic path runs"),
    Field("c_D", 3, "parasitic drag coefficients (kg/m)"),
    Field("k_d", 1, "rotor induced drag (N s/m per rad/s)"),
    Field("k_z", 1, "rotor vertical drag"),
    Field("k_h", 1, "translational lift"),
    Field("k_flap", 1, "blade flapping"),
    Field("ground_effect_on", 1, "1: ground effect"),
    Field("ground_effect_min_height", 1, "lowest height of the model (m)"),
    Field("rotor_radius_sq_16", 1, "(R/4)^2 (m^2)"),
    Field("rotor_positions", 12, "4 x 3, body FRD (m)"),
])
(P_MASS, P_J, P_JINV, P_KF, P_KTAU, P_NMIN, P_NMAX, P_TAU, P_DRAG, P_A, P_AINV, P_G,
 P_AERO, P_CD, P_KD, P_KZ, P_KH, P_KFLAP, P_GE, P_GE_ZMIN, P_GE_R4SQ, P_RPOS) = PLANT_PARAMS.offsets()
PARAM_DIM = PLANT_PARAMS.size

# ==============================================================================================
# Reference sample (quad_env.trajectories)
# ==============================================================================================
REFERENCE = Record("reference", [
    Field("position", 3, "p_ref (m)"),
    Field("velocity", 3, "p_ref' (m/s)"),
    Field("acceleration", 3, "p_ref'' (m/s^2)"),
    Field("jerk", 3, "p_ref''' (m/s^3)"),
    Field("snap", 3, "p_ref'''' (m/s^4)"),
    Field("yaw", 1, "psi (rad)"),
    Field("yaw_rate", 1, "rad/s"),
    Field("yaw_acc", 1, "rad/s^2"),
    Field("attitude_mode", 1, "1: attitude-only segment (R_d, w_d, w_d' below)"),
    Field("att_rotation", 9, "R_d, row-major"),
    Field("att_rates", 3, "w_d (rad/s)"),
    Field("att_acc", 3, "w_d' (rad/s^2)"),
])
(REF_O_POS, REF_O_VEL, REF_O_ACC, REF_O_JERK, REF_O_SNAP, REF_O_YAW, REF_O_YAW_RATE,
 REF_O_YAW_ACC, REF_O_MODE, REF_O_RD, REF_O_WD, REF_O_WDD) = REFERENCE.offsets()
TRAJ_OUT = REFERENCE.size
TRAJ_PARAMS = 64  # floats of one encoded trajectory's coefficients (code-specific contents)

# ==============================================================================================
# Sensors and attitude filter (quad_env.sensors)
# ==============================================================================================
IMU_PARAMS = Record("imu_params", [
    Field("accel_bias", 3, "initial accelerometer bias (m/s^2)"),
    Field("gyro_bias", 3, "initial gyro bias (rad/s)"),
    Field("accel_std", 3, "white-noise std per sample, sqrt(PSD/Ts) (m/s^2)"),
    Field("gyro_std", 3, "white-noise std per sample (rad/s)"),
    Field("accel_walk", 3, "bias-walk std per sample, sqrt(PSD_w Ts) (m/s^2)"),
    Field("gyro_walk", 3, "bias-walk std per sample (rad/s)"),
    Field("accel_range", 1, "saturation (m/s^2), may be inf"),
    Field("gyro_range", 1, "saturation (rad/s), may be inf"),
])
(IMU_ACCEL_BIAS, IMU_GYRO_BIAS, IMU_ACCEL_STD, IMU_GYRO_STD, IMU_ACCEL_WALK, IMU_GYRO_WALK,
 IMU_ACCEL_RANGE, IMU_GYRO_RANGE) = IMU_PARAMS.offsets()
IMU_NPARAM = IMU_PARAMS.size
IMU_STATE = Record("imu_state", [
    Field("accel_walk", 3, "accelerometer bias random walk (m/s^2)"),
    Field("gyro_walk", 3, "gyro bias random walk (rad/s)"),
])
IMU_NSTATE = IMU_STATE.size

POSE_PARAMS = Record("pose_params", [
    Field("position_std", 3, "m"),
    Field("velocity_std", 3, "m/s"),
    Field("attitude_std", 3, "rad, per inertial axis"),
])
POSE_POSITION_STD, POSE_VELOCITY_STD, POSE_ATTITUDE_STD = POSE_PARAMS.offsets()
POSE_NPARAM = POSE_PARAMS.size

FILTER_PARAMS = Record("filter_params", [
    Field("dt", 1, "update period (s)"),
    Field("accel_gain", 1, "k_a (rad/s)"),
    Field("heading_gain", 1, "k_h (rad/s)"),
    Field("bias_gain", 1, "k_i (1/s^2)"),
    Field("accel_gate", 1, "m/s^2, may be inf"),
    Field("gravity", 1, "m/s^2"),
    Field("bias_limit", 1, "rad/s, may be inf"),
])
(CF_DT, CF_ACCEL_GAIN, CF_HEADING_GAIN, CF_BIAS_GAIN, CF_ACCEL_GATE, CF_GRAVITY,
 CF_BIAS_LIMIT) = FILTER_PARAMS.offsets()
CF_NPARAM = FILTER_PARAMS.size

# ==============================================================================================
# Wind row (quad_env.wind)
# ==============================================================================================
MAX_GUSTS = 4
GUST = Record("gust", [Field("start", 1, "s"), Field("duration", 1, "s"),
                       Field("amplitude", 3, "m/s, inertial NED")])
GUSTD = GUST.size
SECOND_ORDER_FILTER = Record("second_order_filter", [
    Field(n, 1) for n in ("e", "he", "q00", "q10", "q11", "y1", "y2", "p00", "p10", "p11")])
WIND = Record("wind", [
    Field("on", 1, "1: any component"),
    Field("constant", 3, "m/s"),
    Field("sin_amplitude", 3, "m/s"),
    Field("sin_omega", 1, "rad/s"),
    Field("sin_phase", 3, "rad"),
    Field("n_gusts", 1),
    Field("gusts", MAX_GUSTS * GUSTD, "MAX_GUSTS x GUST"),
    Field("dryden_on", 1),
    Field("dryden_sigma", 3, "sigma_u, sigma_v, sigma_w (m/s)"),
    Field("dryden_length", 3, "L_u, L_v, L_w (m)"),
    Field("dryden_airspeed", 1, "V (m/s)"),
    Field("dryden_heading", 2, "cos, sin of the mean-wind heading"),
    Field("dt", 1, "sample period (s)"),
    Field("filter_u", 2, "a, b of u_{k+1} = a u_k + b n"),
    Field("filter_v", SECOND_ORDER_FILTER.size, "second-order filter (v)"),
    Field("filter_w", SECOND_ORDER_FILTER.size, "second-order filter (w)"),
    Field("filter_state", 5, "u, v1, v2, w1, w2"),
    Field("wind", 3, "the wind in force over the current control period (m/s, NED)"),
])
(W_ON, W_CONST, W_SIN_AMP, W_SIN_OMEGA, W_SIN_PHASE, W_NGUST, W_GUST, W_DRY_ON, W_DRY_SIGMA,
 W_DRY_L, W_DRY_V, W_DRY_DIR, W_DT, W_CU, W_CV, W_CW, W_X, W_OUT) = WIND.offsets()
WIND_DIM = WIND.size

# ==============================================================================================
# Parameter events (quad_env.scenarios.ParamEvent); NaN = field not changed
# ==============================================================================================
MAX_EVENTS = 8
#: the parameters an event may change (each a field of ``PLANT_PARAMS`` of the same name)
EVENT_PARAMS = Record("event_params", [
    Field("mass", 1, "kg"),
    Field("inertia", 9, "kg m^2, row-major"),
    Field("k_f", 1),
    Field("k_tau", 1),
    Field("motor_time_constant", 1, "s"),
])
B_MASS, B_J, B_KF, B_KTAU, B_TAU = EVENT_PARAMS.offsets()
EVENT = Record("event", [
    Field("time", 1, "s"),
    Field("ramp", 1, "ramp duration (s); 0: a jump"),
    *EVENT_PARAMS.fields,
])
EV_TIME, EV_RAMP, EV_MASS, EV_J, EV_KF, EV_KTAU, EV_TAU = EVENT.offsets()
EVD = EVENT.size

# ==============================================================================================
# Observation (float32): the base record, then the optional blocks of ``obs_layout``
# ==============================================================================================
OBSERVATION = Record("observation", [
    Field("position_error", 3, "p - p_ref, inertial (m)", high="position_error_bound"),
    Field("velocity_error", 3, "v - p_ref', inertial (m/s)", high="max_velocity_error"),
    Field("rotation", 9, "R, row-major (estimate with an IMU)", high=1.0),
    Field("body_rates", 3, "w, body (rad/s; gyro minus bias estimate with an IMU)",
          high=("max_body_rate", 1.5)),
    Field("ref_acceleration", 3, "p_ref'' (m/s^2)", high=50.0),
    Field("ref_jerk", 3, "p_ref''' (m/s^3)", high=500.0),
    Field("ref_snap", 3, "p_ref'''' (m/s^4)", high=5000.0),
    Field("ref_yaw", 3, "psi, psi', psi'' (rad, rad/s, rad/s^2)", high=(100.0, 50.0, 500.0)),
    Field("att_ref_rotation", 9, "R_d of attitude-only segments, row-major", high=1.0),
    Field("att_ref_rates", 3, "w_d (rad/s)", high=50.0),
    Field("att_ref_acc", 3, "w_d' (rad/s^2)", high=1000.0),
    Field("attitude_mode", 1, "1 in attitude-only segments", high=1.0, low=0.0),
    Field("previous_action", 4, "the previous (clipped) action", high=1.0),
])
(O_PERR, O_VERR, O_ROT, O_RATES, O_ACC, O_JERK, O_SNAP, O_YAW, O_RD, O_WD, O_WDD, O_MODE,
 O_PREV) = OBSERVATION.offsets()
OBS_DIM = OBSERVATION.size
OBS_LAYOUT = OBSERVATION.layout()

#: the privileged block (last, so that an asymmetric actor-critic can hide it from the actor)
PRIVILEGED_TIME_CAP = 30.0  # s: the value when no event is ahead
PRIVILEGED = Record("privileged", [
    Field("privileged_mass", 1, "log(m / m_nominal) of the true mass in force", high=10.0),
    Field("privileged_inertia", 3, "log(J_kk / J_nominal_kk), diagonal", high=10.0),
    Field("privileged_motor_lag", 1, "motor time constant in force (s)", high=10.0, low=0.0),
    Field("privileged_time_to_event", 1, "time to the next parameter event (s), capped",
          high=PRIVILEGED_TIME_CAP, low=0.0),
    Field("privileged_wind", 3, "the wind over the last control period (m/s, NED)", high=100.0),
])
PRV_MASS, PRV_INERTIA, PRV_MOTOR_LAG, PRV_TIME_TO_EVENT, PRV_WIND = PRIVILEGED.offsets()
PRIVILEGED_FIELDS = tuple((f.name, f.size) for f in PRIVILEGED.fields)
PRIVILEGED_DIM = PRIVILEGED.size



# ==============================================================================================
# Environment kernel (quad_env.envs.task): codes, per-vehicle rows, the shared config, info
# ==============================================================================================
ACTION_TYPES = ("thrust_torque", "motor_speeds", "ctbr")
TERMINATION_REASONS = (None, "non_finite", "crash", "body_rate_limit", "out_of_bounds",
                       "invalid_action")
REWARD_TERMS = ("alive", "position", "velocity", "attitude", "smoothness", "termination",
                "position_squared", "position_exp", "tilt")
N_TERMS = len(REWARD_TERMS)
(T_ALIVE, T_POSITION, T_VELOCITY, T_ATTITUDE, T_SMOOTHNESS, T_TERMINATION, T_POSITION_SQUARED,
 T_POSITION_EXP, T_TILT) = range(N_TERMS)  # the termination term is not averaged over held periods

PLANT_INPUT = Record("plant_input", [
    Field("command", 4, "wrench [f, tau] (N, N m) or rotor speeds (rad/s), per the mode"),
    Field("external_force", 3, "inertial (N)"),
    Field("external_torque", 3, "body (N m)"),
    Field("rotor_speed_cmd", 4, "rad/s"),
])
U_CMD, U_FE, U_TE, U_NCMD = PLANT_INPUT.offsets()
UD = PLANT_INPUT.size

COUNTERS = Record("counters", [  # uint64
    Field("key", 1, "counter-based RNG key (quad_env.rng)"),
    Field("episode", 1), Field("step", 1), Field("done", 1, "1: ended at the last call"),
])
C_KEY, C_EPISODE, C_STEP, C_DONE = COUNTERS.offsets()
CD = COUNTERS.size

VEHICLE = Record("vehicle", [
    Field("plant_state", STATE_DIM, 'p v R w n (dynamics layout)'),
    Field("params", PARAM_DIM, 'true parameters in force (dynamics layout)'),
    Field("n_events", 1, 'events in the table'),
    Field("saturated", 1),
    Field("applied_wrench", 4, '[f, tau] the rotors gave (N, N m)'),
    Field("specific_force", 3, 'true specific force at the end of the last period'),
    Field("accel", 3, 'accelerometer reading (or true specific force)'),
    Field("gyro", 3, 'body rates as observed (gyro - bias estimate, or true)'),
    Field("previous_action", 4, 'previous (clipped) action'),
    Field("imu_state", IMU_NSTATE, 'IMU bias random walks'),
    Field("gyro_bias_estimate", 3),
    Field("rotation_estimate", 9),
    Field("traj_code", 1),
    Field("traj_coefficients", TRAJ_PARAMS),
    Field("imu_params", IMU_NPARAM),
    Field("base", EVENT_PARAMS.size, 'the event-changed parameters at t = 0 (EVENT_PARAMS)'),
    Field("events", MAX_EVENTS * EVD),
    Field("aero", 6, 'aerodynamic force and moment (body) at the end of the last period'),
    Field("wind", WIND_DIM, "the vehicle's wind row (quad_env.wind)"),
])
(X_STATE, X_PRM, X_NEV, X_SAT, X_WRENCH, X_SF, X_ACC, X_GYRO, X_PREV, X_WALK, X_BHAT, X_RHAT,
 X_CODE, X_COEF, X_IMU, X_BASE, X_EV, X_AERO, X_WIND) = VEHICLE.offsets()

INFO = Record("info", [
    Field("reward", 1),
    Field("reward_terms", N_TERMS),
    Field("termination", 1, 'TERMINATION_REASONS index'),
    Field("time", 1),
    Field("mass", 1),
    Field("inertia", 9),
    Field("applied_wrench", 4),
    Field("saturated", 1),
    Field("position_error", 3),
    Field("plant_state", STATE_DIM),
    Field("reference", TRAJ_OUT),
    Field("wind", 3),
    Field("aero", 6),
])
(Y_REWARD, Y_TERMS, Y_CODE, Y_TIME, Y_MASS, Y_J, Y_WRENCH, Y_SAT, Y_PERR, Y_STATE, Y_REF,
 Y_WIND, Y_AERO) = INFO.offsets()

ENV_CONFIG = Record("env_config", [
    Field("dt", 1),
    Field("substeps", 1),
    Field("action", 1),
    Field("maxsteps", 1, '0: no truncation'),
    Field("autoreset", 1),
    Field("max_thrust", 1, 'nominal'),
    Field("max_torque", 3, 'nominal'),
    Field("nmin", 1),
    Field("nmax", 1),
    Field("jnom", 9),
    Field("ctbr_rate", 3, 'max body-rate command (rad/s)'),
    Field("ctbr_gain", 3, 'inner loop gain (1/s)'),
    Field("prm", PARAM_DIM, 'true airframe at t = 0 before randomization'),
    Field("spin", 4, 'rotor spin directions s_i'),
    Field("imu_on", 1),
    Field("imu", IMU_NPARAM),
    Field("est", 1, '1: complementary filter, 2: pose-corrected filter'),
    Field("cf", CF_NPARAM),
    Field("w", N_TERMS, 'reward weights, in REWARD_TERMS order'),
    Field("max_perr", 1),
    Field("max_verr", 1),
    Field("max_rate", 1),
    Field("ground_on", 1),
    Field("ground_z", 1),
    Field("low", OBS_DIM),
    Field("high", OBS_DIM),
    Field("init_p", 3),
    Field("init_v", 3),
    Field("init_r", 9),
    Field("init_w", 3),
    Field("init_ref", 1, "1: start at the reference's position at t = 0"),
    Field("wind", WIND_DIM, 'the wind row every episode starts from'),
    Field("r_wind", 1, '1: randomize the wind per episode'),
    Field("r_wind_speed", 2, 'its mean speed range (m/s); Dryden W20 the same'),
    Field("r_wind_alt", 1, 'altitude of the randomized Dryden turbulence (m)'),
    Field("wind_on", 1, '1: some vehicle has wind (configured or randomized)'),
    Field("rand", 1),
    Field("r_mass", 2, 'scale range'),
    Field("r_j", 2, 'scale range (log-uniform common factor)'),
    Field("r_jspread", 1, 'per-axis relative jitter'),
    Field("r_kf", 2),
    Field("r_tau", 2, 'absolute (s)'),
    Field("r_min_tw", 1),
    Field("r_ev_p", 1),
    Field("r_ev_t", 2, 'absolute times (s)'),
    Field("r_ev_jump", 1, 'probability of a jump (else ramp)'),
    Field("r_ev_ramp", 2, 'ramp duration range (s)'),
    Field("r_init", 4, 'offsets: position (m), velocity (m/s), attitude (rad), rates (rad/s)'),
    Field("track", 1),
    Field("t_vmax", 1),
    Field("t_amax", 1),
    Field("t_p0", 3),
    Field("t_yaw0", 1),
    Field("t_start", 1),
    Field("t_extent", 3),
    Field("t_omin", 1),
    Field("t_omax", 1),
    Field("t_yawmax", 1),
    Field("t_yawrate", 1),
    Field("t_imin", 1),
    Field("code", 1),
    Field("coef", TRAJ_PARAMS),
    Field("nev", 1),
    Field("ev", MAX_EVENTS * EVD),
    Field("pv_k", 1, 'preview points K'),
    Field("pv_dt", 1, 'preview spacing (s)'),
    Field("hist", 1, 'action history length H (per-vehicle ring at X[:, XD:XD + 4 H])'),
    Field("rate_hist", 1, 'rate history length H_w (ring at X[:, XD + 4 H:XD + 4 H + 3 H_w])'),
    Field("priv", 1, '1: privileged block on'),
    Field("repeat", 1, 'control periods per env step (action hold), >= 1'),
    Field("exp_scale", 1, 's of the bounded tracking term exp(-|e_p| / s) (m)'),
    Field("t_fam", 3, 'track family weights: random smooth, helix, figure-8'),
    Field("t_fspeed", 2, 'family peak-speed range (m/s)'),
    Field("t_facc", 1, 'family peak-acceleration cap (m/s^2)'),
    Field("t_fstart", 2, "family start-time range (s): the reference's velocity step"),
    Field("t_fscale", 2, 'family size range (m)'),
    Field("r_aero", 3, '1: scale the aerodynamic coefficients per episode; the scale range'),
    Field("r_ev_start", 1, "share of the random events placed at the random track's start"),
    Field("r_ev_j", 2, "inertia scale range of a random event's new inertia"),
    Field("ctbr_true_j", 1, "1: the ctbr rate loop uses the true inertia (else the nominal)"),
    Field("catch_up", 2, "the position end after the reference's start (m) and for how long "
          "(s); 0 s: off"),
    Field("t_fminalt", 1, "family helices stay at least this high (m); NaN: no cap"),
    Field("tilt_cost_angle", 1, "tilt (rad) above which the tilt reward term costs"),
    Field("tilt_stopping", 1, "1: the tilt term counts the tilt at which the roll and pitch "
          "rates can be stopped"),
])
(CFG_DT, CFG_SUBSTEPS, CFG_ACTION, CFG_MAXSTEPS, CFG_AUTORESET, CFG_MAX_THRUST, CFG_MAX_TORQUE,
 CFG_NMIN, CFG_NMAX, CFG_JNOM, CFG_CTBR_RATE, CFG_CTBR_GAIN, CFG_PRM, CFG_SPIN, CFG_IMU_ON,
 CFG_IMU, CFG_EST, CFG_CF, CFG_W, CFG_MAX_PERR, CFG_MAX_VERR, CFG_MAX_RATE, CFG_GROUND_ON,
 CFG_GROUND_Z, CFG_LOW, CFG_HIGH, CFG_INIT_P, CFG_INIT_V, CFG_INIT_R, CFG_INIT_W, CFG_INIT_REF,
 CFG_WIND, CFG_R_WIND, CFG_R_WIND_SPEED, CFG_R_WIND_ALT, CFG_WIND_ON, CFG_RAND, CFG_R_MASS,
 CFG_R_J, CFG_R_JSPREAD, CFG_R_KF, CFG_R_TAU, CFG_R_MIN_TW, CFG_R_EV_P, CFG_R_EV_T,
 CFG_R_EV_JUMP, CFG_R_EV_RAMP, CFG_R_INIT, CFG_TRACK, CFG_T_VMAX, CFG_T_AMAX, CFG_T_P0,
 CFG_T_YAW0, CFG_T_START, CFG_T_EXTENT, CFG_T_OMIN, CFG_T_OMAX, CFG_T_YAWMAX, CFG_T_YAWRATE,
 CFG_T_IMIN, CFG_CODE, CFG_COEF, CFG_NEV, CFG_EV, CFG_PV_K, CFG_PV_DT, CFG_HIST, CFG_RATE_HIST,
 CFG_PRIV,
 CFG_REPEAT, CFG_EXP_SCALE, CFG_T_FAM, CFG_T_FSPEED, CFG_T_FACC, CFG_T_FSTART, CFG_T_FSCALE,
 CFG_R_AERO, CFG_R_EV_START, CFG_R_EV_J, CFG_CTBR_TRUE_J, CFG_CATCH_UP,
 CFG_T_FMINALT, CFG_TILT_COST_ANGLE, CFG_TILT_STOPPING) = ENV_CONFIG.offsets()

# codes of the env kernel
OP_STEP, OP_RESET, OP_OBSERVE, OP_REMEASURE = 0, 1, 2, 3  # what the env kernel does to a vehicle
AR_NEXT, AR_SAME, AR_DISABLED = 0, 1, 2  # autoreset: next step, same step, none
ACT_THRUST_TORQUE, ACT_MOTOR_SPEEDS, ACT_CTBR = range(len(ACTION_TYPES))

(TERM_NONE, TERM_NON_FINITE, TERM_CRASH, TERM_BODY_RATE, TERM_OUT_OF_BOUNDS,
 TERM_INVALID) = range(len(TERMINATION_REASONS))


# scratch vector of a thread block (float64, SCRATCH.size per block)
SCRATCH = Record("env_kernel_scratch", [
    Field("command", 4), Field("external_force", 3), Field("external_torque", 3),
    Field("specific_force", 3), Field("rotor_speed_cmd", 4),
    Field("reference", TRAJ_OUT),
    Field("tmp", 40, "short-lived values inside one helper"),
    Field("matrix", 16, "a 3x3 (or 4x4 inverse) work matrix"),
    Field("raw_obs", OBS_DIM, "the base observation before clipping"),
    Field("preview_reference", TRAJ_OUT, "a second reference sample (preview)"),
    Field("term_sums", N_TERMS, "reward-term sums over held control periods"),
    Field("zero", 3, "a zero 3-vector (no external force, torque or wind)"),
    Field("state_rate", STATE_DIM, "a plant-state derivative"),
])
(WK_CMD, WK_FE, WK_TE, WK_SF, WK_NCMD, WK_REF, WK_TMP, WK_M3, WK_RAW, WK_PV, WK_SUM, WK_ZERO,
 WK_DY) = SCRATCH.offsets()
WK = SCRATCH.size

# the plant state's fields inside the vehicle row
X_POS, X_VEL, X_ROT, X_RATE, X_ROTOR = (X_STATE + o for o in PLANT_STATE.offsets())
XD = VEHICLE.size  # + 4 H + 3 H_w floats of the action- and rate-history rings when on
YD = INFO.size
GD = ENV_CONFIG.size  # + the bounds of the optional observation entries (low, then high)


def optional_blocks(preview_steps: int = 0, action_history: int = 0,
                    privileged: bool = False, rate_history: int = 0) -> Record:
    """The optional observation entries that follow the base record, in order."""
    k = int(preview_steps)
    h = int(action_history)
    hw = int(rate_history)
    fields: list[Field] = []
    if k > 0:
        fields.append(Field("preview_position", 3 * k,
                            "p_ref(t + i dt_preview) - p, body, i = 1..K (m)", high=100.0))
        fields.append(Field("preview_velocity", 3 * k,
                            "p_ref'(t + i dt_preview) - v, body (m/s)", high=100.0))
    if h > 0:
        fields.append(Field("action_history", 4 * h, "past actions, most recent first", high=1.0))
    if hw > 0:
        fields.append(Field("rate_history", 3 * hw, "the body_rates entries of the past "
                            "decisions, most recent first (rad/s)", high=("max_body_rate", 1.5)))
    if privileged:
        fields.extend(PRIVILEGED.fields)
    return Record("observation_options", fields)


def obs_layout(preview_steps: int = 0, action_history: int = 0,
               privileged: bool = False, rate_history: int = 0) -> dict[str, slice]:
    """The observation layout (name -> slice) with the optional blocks: ``preview_position``
    and ``preview_velocity`` (3 per preview point, body frame), ``action_history`` (4 per past
    action, most recent first), ``rate_history`` (3 per past decision, most recent first), then
    the ``privileged`` block (one slice over all of it, and one per field of ``PRIVILEGED``).
    With no option on it is ``OBS_LAYOUT``."""
    out = dict(OBS_LAYOUT)
    extra = optional_blocks(preview_steps, action_history, privileged, rate_history)
    out.update(extra.layout(OBS_DIM))
    if privileged:
        o = OBS_DIM + extra.offset(PRIVILEGED.names[0])
        out["privileged"] = slice(o, o + PRIVILEGED_DIM)
    return out


def obs_bounds(config: Any, preview_steps: int = 0, action_history: int = 0,
               privileged: bool = False, rate_history: int = 0) -> tuple[np.ndarray, np.ndarray]:
    """(low, high) of the whole observation, float32, the config's limits filled in."""
    lo, hi = OBSERVATION.bounds(config)
    xlo, xhi = optional_blocks(preview_steps, action_history, privileged,
                               rate_history).bounds(config)
    return (np.concatenate([lo, xlo]).astype(np.float32),
            np.concatenate([hi, xhi]).astype(np.float32))


def select_indices(layout: dict[str, slice], names: Sequence[str]) -> np.ndarray:
    """Indices into an observation of ``layout`` that gather the named entries in order (how a
    policy trained on one layout reads an observation of another)."""
    missing = [n for n in names if n not in layout]
    if missing:
        raise KeyError(f"the observation has no entries {missing}; it has {sorted(layout)}")
    return np.concatenate([np.arange(layout[n].start, layout[n].stop) for n in names])


def layout_fields(layout: dict[str, slice]) -> list[tuple[str, int]]:
    """(name, size) of a layout's entries in observation order, without the umbrella
    ``privileged`` slice (what a model records of the observation it was trained on)."""
    items = [(n, s) for n, s in layout.items() if n != "privileged"]
    items.sort(key=lambda kv: kv[1].start)
    return [(n, s.stop - s.start) for n, s in items]


