"""Env kernel, measurement and observation: IMU and attitude filter, the observation (base
record and optional blocks), reward terms, termination (compiled; called by
``quad_env.envs.task``)."""

from __future__ import annotations

import math

import numba as nb

from quad_env import wind as W
from quad_env.sensors import cf_update_into, imu_measure_into, pose_cf_update_into
from quad_env.trajectories import eval_traj_into, start_time_of
from quad_env.records import (  # the packed layouts (declared once)
    CFG_CATCH_UP, CFG_CF, CFG_DT, CFG_EST, CFG_EXP_SCALE, CFG_GROUND_ON, CFG_GROUND_Z, CFG_HIGH,
    CFG_HIST, CFG_RATE_HIST, CFG_IMU_ON, CFG_LOW, CFG_MAXSTEPS, CFG_MAX_PERR, CFG_MAX_RATE, CFG_MAX_VERR,
    CFG_PRIV, CFG_PRM, CFG_PV_DT, CFG_PV_K, CFG_TILT_COST_ANGLE, CFG_TILT_STOPPING, CFG_W, CFG_WIND_ON, CF_NPARAM, C_EPISODE, C_KEY, C_STEP, EVD, EV_TIME, GD,
    IMU_NPARAM, IMU_NSTATE, N_TERMS, OBS_DIM, O_ACC, O_MODE, O_PERR, O_PREV, O_RATES, O_RD, O_ROT,
    O_VERR, PRIVILEGED_TIME_CAP, PRV_INERTIA, PRV_MASS, PRV_MOTOR_LAG, PRV_TIME_TO_EVENT, PRV_WIND,
    P_A, P_AERO, P_J, P_KF, P_MASS, P_NMAX, P_NMIN, P_TAU, REF_O_ACC, REF_O_MODE, REF_O_POS, REF_O_RD, REF_O_VEL, STATE_DIM,
    TERM_BODY_RATE, TERM_CRASH, TERM_INVALID, TERM_NONE, TERM_NON_FINITE, TERM_OUT_OF_BOUNDS,
    TRAJ_OUT, TRAJ_PARAMS, T_ALIVE, T_ATTITUDE, T_POSITION, T_POSITION_EXP, T_POSITION_SQUARED,
    T_SMOOTHNESS, T_TERMINATION, T_TILT, T_VELOCITY, WK_M3, WK_PV, WK_RAW, WK_REF, XD, X_ACC, X_AERO,
    X_BHAT, X_CODE, X_COEF, X_EV, X_GYRO, X_IMU, X_NEV, X_POS, X_PREV, X_PRM, X_RATE, X_RHAT,
    X_ROT, X_SAT, X_SF, X_STATE, X_VEL, X_WALK, X_WIND, X_WRENCH, Y_AERO, Y_CODE, Y_J, Y_MASS,
    Y_PERR, Y_REF, Y_REWARD, Y_SAT, Y_STATE, Y_TERMS, Y_TIME, Y_WIND, Y_WRENCH,
)

_JIT = dict(cache=True, nogil=True, error_model="numpy")


# ---------------------------------------------------------------------------------------------
# Measurement and observation
# ---------------------------------------------------------------------------------------------
@nb.njit(**_JIT)
def _measure(x, C, i, cfg, wk):
    """IMU sample (at the current step counter) and filter update."""
    if cfg[CFG_IMU_ON] > 0.0:
        imu_measure_into(
            x[X_SF:X_SF + 3], x[X_RATE:X_RATE + 3], x[X_IMU:X_IMU + IMU_NPARAM],
            x[X_WALK:X_WALK + IMU_NSTATE], C[i, C_KEY], C[i, C_EPISODE], C[i, C_STEP],
            x[X_ACC:X_ACC + 3], x[X_GYRO:X_GYRO + 3],
        )
    else:
        for k in range(3):
            x[X_ACC + k] = x[X_SF + k]
            x[X_GYRO + k] = x[X_RATE + k]
    if cfg[CFG_EST] > 0.0:
        if C[i, C_STEP] > 0:
            Rh = x[X_RHAT:X_RHAT + 9].reshape((3, 3))
            H = x[X_ROT:X_ROT + 9].reshape((3, 3))
            work = wk[WK_M3:WK_M3 + 9].reshape((3, 3))
            if cfg[CFG_EST] > 1.5:  # "pose": full attitude from the pose sensor (exact here)
                pose_cf_update_into(Rh, x[X_BHAT:X_BHAT + 3], x[X_GYRO:X_GYRO + 3], H, True,
                                    cfg[CFG_CF:CFG_CF + CF_NPARAM], work)
            else:
                cf_update_into(Rh, x[X_BHAT:X_BHAT + 3], x[X_GYRO:X_GYRO + 3],
                               x[X_ACC:X_ACC + 3], H, True, True, cfg[CFG_CF:CFG_CF + CF_NPARAM],
                               work)
        for k in range(3):
            x[X_GYRO + k] -= x[X_BHAT + k]


