"""Fused compiled kernels of the environments: one call steps (or resets) N vehicles.

Everything an environment step does happens in one njit call, parallel over vehicles
(``prange`` over contiguous blocks, scratch allocated once per block), for the single env
(N = 1, serial variant) and the vector env alike, so both run the same code:

1. autoreset (vector env, ``NEXT_STEP``: a sub-env that ended at the previous call is reset
   instead of stepped; ``SAME_STEP``: it is reset right after the step that ended it);
2. action check (non-finite -> ``invalid_action``), clipping, scaling by the nominal airframe,
   inner rate loop for ``ctbr``;
3. wind (``quad_env.wind.wind_step``, counter-based turbulence) and plant advance
   (``quad_env.dynamics.advance_vehicle``: mixer, saturation, motor lag, aerodynamics, RK4);
   with ``action_repeat`` r > 1, steps 3-6 run r times with the action held (the decision
   rate is ``ctrl_freq / r``), stopping at a termination, and the reward terms are averaged;
4. parameter events (jumps and ramps of ``quad_env.scenarios.ParamEvent``, the semantics of
   ``scenarios.params_at`` at ``t = step * ctrl_dt``);
5. IMU (``quad_env.sensors.imu_measure_into``) and complementary filter
   (``quad_env.sensors.cf_update_into``);
6. reference (``quad_env.trajectories.eval_traj_into``), observation, reward terms,
   termination checks and truncation.

Per-vehicle data live in three arrays owned by the Python core (``core.py``):

- ``X`` float64 (N, XD): plant state, true parameters, event table, sensor state, trajectory
  coefficients, last measurement (the ``X_*`` offsets below);
- ``C`` uint64 (N, CD): the counter-based RNG key, episode counter, step counter, done flag;
- ``cfg`` float64 (GD,): settings shared by all vehicles (``G_*``).

Outputs (fresh arrays each call, written by the kernel): ``obs`` float32 (N, 50 + the optional
blocks of ``obs_layout``), ``Y`` float64
(N, YD) holding everything ``info`` reports (``Y_*``), ``rew`` (N,), ``term`` / ``trunc`` (N,)
bool, and for ``SAME_STEP`` autoreset ``fobs`` / ``fY`` (the final observation and info of the
sub-envs that ended).

Randomness is counter-based (``quad_env.rng``): every draw is a function of
``(key, episode, step, index)``, so sub-env i of a batch of any size equals a single env with
the same key and episode counter, bit for bit.
"""

from __future__ import annotations

import math

import numba as nb
import numpy as np

from quad_env import threads as _threads
from quad_env import rng
from quad_env import wind as W
from quad_env.airframe import apply_events, events_changing
from quad_env.dynamics import (MODE_ROTOR_SPEEDS, MODE_WRENCH, advance_vehicle,
                               applied_wrench_into, specific_force_into)
from quad_env.records import (  # every packed layout, declared once
    PRV_MASS, PRV_INERTIA, PRV_MOTOR_LAG, PRV_TIME_TO_EVENT, PRV_WIND,
    X_POS, X_VEL, X_ROT, X_RATE, X_ROTOR, REF_O_POS, REF_O_VEL, REF_O_ACC, REF_O_MODE, REF_O_RD,
    T_ALIVE, T_TERMINATION, T_POSITION, T_VELOCITY, T_ATTITUDE, T_SMOOTHNESS, T_POSITION_SQUARED, T_POSITION_EXP,
    B_J, B_KF, B_KTAU, B_MASS, B_TAU, CFG_ACTION, CFG_AUTORESET, CFG_CF, CFG_CODE, CFG_COEF,
    CFG_CTBR_GAIN, CFG_CTBR_RATE, CFG_DT, CFG_EST, CFG_EV, CFG_EXP_SCALE, CFG_GROUND_ON,
    CFG_GROUND_Z, CFG_HIGH, CFG_HIST, CFG_IMU, CFG_IMU_ON, CFG_INIT_P, CFG_INIT_R, CFG_INIT_REF,
    CFG_INIT_V, CFG_INIT_W, CFG_JNOM, CFG_LOW, CFG_MAXSTEPS, CFG_MAX_PERR, CFG_MAX_RATE,
    CFG_MAX_THRUST, CFG_MAX_TORQUE, CFG_MAX_VERR, CFG_NEV, CFG_NMAX, CFG_NMIN, CFG_PRIV, CFG_PRM,
    CFG_PV_DT, CFG_PV_K, CFG_RAND, CFG_REPEAT, CFG_R_EV_JUMP, CFG_R_EV_P, CFG_R_EV_RAMP,
    CFG_R_EV_T, CFG_R_INIT, CFG_R_J, CFG_R_JSPREAD, CFG_R_KF, CFG_R_MASS, CFG_R_MIN_TW, CFG_R_TAU,
    CFG_R_WIND, CFG_R_WIND_ALT, CFG_R_WIND_SPEED, CFG_SPIN, CFG_SUBSTEPS, CFG_TRACK, CFG_T_AMAX,
    CFG_T_EXTENT, CFG_T_FACC, CFG_T_FAM, CFG_T_FSCALE, CFG_T_FSPEED, CFG_T_FSTART, CFG_T_IMIN,
    CFG_T_OMAX, CFG_T_OMIN, CFG_T_P0, CFG_T_START, CFG_T_VMAX, CFG_T_YAW0, CFG_T_YAWMAX,
    CFG_T_YAWRATE, CFG_W, CFG_WIND, CFG_WIND_ON, CF_NPARAM, C_DONE, C_EPISODE, C_KEY, C_STEP, EVD,
    EV_J, EV_KF, EV_KTAU, EV_MASS, EV_RAMP, EV_TAU, EV_TIME, GD, IMU_NPARAM, IMU_NSTATE,
    MAX_EVENTS, N_TERMS, OBS_DIM, O_ACC, O_MODE, O_PERR, O_PREV, O_RATES, O_RD, O_ROT, O_VERR,
    PARAM_DIM, PRIVILEGED_TIME_CAP, P_AERO, P_G, P_J, P_KF, P_KTAU,
    P_MASS, P_NMAX, P_TAU, STATE_DIM, TRAJ_OUT, TRAJ_PARAMS, U_CMD, U_FE, U_NCMD,
    U_TE, XD, X_ACC, X_AERO, X_BASE, X_BHAT, X_CODE, X_COEF, X_EV, X_GYRO, X_IMU, X_NEV, X_PREV,
    X_PRM, X_RHAT, X_SAT, X_SF, X_STATE, X_WALK, X_WIND, X_WRENCH, YD, Y_AERO, Y_CODE, Y_J, Y_MASS,
    Y_PERR, Y_REF, Y_REWARD, Y_SAT, Y_STATE, Y_TERMS, Y_TIME, Y_WIND, Y_WRENCH, Field, Record,
)
from quad_env.rng import STREAM_EVENTS, STREAM_INITIAL, STREAM_RANDOMIZE, STREAM_TRACK
from quad_env.sensors import cf_update_into, imu_measure_into, pose_cf_update_into
from quad_env.so3 import exp_into
from quad_env.trajectories import (
    CODE_FIGURE8,
    CODE_HELIX,
    CODE_RANDOM_SMOOTH,
    eval_traj_into,
)