@nb.njit(inline="always", **_JIT)
def _tracking_errors(x, ref):
    """``p - p_ref`` and ``v - p_ref'`` (inertial) of the vehicle row ``x``, six floats."""
    return (x[X_POS] - ref[REF_O_POS], x[X_POS + 1] - ref[REF_O_POS + 1],
            x[X_POS + 2] - ref[REF_O_POS + 2], x[X_VEL] - ref[REF_O_VEL],
            x[X_VEL + 1] - ref[REF_O_VEL + 1], x[X_VEL + 2] - ref[REF_O_VEL + 2])


@nb.njit(inline="always", **_JIT)
def _base_observation(i, x, cfg, obs, ref, ep0, ep1, ep2, ev0, ev1, ev2, raw):
    """The base observation record of vehicle i: raw values into ``raw``, then one pass
    clipping into the box (non-finite -> 0) into ``obs[i, :OBS_DIM]``."""
    raw[O_PERR] = ep0
    raw[O_PERR + 1] = ep1
    raw[O_PERR + 2] = ep2
    raw[O_VERR] = ev0
    raw[O_VERR + 1] = ev1
    raw[O_VERR + 2] = ev2
    rsrc = X_RHAT if cfg[CFG_EST] > 0.0 else X_ROT
    for k in range(9):
        raw[O_ROT + k] = x[rsrc + k]
    for k in range(3):
        raw[O_RATES + k] = x[X_GYRO + k]
    for k in range(12):  # acc, jerk, snap, yaw and its two derivatives: in order in both records
        raw[O_ACC + k] = ref[REF_O_ACC + k]
    for k in range(15):  # R_d, w_d, w_d_dot: in order in both records
        raw[O_RD + k] = ref[REF_O_RD + k]
    raw[O_MODE] = ref[REF_O_MODE]
    for k in range(4):
        raw[O_PREV + k] = x[X_PREV + k]
    for k in range(OBS_DIM):
        v = raw[k]
        if not math.isfinite(v):
            v = 0.0
        lo = cfg[CFG_LOW + k]
        hi = cfg[CFG_HIGH + k]
        if v < lo:
            v = lo
        elif v > hi:
            v = hi
        obs[i, k] = v


@nb.njit(inline="always", **_JIT)
def _termination(x, cfg, kind, finite, t, ep0, ep1, ep2, ev0, ev1, ev2):
    """The termination code (``records.TERMINATION_REASONS`` index) of this state at time
    ``t`` (s)."""
    if kind == 2:
        return TERM_INVALID
    if kind != 1 and kind != 3:
        return TERM_NONE
    if not finite:
        return TERM_NON_FINITE
    if cfg[CFG_GROUND_ON] > 0.0 and x[X_POS + 2] > cfg[CFG_GROUND_Z]:
        return TERM_CRASH
    if (abs(x[X_RATE]) > cfg[CFG_MAX_RATE] or abs(x[X_RATE + 1]) > cfg[CFG_MAX_RATE]
            or abs(x[X_RATE + 2]) > cfg[CFG_MAX_RATE]):
        return TERM_BODY_RATE
    max_perr = cfg[CFG_MAX_PERR]
    if cfg[CFG_CATCH_UP + 1] > 0.0:
        # NaN (no start) fails both comparisons: the plain bound
        since = t - start_time_of(int(x[X_CODE]), x[X_COEF:X_COEF + TRAJ_PARAMS])
        if since >= 0.0 and since < cfg[CFG_CATCH_UP + 1]:
            max_perr = cfg[CFG_CATCH_UP]
    if (math.sqrt(ep0 * ep0 + ep1 * ep1 + ep2 * ep2) > max_perr
            or math.sqrt(ev0 * ev0 + ev1 * ev1 + ev2 * ev2) > cfg[CFG_MAX_VERR]):
        return TERM_OUT_OF_BOUNDS
    return TERM_NONE