try:  # the batched sampler's row kernel (same draws as RandomSmooth.sample)
    from quad_env.trajectories import _random_smooth_row

    HAVE_RANDOM_TRACKS = True
except ImportError:  # pragma: no cover - the trajectories module changed
    HAVE_RANDOM_TRACKS = False

    @nb.njit(cache=True)
    def _random_smooth_row(seed, episode, v_max, a_max, p0, yaw0, start_time, extent,
                           omega_min, omega_max, yaw_max, yaw_rate_max, intensity_min, out):
        raise RuntimeError("random tracks need quad_env.trajectories._random_smooth_row")

_JIT = dict(cache=True, nogil=True, error_model="numpy")


# ---------------------------------------------------------------------------------------------
# Codes
# ---------------------------------------------------------------------------------------------
OP_STEP, OP_RESET, OP_OBSERVE, OP_REMEASURE = 0, 1, 2, 3
AR_NEXT, AR_SAME, AR_DISABLED = 0, 1, 2
ACT_THRUST_TORQUE, ACT_MOTOR_SPEEDS, ACT_CTBR = 0, 1, 2

TERM_NONE, TERM_NON_FINITE, TERM_CRASH, TERM_BODY_RATE, TERM_OUT_OF_BOUNDS, TERM_INVALID = range(6)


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


@nb.njit(**_JIT)
def _u(key, ep, idx):
    return rng.uniform(key, ep, np.uint64(0), np.uint64(idx))


@nb.njit(**_JIT)
def _draw_inertia(key, ep, base_idx, cfg, x, out_off):
    """A random physically valid diagonal inertia around the t = 0 airframe into x[out_off:+9]."""
    lo = cfg[CFG_R_J]
    hi = cfg[CFG_R_J + 1]
    c = math.exp(math.log(lo) + _u(key, ep, base_idx) * (math.log(hi) - math.log(lo)))
    sp = cfg[CFG_R_JSPREAD]
    d0 = 0.0
    d1 = 0.0
    d2 = 0.0
    for k in range(3):
        f = 1.0 + sp * (2.0 * _u(key, ep, base_idx + 1 + k) - 1.0)
        s = c * f
        if s < lo:
            s = lo
        elif s > hi:
            s = hi
        v = cfg[CFG_PRM + P_J + 4 * k] * s
        if k == 0:
            d0 = v
        elif k == 1:
            d1 = v
        else:
            d2 = v
    # rigid body: each principal moment at most the sum of the other two
    if d2 > d0 + d1:
        d2 = d0 + d1
    if d1 > d0 + d2:
        d1 = d0 + d2
    if d0 > d1 + d2:
        d0 = d1 + d2
    for k in range(9):
        x[out_off + k] = 0.0
    x[out_off] = d0
    x[out_off + 4] = d1
    x[out_off + 8] = d2


@nb.njit(**_JIT)
def _apply_events(x, cfg, t, tmp):
    """The true parameters in force at ``t`` into ``x[X_PRM:]`` (``quad_env.airframe``)."""
    apply_events(x, X_EV, int(x[X_NEV]), X_BASE, t, x, X_PRM, cfg, CFG_PRM, cfg, CFG_SPIN, tmp)


# ---------------------------------------------------------------------------------------------
# Track families (training distribution): random smooth, helix, figure-8 with random size,
# speed and start time
# ---------------------------------------------------------------------------------------------
F_STREAM = STREAM_TRACK + 4096  # family draws (RandomSmooth uses STREAM_TRACK + 0..22)