@nb.njit(inline="always", **_JIT)
def _attitude_angle(ref, x):
    """Angle of ``R_d^T R`` (the reference's attitude against the true one), rad."""
    tr = 0.0
    m0 = 0.0
    m1 = 0.0
    m2 = 0.0
    for a in range(3):
        for c in range(3):
            # M[a, c] = sum_r R_d[r, a] R[r, c]
            v = (ref[REF_O_RD + a] * x[X_ROT + c] + ref[REF_O_RD + 3 + a] * x[X_ROT + 3 + c]
                 + ref[REF_O_RD + 6 + a] * x[X_ROT + 6 + c])
            if a == c:
                tr += v
            elif a == 2 and c == 1:
                m0 += v
            elif a == 1 and c == 2:
                m0 -= v
            elif a == 0 and c == 2:
                m1 += v
            elif a == 2 and c == 0:
                m1 -= v
            elif a == 1 and c == 0:
                m2 += v
            else:
                m2 -= v
    return math.atan2(0.5 * math.sqrt(m0 * m0 + m1 * m1 + m2 * m2), 0.5 * (tr - 1.0))


@nb.njit(inline="always", **_JIT)
def _stopping_angle(x, tilt):
    """How much further the vehicle tilts (rad) before the rotors' full differential torque
    stops the tilt's growth: ``w_t^2 / (2 alpha)``, with ``w_t`` the body rate about the
    horizontal body axis ``u`` about which the tilt grows (``d tilt/dt = w . u``, from
    ``d R_33/dt = R_31 w_y - R_32 w_x``) and ``alpha`` the largest angular acceleration about
    ``u`` (per axis ``tau_max,k = (f_max - f_min) / 2 sum_i |A_k,i|``, true inertia, diagonal
    part); 0 while the tilt shrinks or at zero tilt."""
    s = math.sin(tilt)
    if s < 1e-9:
        return 0.0
    ux = x[X_ROT + 7] / s
    uy = -x[X_ROT + 6] / s
    w_t = ux * x[X_RATE] + uy * x[X_RATE + 1]
    if w_t <= 0.0:
        return 0.0
    p = X_PRM
    half_range = 0.5 * x[p + P_KF] * (x[p + P_NMAX] ** 2 - x[p + P_NMIN] ** 2)
    arm_x = 0.0
    arm_y = 0.0
    for i in range(4):
        arm_x += abs(x[p + P_A + 4 + i])
        arm_y += abs(x[p + P_A + 8 + i])
    # the torque along u is limited per axis: alpha |u_k| J_kk <= tau_max,k
    alpha = math.inf
    if abs(ux) > 1e-12:
        alpha = half_range * arm_x / (x[p + P_J] * abs(ux))
    if abs(uy) > 1e-12:
        alpha = min(alpha, half_range * arm_y / (x[p + P_J + 4] * abs(uy)))
    return w_t * w_t / (2.0 * alpha)