@nb.njit(**_JIT)
def _track_family(key, ep, cfg):
    """0 (random smooth), 1 (helix) or 2 (figure-8), drawn with the family weights."""
    w0 = cfg[CFG_T_FAM]
    w1 = cfg[CFG_T_FAM + 1]
    w2 = cfg[CFG_T_FAM + 2]
    if w1 == 0.0 and w2 == 0.0:
        return 0
    u = _u(key, ep, F_STREAM) * (w0 + w1 + w2)
    if u < w0:
        return 0
    if u < w0 + w1:
        return 1
    return 2


@nb.njit(**_JIT)
def _family_track(key, ep, cfg, family, x):
    """A helix (family 1) or figure-8 (family 2) whose first point is the track start position,
    with peak speed uniform in the family speed range (capped by the acceleration cap), size
    uniform in the size range, a random direction, starting (with its velocity step) at a time
    uniform in the start range. Coefficients in ``trajectories``' encodings."""
    c = X_COEF
    for k in range(TRAJ_PARAMS):
        x[c + k] = 0.0
    u = np.empty(10)
    for k in range(10):
        u[k] = _u(key, ep, F_STREAM + 1 + k)
    v = cfg[CFG_T_FSPEED] + u[0] * (cfg[CFG_T_FSPEED + 1] - cfg[CFG_T_FSPEED])
    size = cfg[CFG_T_FSCALE] + u[1] * (cfg[CFG_T_FSCALE + 1] - cfg[CFG_T_FSCALE])
    t0 = cfg[CFG_T_FSTART] + u[2] * (cfg[CFG_T_FSTART + 1] - cfg[CFG_T_FSTART])
    amax = cfg[CFG_T_FACC]
    s1 = 1.0 if u[3] < 0.5 else -1.0
    s2 = 1.0 if u[4] < 0.5 else -1.0
    p0 = CFG_T_P0
    if family == 1:
        # p = (x0 + fwd s, y0 + ay sin(w s), z0 - az cos(w s)): peak speed sqrt(fwd^2 + (A w)^2)
        ay = size * (0.25 + 0.75 * u[5])
        az = size * (0.1 + 0.4 * u[6])
        big = max(ay, az)
        fwd = u[7] * v
        w = math.sqrt(max(v * v - fwd * fwd, 0.0)) / big
        w = min(w, math.sqrt(amax / big))  # |p''| <= big w^2
        yaw_amp = cfg[CFG_T_YAWMAX] * u[8]
        yaw_w = 0.0
        if yaw_amp > 1e-6:
            yaw_w = (0.2 + 0.8 * u[9]) * cfg[CFG_T_YAWRATE] / yaw_amp
        x[X_CODE] = CODE_HELIX
        x[c] = cfg[p0]
        x[c + 1] = cfg[p0 + 1]
        x[c + 2] = cfg[p0 + 2] + az  # the first point (x0, y0, z0 - az) is the start
        x[c + 3] = t0
        x[c + 4] = s1 * fwd
        x[c + 5] = s2 * ay
        x[c + 6] = az
        x[c + 7] = w
        x[c + 8] = yaw_amp
        x[c + 9] = yaw_w
    else:
        # p = (cx + ax cos(wx s), cy + ay sin(2 wx s), cz): |p'| <= wx sqrt(ax^2 + 4 ay^2),
        # |p''| <= wx^2 sqrt(ax^2 + 16 ay^2)
        ax = s1 * size * (0.5 + 0.5 * u[5])
        ay = s2 * size * (0.5 + 0.5 * u[6])
        wx = v / math.sqrt(ax * ax + 4.0 * ay * ay)
        wx = min(wx, math.sqrt(amax / math.sqrt(ax * ax + 16.0 * ay * ay)))
        x[X_CODE] = CODE_FIGURE8
        x[c] = cfg[p0] - ax  # the first point (cx + ax, cy, cz) is the start
        x[c + 1] = cfg[p0 + 1]
        x[c + 2] = cfg[p0 + 2]
        x[c + 3] = t0
        x[c + 4] = ax
        x[c + 5] = ay
        x[c + 6] = wx
        x[c + 7] = 2.0 * wx
        x[c + 8] = cfg[CFG_T_YAWMAX] * (2.0 * u[7] - 1.0)