@nb.njit(inline="always", **_JIT)
def _reward_terms(y, x, cfg, ref, kind, finite, code, da2, ep0, ep1, ep2, ev0, ev1, ev2):
    """The reward terms (``records.REWARD_TERMS``) into ``y``; returns their sum."""
    for k in range(N_TERMS):
        y[Y_TERMS + k] = 0.0
    if (kind == 1 or kind == 3) and finite:
        ep = math.sqrt(ep0 * ep0 + ep1 * ep1 + ep2 * ep2)
        y[Y_TERMS + T_ALIVE] = cfg[CFG_W + T_ALIVE]
        y[Y_TERMS + T_POSITION] = -cfg[CFG_W + T_POSITION] * ep
        y[Y_TERMS + T_VELOCITY] = -cfg[CFG_W + T_VELOCITY] * math.sqrt(
            ev0 * ev0 + ev1 * ev1 + ev2 * ev2)
        if ref[REF_O_MODE] > 0.5 and cfg[CFG_W + T_ATTITUDE] != 0.0:
            y[Y_TERMS + T_ATTITUDE] = -cfg[CFG_W + T_ATTITUDE] * _attitude_angle(ref, x)
        y[Y_TERMS + T_SMOOTHNESS] = -cfg[CFG_W + T_SMOOTHNESS] * da2
        # the squared error: the per-step summand of the tracking MSE
        y[Y_TERMS + T_POSITION_SQUARED] = -cfg[CFG_W + T_POSITION_SQUARED] * (
            ep0 * ep0 + ep1 * ep1 + ep2 * ep2)
        # bounded tracking term in (0, w]: exp(-|e_p| / s)
        if cfg[CFG_W + T_POSITION_EXP] != 0.0:
            y[Y_TERMS + T_POSITION_EXP] = cfg[CFG_W + T_POSITION_EXP] * math.exp(
                -ep / cfg[CFG_EXP_SCALE])
        # tilt beyond the free angle: the body z axis's angle from the vertical, acos(R[2, 2])
        if cfg[CFG_W + T_TILT] != 0.0:
            tilt = math.acos(min(1.0, max(-1.0, x[X_ROT + 8])))
            if cfg[CFG_TILT_STOPPING] > 0.0:
                tilt += _stopping_angle(x, tilt)
            y[Y_TERMS + T_TILT] = -cfg[CFG_W + T_TILT] * max(0.0, tilt - cfg[CFG_TILT_COST_ANGLE])
    if code != TERM_NONE:
        y[Y_TERMS + T_TERMINATION] = -cfg[CFG_W + T_TERMINATION]
    r = 0.0
    for k in range(N_TERMS):
        r += y[Y_TERMS + k]
    y[Y_REWARD] = r
    return r


@nb.njit(inline="always", **_JIT)
def _info_outputs(y, x, cfg, ref, code, t, ep0, ep1, ep2):
    """What ``info`` reports (``records.INFO``) into ``y``."""
    y[Y_CODE] = code
    y[Y_TIME] = t
    y[Y_MASS] = x[X_PRM + P_MASS]
    for k in range(9):
        y[Y_J + k] = x[X_PRM + P_J + k]
    for k in range(4):
        y[Y_WRENCH + k] = x[X_WRENCH + k]
    y[Y_SAT] = x[X_SAT]
    y[Y_PERR] = ep0
    y[Y_PERR + 1] = ep1
    y[Y_PERR + 2] = ep2
    for k in range(STATE_DIM):
        y[Y_STATE + k] = x[X_STATE + k]
    for k in range(TRAJ_OUT):
        y[Y_REF + k] = ref[k]
    wind_on = cfg[CFG_WIND_ON] > 0.0
    for k in range(3):
        y[Y_WIND + k] = x[X_WIND + W.W_OUT + k] if wind_on else 0.0
    aero_on = x[X_PRM + P_AERO] != 0.0
    for k in range(6):
        y[Y_AERO + k] = x[X_AERO + k] if aero_on else 0.0


@nb.njit(**_JIT)
def _observe(i, X, C, cfg, obs, Y, rew, term, trunc, kind, da2, wk):
    """Reference, observation, info outputs, and (``kind`` 1: after a step, 2: after an invalid
    action) reward and termination. ``kind`` 0: a reset observation (reward 0, no ending);
    ``kind`` 3: as 1 for a held control period that is not the env step's last (the optional
    observation blocks are left for ``_observe_extras``)."""
    x = X[i]
    y = Y[i]
    step = C[i, C_STEP]
    t = float(step) * cfg[CFG_DT]
    ref = wk[WK_REF:WK_REF + TRAJ_OUT]
    eval_traj_into(int(x[X_CODE]), x[X_COEF:X_COEF + TRAJ_PARAMS], t, ref)
    finite = True
    for k in range(STATE_DIM):
        if not math.isfinite(x[X_STATE + k]):
            finite = False
            break
    ep0, ep1, ep2, ev0, ev1, ev2 = _tracking_errors(x, ref)
    _base_observation(i, x, cfg, obs, ref, ep0, ep1, ep2, ev0, ev1, ev2,
                      wk[WK_RAW:WK_RAW + OBS_DIM])
    if kind != 3 and obs.shape[1] > OBS_DIM:
        _observe_extras(i, X, C, cfg, obs, wk)
    code = _termination(x, cfg, kind, finite, t, ep0, ep1, ep2, ev0, ev1, ev2)
    rew[i] = _reward_terms(y, x, cfg, ref, kind, finite, code, da2, ep0, ep1, ep2, ev0, ev1, ev2)
    term[i] = code != TERM_NONE
    ms = cfg[CFG_MAXSTEPS]
    trunc[i] = kind != 0 and ms > 0.0 and float(step) >= ms
    _info_outputs(y, x, cfg, ref, code, t, ep0, ep1, ep2)