# ---------------------------------------------------------------------------------------------
# Reset
# ---------------------------------------------------------------------------------------------
@nb.njit(**_JIT)
def _reset_vehicle(i, X, C, cfg, wk):
    """New episode for vehicle i with its current (key, episode): parameters (randomized),
    events, trajectory, initial state, sensor state. Counters: step = 0, done = 0."""
    x = X[i]
    key = C[i, C_KEY]
    ep = C[i, C_EPISODE]
    C[i, C_STEP] = 0
    C[i, C_DONE] = 0
    for k in range(PARAM_DIM):
        x[X_PRM + k] = cfg[CFG_PRM + k]
    for k in range(IMU_NPARAM):
        x[X_IMU + k] = cfg[CFG_IMU + k]
    b = X_BASE
    x[b + B_MASS] = cfg[CFG_PRM + P_MASS]
    for k in range(9):
        x[b + B_J + k] = cfg[CFG_PRM + P_J + k]
    x[b + B_KF] = cfg[CFG_PRM + P_KF]
    x[b + B_KTAU] = cfg[CFG_PRM + P_KTAU]
    x[b + B_TAU] = cfg[CFG_PRM + P_TAU]
    # scenario events
    nev = int(cfg[CFG_NEV])
    for k in range(nev * EVD):
        x[X_EV + k] = cfg[CFG_EV + k]
    randomize = cfg[CFG_RAND] > 0.0
    g = cfg[CFG_PRM + P_G]
    nmax = cfg[CFG_PRM + P_NMAX]
    if randomize:
        R0 = STREAM_RANDOMIZE
        lo = cfg[CFG_R_MASS]
        hi = cfg[CFG_R_MASS + 1]
        kfs = cfg[CFG_R_KF] + _u(key, ep, R0 + 5) * (cfg[CFG_R_KF + 1] - cfg[CFG_R_KF])
        kf = cfg[CFG_PRM + P_KF] * kfs
        x[b + B_KF] = kf
        x[b + B_KTAU] = cfg[CFG_PRM + P_KTAU] * kfs
        m_cap = 4.0 * kf * nmax * nmax / (cfg[CFG_R_MIN_TW] * g)
        m = cfg[CFG_PRM + P_MASS] * (lo + _u(key, ep, R0) * (hi - lo))
        x[b + B_MASS] = min(m, m_cap)
        _draw_inertia(key, ep, R0 + 1, cfg, x, b + B_J)
        x[b + B_TAU] = cfg[CFG_R_TAU] + _u(key, ep, R0 + 6) * (cfg[CFG_R_TAU + 1] - cfg[CFG_R_TAU])
        # a mid-flight jump or ramp in a share of episodes
        E0 = STREAM_EVENTS
        if nev < MAX_EVENTS and _u(key, ep, E0) <= cfg[CFG_R_EV_P]:
            r = X_EV + nev * EVD
            te = cfg[CFG_R_EV_T] + _u(key, ep, E0 + 1) * (cfg[CFG_R_EV_T + 1] - cfg[CFG_R_EV_T])
            x[r + EV_TIME] = te
            if _u(key, ep, E0 + 2) <= cfg[CFG_R_EV_JUMP]:
                x[r + EV_RAMP] = 0.0
            else:
                x[r + EV_RAMP] = cfg[CFG_R_EV_RAMP] + _u(key, ep, E0 + 3) * (
                    cfg[CFG_R_EV_RAMP + 1] - cfg[CFG_R_EV_RAMP])
            m2 = cfg[CFG_PRM + P_MASS] * (lo + _u(key, ep, E0 + 4) * (hi - lo))
            x[r + EV_MASS] = min(m2, m_cap)
            _draw_inertia(key, ep, E0 + 5, cfg, x, r + EV_J)
            x[r + EV_KF] = np.nan
            x[r + EV_KTAU] = np.nan
            x[r + EV_TAU] = np.nan
            # stable insertion by time
            j = nev
            while j > 0 and x[X_EV + (j - 1) * EVD + EV_TIME] > te:
                for k in range(EVD):
                    tmpv = x[X_EV + (j - 1) * EVD + k]
                    x[X_EV + (j - 1) * EVD + k] = x[X_EV + j * EVD + k]
                    x[X_EV + j * EVD + k] = tmpv
                j -= 1
            nev += 1
    x[X_NEV] = nev
    # X_PRM holds the nominal airframe (its allocation matrix) here; _apply_events updates
    # the allocation rows if k_tau / k_f differs at t = 0
    _apply_events(x, cfg, 0.0, wk[WK_TMP:WK_TMP + 32])
    # trajectory
    family = _track_family(key, ep, cfg) if cfg[CFG_TRACK] > 0.0 else 0
    if family > 0:
        _family_track(key, ep, cfg, family, x)
    elif cfg[CFG_TRACK] > 0.0:
        x[X_CODE] = CODE_RANDOM_SMOOTH
        _random_smooth_row(
            key, ep, cfg[CFG_T_VMAX], cfg[CFG_T_AMAX], cfg[CFG_T_P0:CFG_T_P0 + 3], cfg[CFG_T_YAW0],
            cfg[CFG_T_START], cfg[CFG_T_EXTENT:CFG_T_EXTENT + 3], cfg[CFG_T_OMIN], cfg[CFG_T_OMAX],
            cfg[CFG_T_YAWMAX], cfg[CFG_T_YAWRATE], cfg[CFG_T_IMIN], x[X_COEF:X_COEF + TRAJ_PARAMS],
        )
    else:
        x[X_CODE] = cfg[CFG_CODE]
        for k in range(TRAJ_PARAMS):
            x[X_COEF + k] = cfg[CFG_COEF + k]
    # initial state
    if cfg[CFG_INIT_REF] > 0.0:
        ref = wk[WK_REF:WK_REF + TRAJ_OUT]
        eval_traj_into(int(x[X_CODE]), x[X_COEF:X_COEF + TRAJ_PARAMS], 0.0, ref)
        for k in range(3):
            x[X_POS + k] = ref[REF_O_POS + k]
    else:
        for k in range(3):
            x[X_POS + k] = cfg[CFG_INIT_P + k]
    for k in range(3):
        x[X_VEL + k] = cfg[CFG_INIT_V + k]
        x[X_RATE + k] = cfg[CFG_INIT_W + k]
    for k in range(9):
        x[X_ROT + k] = cfg[CFG_INIT_R + k]
    if randomize:
        I0 = STREAM_INITIAL
        for k in range(3):
            x[X_POS + k] += cfg[CFG_R_INIT] * (2.0 * _u(key, ep, I0 + k) - 1.0)
            x[X_VEL + k] += cfg[CFG_R_INIT + 1] * (2.0 * _u(key, ep, I0 + 3 + k) - 1.0)
            x[X_RATE + k] += cfg[CFG_R_INIT + 3] * (2.0 * _u(key, ep, I0 + 9 + k) - 1.0)
        a = cfg[CFG_R_INIT + 2]
        if a > 0.0:
            m3 = wk[WK_M3:WK_M3 + 9].reshape((3, 3))
            exp_into(a * (2.0 * _u(key, ep, I0 + 6) - 1.0),
                     a * (2.0 * _u(key, ep, I0 + 7) - 1.0),
                     a * (2.0 * _u(key, ep, I0 + 8) - 1.0), m3)
            # R <- exp(phi) R, row by row of the product via a copy of R in tmp
            tmp = wk[WK_TMP:WK_TMP + 9]
            for k in range(9):
                tmp[k] = x[X_ROT + k]
            for r in range(3):
                for c in range(3):
                    x[X_ROT + 3 * r + c] = (m3[r, 0] * tmp[c] + m3[r, 1] * tmp[3 + c]
                                            + m3[r, 2] * tmp[6 + c])
    # wind: the configured row, optionally a random mean wind and turbulence, stationary start
    if cfg[CFG_WIND_ON] > 0.0:  # (else the row stays zero: no wind)
        for k in range(W.WIND_DIM):
            x[X_WIND + k] = cfg[CFG_WIND + k]
        if cfg[CFG_R_WIND] > 0.0:
            wlo = cfg[CFG_R_WIND_SPEED]
            whi = cfg[CFG_R_WIND_SPEED + 1]
            speed = wlo + _u(key, ep, rng.STREAM_WIND + 32) * (whi - wlo)
            heading = 2.0 * math.pi * _u(key, ep, rng.STREAM_WIND + 33)
            W.set_random_dryden(x[X_WIND:X_WIND + W.WIND_DIM], speed, heading,
                                cfg[CFG_R_WIND_ALT])
        W.wind_reset(x[X_WIND:X_WIND + W.WIND_DIM], key, ep)
    _rest_of_reset(x, cfg, wk)


@nb.njit(**_JIT)
def _rest_of_reset(x, cfg, wk):
    """Rotors at the hover speed of the true airframe, sensor and filter state, previous
    action; the true specific force of that state (for the first IMU sample)."""
    m = x[X_PRM + P_MASS]
    kf = x[X_PRM + P_KF]
    nh = math.sqrt(m * x[X_PRM + P_G] / (4.0 * kf))
    for k in range(4):
        x[X_ROTOR + k] = nh
    for k in range(IMU_NSTATE):
        x[X_WALK + k] = 0.0
    for k in range(9):
        x[X_RHAT + k] = x[X_ROT + k]
    for k in range(3):
        x[X_BHAT + k] = 0.0
    for k in range(4):
        x[X_PREV + k] = 0.0
        x[X_WRENCH + k] = 0.0
    for k in range(6):
        x[X_AERO + k] = 0.0
    for k in range(4 * int(cfg[CFG_HIST])):
        x[XD + k] = 0.0
    x[X_SAT] = 0.0
    # the applied wrench of the rotor speeds and the specific force of this state (the plant's
    # own functions: zero external force and wind, the rotors at their commanded speed)
    applied_wrench_into(x[X_STATE:X_STATE + STATE_DIM], x[X_PRM:X_PRM + PARAM_DIM], False,
                        x[X_WRENCH:X_WRENCH + 4], x[X_WRENCH:X_WRENCH + 4])
    zero = wk[WK_ZERO:WK_ZERO + 3]
    for k in range(3):
        zero[k] = 0.0
    specific_force_into(x[X_STATE:X_STATE + STATE_DIM], x[X_PRM:X_PRM + PARAM_DIM],
                        x[X_ROTOR:X_ROTOR + 4], False, x[X_WRENCH:X_WRENCH + 4], zero, zero,
                        zero, x[X_PRM + P_AERO] != 0.0, wk[WK_DY:WK_DY + STATE_DIM],
                        x[X_SF:X_SF + 3])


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
    ep0 = x[X_POS] - ref[REF_O_POS]
    ep1 = x[X_POS + 1] - ref[REF_O_POS + 1]
    ep2 = x[X_POS + 2] - ref[REF_O_POS + 2]
    ev0 = x[X_VEL] - ref[REF_O_VEL]
    ev1 = x[X_VEL + 1] - ref[REF_O_VEL + 1]
    ev2 = x[X_VEL + 2] - ref[REF_O_VEL + 2]
    # observation: raw values, then one pass clipping into the box (non-finite -> 0)
    raw = wk[WK_RAW:WK_RAW + OBS_DIM]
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
    for k in range(12):  # acc, jerk, snap, yaw and its two derivatives: ref[6:18] in order
        raw[O_ACC + k] = ref[REF_O_ACC + k]
    for k in range(15):  # R_d, w_d, w_d_dot: ref[19:34] in order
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
    if kind != 3 and obs.shape[1] > OBS_DIM:
        _observe_extras(i, X, C, cfg, obs, wk)
    # termination
    code = TERM_NONE
    if kind == 2:
        code = TERM_INVALID
    elif kind == 1 or kind == 3:
        if not finite:
            code = TERM_NON_FINITE
        elif cfg[CFG_GROUND_ON] > 0.0 and x[X_POS + 2] > cfg[CFG_GROUND_Z]:
            code = TERM_CRASH
        elif (abs(x[X_RATE]) > cfg[CFG_MAX_RATE] or abs(x[X_RATE + 1]) > cfg[CFG_MAX_RATE]
              or abs(x[X_RATE + 2]) > cfg[CFG_MAX_RATE]):
            code = TERM_BODY_RATE
        elif (math.sqrt(ep0 * ep0 + ep1 * ep1 + ep2 * ep2) > cfg[CFG_MAX_PERR]
              or math.sqrt(ev0 * ev0 + ev1 * ev1 + ev2 * ev2) > cfg[CFG_MAX_VERR]):
            code = TERM_OUT_OF_BOUNDS
    # reward terms
    for k in range(N_TERMS):
        y[Y_TERMS + k] = 0.0
    if (kind == 1 or kind == 3) and finite:
        y[Y_TERMS + T_ALIVE] = cfg[CFG_W + T_ALIVE]
        y[Y_TERMS + T_POSITION] = -cfg[CFG_W + T_POSITION] * math.sqrt(ep0 * ep0 + ep1 * ep1 + ep2 * ep2)
        y[Y_TERMS + T_VELOCITY] = -cfg[CFG_W + T_VELOCITY] * math.sqrt(ev0 * ev0 + ev1 * ev1 + ev2 * ev2)
        if ref[REF_O_MODE] > 0.5 and cfg[CFG_W + T_ATTITUDE] != 0.0:
            # angle of R_d^T R (true attitude): M = R_d^T R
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
            ang = math.atan2(0.5 * math.sqrt(m0 * m0 + m1 * m1 + m2 * m2), 0.5 * (tr - 1.0))
            y[Y_TERMS + T_ATTITUDE] = -cfg[CFG_W + T_ATTITUDE] * ang
        y[Y_TERMS + T_SMOOTHNESS] = -cfg[CFG_W + T_SMOOTHNESS] * da2
        # the squared error: the per-step summand of the tracking MSE
        y[Y_TERMS + T_POSITION_SQUARED] = -cfg[CFG_W + T_POSITION_SQUARED] * (ep0 * ep0 + ep1 * ep1 + ep2 * ep2)
        # bounded tracking term in (0, w]: exp(-|e_p| / s)
        if cfg[CFG_W + T_POSITION_EXP] != 0.0:
            y[Y_TERMS + T_POSITION_EXP] = cfg[CFG_W + T_POSITION_EXP] * math.exp(
                -math.sqrt(ep0 * ep0 + ep1 * ep1 + ep2 * ep2) / cfg[CFG_EXP_SCALE])
    if code != TERM_NONE:
        y[Y_TERMS + T_TERMINATION] = -cfg[CFG_W + 5]
    r = 0.0
    for k in range(N_TERMS):
        r += y[Y_TERMS + k]
    y[Y_REWARD] = r
    rew[i] = r
    term[i] = code != TERM_NONE
    ms = cfg[CFG_MAXSTEPS]
    trunc[i] = kind != 0 and ms > 0.0 and float(step) >= ms
    # info outputs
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
        y[Y_STATE + k] = x[X_POS + k]
    for k in range(TRAJ_OUT):
        y[Y_REF + k] = ref[k]
    if cfg[CFG_WIND_ON] > 0.0:
        for k in range(3):
            y[Y_WIND + k] = x[X_WIND + W.W_OUT + k]
    else:
        for k in range(3):
            y[Y_WIND + k] = 0.0
    if x[X_PRM + P_AERO] != 0.0:
        for k in range(6):
            y[Y_AERO + k] = x[X_AERO + k]
    else:
        for k in range(6):
            y[Y_AERO + k] = 0.0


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
    history, the privileged block (true parameters in force)."""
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
            dp0 = ref[REF_O_POS] - x[X_POS]
            dp1 = ref[REF_O_POS + 1] - x[X_POS + 1]
            dp2 = ref[REF_O_POS + 2] - x[X_POS + 2]
            dv0 = ref[REF_O_VEL] - x[X_VEL]
            dv1 = ref[REF_O_VEL + 1] - x[X_VEL + 1]
            dv2 = ref[REF_O_VEL + 2] - x[X_VEL + 2]
            for c in range(3):
                # (R^T d)_c = sum_r R[r, c] d_r, R row-major
                _put(obs, i, o + 3 * j + c,
                     x[r + c] * dp0 + x[r + 3 + c] * dp1 + x[r + 6 + c] * dp2, cfg, e)
                _put(obs, i, o + 3 * K + 3 * j + c,
                     x[r + c] * dv0 + x[r + 3 + c] * dv1 + x[r + 6 + c] * dv2, cfg, e)
        o += 6 * K
    H = int(cfg[CFG_HIST])
    for k in range(4 * H):
        _put(obs, i, o + k, x[XD + k], cfg, e)
    o += 4 * H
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


# ---------------------------------------------------------------------------------------------
# One vehicle, one operation
# ---------------------------------------------------------------------------------------------
@nb.njit(**_JIT)
def _command(x, a, a_raw, cfg, cmd):
    """Physical command for the action into ``cmd``; returns the plant mode. ``a`` is the action
    clipped into the box, ``a_raw`` the action as given: a thrust-torque command is scaled from
    ``a_raw`` and left to the plant's mixer (its priority decides what the rotors give: one
    place for an infeasible command, whoever sends it); motor speeds are clipped by the plant
    alike, and ctbr rates come from ``a`` (the box is the rate limit)."""
    at = int(cfg[CFG_ACTION])
    if at == ACT_MOTOR_SPEEDS:
        lo = cfg[CFG_NMIN]
        span = cfg[CFG_NMAX] - lo
        for k in range(4):
            cmd[k] = lo + 0.5 * (a[k] + 1.0) * span
        return MODE_ROTOR_SPEEDS
    if at == ACT_THRUST_TORQUE:
        cmd[0] = 0.5 * (a_raw[0] + 1.0) * cfg[CFG_MAX_THRUST]
        for k in range(3):
            cmd[1 + k] = a_raw[1 + k] * cfg[CFG_MAX_TORQUE + k]
        return MODE_WRENCH
    cmd[0] = 0.5 * (a[0] + 1.0) * cfg[CFG_MAX_THRUST]
    # ctbr: tau = J_nom K (w_c - w_m) + w_m x J_nom w_m
    w0 = x[X_GYRO]
    w1 = x[X_GYRO + 1]
    w2 = x[X_GYRO + 2]
    J = CFG_JNOM
    e0 = cfg[CFG_CTBR_GAIN] * (a[1] * cfg[CFG_CTBR_RATE] - w0)
    e1 = cfg[CFG_CTBR_GAIN + 1] * (a[2] * cfg[CFG_CTBR_RATE + 1] - w1)
    e2 = cfg[CFG_CTBR_GAIN + 2] * (a[3] * cfg[CFG_CTBR_RATE + 2] - w2)
    h0 = cfg[J] * w0 + cfg[J + 1] * w1 + cfg[J + 2] * w2
    h1 = cfg[J + 3] * w0 + cfg[J + 4] * w1 + cfg[J + 5] * w2
    h2 = cfg[J + 6] * w0 + cfg[J + 7] * w1 + cfg[J + 8] * w2
    cmd[1] = cfg[J] * e0 + cfg[J + 1] * e1 + cfg[J + 2] * e2 + (w1 * h2 - w2 * h1)
    cmd[2] = cfg[J + 3] * e0 + cfg[J + 4] * e1 + cfg[J + 5] * e2 + (w2 * h0 - w0 * h2)
    cmd[3] = cfg[J + 6] * e0 + cfg[J + 7] * e1 + cfg[J + 8] * e2 + (w0 * h1 - w1 * h0)
    return MODE_WRENCH


@nb.njit(**_JIT)
def _copy_final(i, obs, Y, fobs, fY):
    for k in range(obs.shape[1]):
        fobs[i, k] = obs[i, k]
    for k in range(YD):
        fY[i, k] = Y[i, k]


@nb.njit(inline="always", **_JIT)
def _vehicle(i, op, X, C, cfg, act, obs, Y, rew, term, trunc, fobs, fY, U, sc, wk):
    x = X[i]
    ar = int(cfg[CFG_AUTORESET])
    if op == OP_OBSERVE:
        # re-emit the current observation (no draw, no time advance); info row zero
        _observe(i, X, C, cfg, obs, Y, rew, term, trunc, 0, 0.0, wk)
        for k in range(YD):
            Y[i, k] = 0.0
        rew[i] = 0.0
        return
    if op == OP_RESET or op == OP_REMEASURE or (op == OP_STEP and ar == AR_NEXT
                                               and C[i, C_DONE] != 0):
        if op == OP_STEP:
            C[i, C_EPISODE] += np.uint64(1)
        if op != OP_REMEASURE:
            _reset_vehicle(i, X, C, cfg, wk)
        else:
            _rest_of_reset(x, cfg, wk)
        _measure(x, C, i, cfg, wk)
        _observe(i, X, C, cfg, obs, Y, rew, term, trunc, 0, 0.0, wk)
        C[i, C_DONE] = 0
        return
    # ---- step ----
    a = wk[WK_TMP:WK_TMP + 4]
    a_raw = wk[WK_TMP + 36:WK_TMP + 40]
    ok = True
    for k in range(4):
        v = act[i, k]
        if not math.isfinite(v):
            ok = False
        a_raw[k] = v
        a[k] = min(max(v, -1.0), 1.0)
    if not ok:
        _observe(i, X, C, cfg, obs, Y, rew, term, trunc, 2, 0.0, wk)
    else:
        da2 = 0.0
        for k in range(4):
            d = a[k] - x[X_PREV + k]
            da2 += d * d
        # the plant's inputs are rows of the kernel argument U (not local arrays): in the
        # parallel kernel numba marks arguments noalias, which lets LLVM keep them in registers
        # through the RK4 loop (twice as fast as with locally allocated buffers)
        u = U[i]
        cmd = u[U_CMD:U_CMD + 4]
        fe = u[U_FE:U_FE + 3]
        te = u[U_TE:U_TE + 3]
        ncmd = u[U_NCMD:U_NCMD + 4]
        for k in range(4):
            x[X_PREV + k] = a[k]
        nh = 4 * int(cfg[CFG_HIST])
        if nh > 0:  # action history, most recent first
            for k in range(nh - 1, 3, -1):
                x[XD + k] = x[XD + k - 4]
            for k in range(4):
                x[XD + k] = a[k]
        # the action is held for CFG_REPEAT control periods (decision rate ctrl_freq / repeat);
        # the ctbr rate loop, wind, events, IMU and termination checks run every period;
        # reward terms are the means over the periods flown (the termination term: its value)
        rep = int(cfg[CFG_REPEAT])
        sums = wk[WK_SUM:WK_SUM + N_TERMS]
        flown = 0
        wrow = x[X_WIND:X_WIND + W.WIND_DIM]
        for period in range(rep):
            mode = _command(x, a, a_raw, cfg, cmd)
            if cfg[CFG_WIND_ON] > 0.0 and wrow[W.W_ON] > 0.0:
                st = C[i, C_STEP]
                W.wind_step(wrow, C[i, C_KEY], C[i, C_EPISODE], st, float(st) * cfg[CFG_DT])
            sat = advance_vehicle(
                x[X_STATE:X_STATE + STATE_DIM], x[X_PRM:X_PRM + PARAM_DIM], cmd, mode, fe, te,
                wrow[W.W_OUT:W.W_OUT + 3], cfg[CFG_DT], int(cfg[CFG_SUBSTEPS]), sc,
                x[X_WRENCH:X_WRENCH + 4], x[X_SF:X_SF + 3], ncmd, x[X_AERO:X_AERO + 6],
            )
            x[X_SAT] = 1.0 if sat else 0.0
            C[i, C_STEP] += np.uint64(1)
            step = C[i, C_STEP]
            if x[X_NEV] > 0.0:
                t = float(step) * cfg[CFG_DT]
                tp = float(step - np.uint64(1)) * cfg[CFG_DT]
                if events_changing(x, X_EV, int(x[X_NEV]), t, tp):
                    _apply_events(x, cfg, t, wk[WK_TMP + 4:WK_TMP + 36])
            _measure(x, C, i, cfg, wk)
            if rep == 1:
                _observe(i, X, C, cfg, obs, Y, rew, term, trunc, 1, da2, wk)
                break
            _observe(i, X, C, cfg, obs, Y, rew, term, trunc, 3, da2, wk)
            if period == 0:
                for k in range(N_TERMS):
                    sums[k] = 0.0
            for k in range(N_TERMS):
                sums[k] += Y[i, Y_TERMS + k]
            flown += 1
            if term[i] or trunc[i]:
                break
        if rep > 1:
            r = 0.0
            for k in range(N_TERMS):
                if k != T_TERMINATION:
                    Y[i, Y_TERMS + k] = sums[k] / flown
                r += Y[i, Y_TERMS + k]
            Y[i, Y_REWARD] = r
            rew[i] = r
            if obs.shape[1] > OBS_DIM:
                _observe_extras(i, X, C, cfg, obs, wk)
    done = term[i] or trunc[i]
    C[i, C_DONE] = 1 if done else 0
    if done and ar == AR_SAME:
        _copy_final(i, obs, Y, fobs, fY)
        C[i, C_EPISODE] += np.uint64(1)
        _reset_vehicle(i, X, C, cfg, wk)
        _measure(x, C, i, cfg, wk)
        t0 = term[i]
        t1 = trunc[i]
        _observe(i, X, C, cfg, obs, Y, rew, term, trunc, 0, 0.0, wk)
        term[i] = t0
        trunc[i] = t1
        rew[i] = fY[i, Y_REWARD]
        C[i, C_DONE] = 0


@nb.njit(parallel=True, **_JIT)
def run_parallel(ops, X, C, cfg, act, obs, Y, rew, term, trunc, fobs, fY, U):
    """Apply ``ops[i]`` (``OP_*``) to every vehicle i; parallel over contiguous blocks, scratch
    allocated once per block. ``U`` (N, UD) holds the plant inputs (external force and torque
    rows must be zero)."""
    n = X.shape[0]
    nblocks = min(n, 64)
    size = (n + nblocks - 1) // nblocks
    for b in nb.prange(nblocks):
        sc = np.empty((6, STATE_DIM))
        wk = np.empty(WK)
        for i in range(b * size, min(n, (b + 1) * size)):
            _vehicle(i, ops[i], X, C, cfg, act, obs, Y, rew, term, trunc, fobs, fY, U, sc, wk)


@nb.njit(**_JIT)
def run_serial(ops, X, C, cfg, act, obs, Y, rew, term, trunc, fobs, fY, U):
    """Serial ``run_parallel`` (for small N: no thread-pool launch)."""
    sc = np.empty((6, STATE_DIM))
    wk = np.empty(WK)
    for i in range(X.shape[0]):
        _vehicle(i, ops[i], X, C, cfg, act, obs, Y, rew, term, trunc, fobs, fY, U, sc, wk)


PARALLEL_MIN = _threads.PARALLEL_MIN_VEHICLES  # serial below (quad_env.threads: steady under load)