@nb.njit(inline="always", **_JIT)
def _put(obs, i, k, v, cfg, e):
    """obs[i, OBS_DIM + k] = v clipped into its bounds (non-finite -> 0)."""
    if not math.isfinite(v):
        v = 0.0
    lo = cfg[GD + k]
    hi = cfg[GD + e + k]
    if v < lo:
        v = lo
    elif v > hi:
        v = hi
    obs[i, OBS_DIM + k] = v


@nb.njit(**_JIT)
def _observe_extras(i, X, C, cfg, obs, wk):
    """The optional observation blocks (``obs_layout``) of vehicle i after entry ``OBS_DIM``:
    the reference preview ``R^T (p_ref(t + j dt) - p)``, ``R^T (v_ref(t + j dt) - v)`` for
    j = 1..K (``R`` the observed attitude, the estimate when an estimator is on), the action
    and rate histories, the privileged block (true parameters in force)."""
    x = X[i]
    e = obs.shape[1] - OBS_DIM
    t = float(C[i, C_STEP]) * cfg[CFG_DT]
    r = X_RHAT if cfg[CFG_EST] > 0.0 else X_ROT
    o = 0
    K = int(cfg[CFG_PV_K])
    if K > 0:
        ref = wk[WK_PV:WK_PV + TRAJ_OUT]
        code = int(x[X_CODE])
        for j in range(K):
            eval_traj_into(code, x[X_COEF:X_COEF + TRAJ_PARAMS], t + (j + 1) * cfg[CFG_PV_DT], ref)
            # ref - x = -(x - ref) exactly (IEEE subtraction is sign-symmetric)
            ep0, ep1, ep2, ev0, ev1, ev2 = _tracking_errors(x, ref)
            dp0, dp1, dp2, dv0, dv1, dv2 = -ep0, -ep1, -ep2, -ev0, -ev1, -ev2
            for c in range(3):
                # (R^T d)_c = sum_r R[r, c] d_r, R row-major
                _put(obs, i, o + 3 * j + c,
                     x[r + c] * dp0 + x[r + 3 + c] * dp1 + x[r + 6 + c] * dp2, cfg, e)
                _put(obs, i, o + 3 * K + 3 * j + c,
                     x[r + c] * dv0 + x[r + 3 + c] * dv1 + x[r + 6 + c] * dv2, cfg, e)
        o += 6 * K
    n_hist = 4 * int(cfg[CFG_HIST]) + 3 * int(cfg[CFG_RATE_HIST])
    for k in range(n_hist):  # the action- and rate-history rings, in observation order
        _put(obs, i, o + k, x[XD + k], cfg, e)
    o += n_hist
    if cfg[CFG_PRIV] > 0.0:
        _put(obs, i, o + PRV_MASS, math.log(x[X_PRM + P_MASS] / cfg[CFG_PRM + P_MASS]), cfg, e)
        for k in range(3):
            _put(obs, i, o + PRV_INERTIA + k,
                 math.log(x[X_PRM + P_J + 4 * k] / cfg[CFG_PRM + P_J + 4 * k]), cfg, e)
        _put(obs, i, o + PRV_MOTOR_LAG, x[X_PRM + P_TAU], cfg, e)
        dt_next = PRIVILEGED_TIME_CAP
        for ev in range(int(x[X_NEV])):
            te = x[X_EV + ev * EVD + EV_TIME]
            if te > t and te - t < dt_next:
                dt_next = te - t
        _put(obs, i, o + PRV_TIME_TO_EVENT, dt_next, cfg, e)
        for k in range(3):  # the wind in force over the last control period (NED, m/s)
            _put(obs, i, o + PRV_WIND + k, x[X_WIND + W.W_OUT + k], cfg, e)
