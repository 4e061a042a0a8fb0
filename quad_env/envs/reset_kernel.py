"""Env kernel, reset: domain randomization (airframe, parameter events, wind, initial state),
the training track families, the initial state and the first measurement's state (compiled;
called by ``quad_env.envs.task``)."""

from __future__ import annotations

import math

import numba as nb
import numpy as np

from quad_env import rng
from quad_env import wind as W
from quad_env.airframe import apply_events
from quad_env.dynamics import applied_wrench_into, specific_force_into
from quad_env.rng import STREAM_EVENTS, STREAM_INITIAL, STREAM_RANDOMIZE, STREAM_TRACK
from quad_env.so3 import exp_into
from quad_env.trajectories import CODE_FIGURE8, CODE_HELIX, CODE_RANDOM_SMOOTH, eval_traj_into
from quad_env.records import (  # the packed layouts (declared once)
    B_J, B_KF, B_KTAU, B_MASS, B_TAU, CFG_CODE, CFG_COEF, CFG_EV, CFG_HIST, CFG_IMU, CFG_RATE_HIST, CFG_INIT_P,
    CFG_INIT_R, CFG_INIT_REF, CFG_INIT_V, CFG_INIT_W, CFG_NEV, CFG_PRM, CFG_RAND, CFG_R_EV_JUMP,
    CFG_R_EV_P, CFG_R_EV_RAMP, CFG_R_EV_J, CFG_R_EV_START, CFG_R_EV_T, CFG_R_INIT, CFG_R_J, CFG_R_JSPREAD, CFG_R_KF,
    CFG_R_AERO, CFG_R_MASS, CFG_R_MIN_TW, CFG_R_TAU, CFG_R_WIND, CFG_R_WIND_ALT, CFG_R_WIND_SPEED, CFG_SPIN,
    CFG_TRACK, CFG_T_AMAX, CFG_T_EXTENT, CFG_T_FACC, CFG_T_FAM, CFG_T_FMINALT, CFG_T_FSCALE, CFG_T_FSPEED,
    CFG_T_FSTART, CFG_T_IMIN, CFG_T_OMAX, CFG_T_OMIN, CFG_T_P0, CFG_T_START, CFG_T_VMAX,
    CFG_T_YAW0, CFG_T_YAWMAX, CFG_T_YAWRATE, CFG_WIND, CFG_WIND_ON, C_DONE, C_EPISODE, C_KEY,
    C_STEP, EVD, EV_J, EV_KF, EV_KTAU, EV_MASS, EV_RAMP, EV_TAU, EV_TIME, IMU_NPARAM, IMU_NSTATE,
    MAX_EVENTS, PARAM_DIM, P_AERO, P_CD, P_KFLAP, P_G, P_J, P_KF, P_KTAU, P_MASS, P_NMAX, P_TAU, REF_O_POS,
    STATE_DIM, TRAJ_OUT, TRAJ_PARAMS, WK_DY, WK_M3, WK_REF, WK_TMP, WK_ZERO, XD, X_AERO, X_BASE,
    X_BHAT, X_CODE, X_COEF, X_EV, X_IMU, X_NEV, X_POS, X_PREV, X_PRM, X_RATE, X_RHAT, X_ROT,
    X_ROTOR, X_SAT, X_SF, X_STATE, X_VEL, X_WALK, X_WIND, X_WRENCH,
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


@nb.njit(**_JIT)
def _u(key, ep, idx):
    return rng.uniform(key, ep, np.uint64(0), np.uint64(idx))


@nb.njit(**_JIT)
def _draw_inertia(key, ep, base_idx, cfg, range_off, x, out_off):
    """A random physically valid diagonal inertia around the t = 0 airframe into x[out_off:+9],
    its scale in the range ``cfg[range_off:range_off + 2]``."""
    lo = cfg[range_off]
    hi = cfg[range_off + 1]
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
def _track_start_time(key, ep, cfg):
    """When the episode's random track leaves its start point (s): the velocity step of a
    family track (the draw of ``_family_track``), the end of a random smooth track's hold."""
    if _track_family(key, ep, cfg) == 0:
        return cfg[CFG_T_START]
    return cfg[CFG_T_FSTART] + _u(key, ep, F_STREAM + 3) * (cfg[CFG_T_FSTART + 1] - cfg[CFG_T_FSTART])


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
        alt_min = cfg[CFG_T_FMINALT]
        if alt_min == alt_min:  # not NaN: the lowest point z0 + 2 az stays at -alt_min
            az = min(az, 0.5 * max(-cfg[p0 + 2] - alt_min, 0.0))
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
@nb.njit(inline="always", **_JIT)
def _reset_airframe(x, key, ep, cfg):
    """The true airframe at t = 0 (randomized when on) into the vehicle row, the scenario's
    events, and (randomized) one more mid-flight event; returns the number of events."""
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
        _draw_inertia(key, ep, R0 + 1, cfg, CFG_R_J, x, b + B_J)
        x[b + B_TAU] = cfg[CFG_R_TAU] + _u(key, ep, R0 + 6) * (cfg[CFG_R_TAU + 1] - cfg[CFG_R_TAU])
        nev += _random_event(x, key, ep, cfg, nev, lo, hi, m_cap)
        if cfg[CFG_R_AERO] > 0.0:  # one factor on c_D, k_d, k_z, k_h, k_flap (contiguous)
            sa = cfg[CFG_R_AERO + 1] + _u(key, ep, R0 + 7) * (cfg[CFG_R_AERO + 2] - cfg[CFG_R_AERO + 1])
            for k in range(P_KFLAP + 1 - P_CD):
                x[X_PRM + P_CD + k] *= sa
    return nev


@nb.njit(inline="always", **_JIT)
def _random_event(x, key, ep, cfg, nev, lo, hi, m_cap):
    """A mid-flight jump or ramp of mass and inertia in a share of the episodes, inserted in
    time order after the ``nev`` events of the table; returns 1 if drawn, else 0."""
    # a mid-flight jump or ramp in a share of episodes
    E0 = STREAM_EVENTS
    if nev < MAX_EVENTS and _u(key, ep, E0) <= cfg[CFG_R_EV_P]:
        r = X_EV + nev * EVD
        te = cfg[CFG_R_EV_T] + _u(key, ep, E0 + 1) * (cfg[CFG_R_EV_T + 1] - cfg[CFG_R_EV_T])
        if cfg[CFG_TRACK] > 0.0 and _u(key, ep, E0 + 9) < cfg[CFG_R_EV_START]:
            te = _track_start_time(key, ep, cfg)
        x[r + EV_TIME] = te
        if _u(key, ep, E0 + 2) <= cfg[CFG_R_EV_JUMP]:
            x[r + EV_RAMP] = 0.0
        else:
            x[r + EV_RAMP] = cfg[CFG_R_EV_RAMP] + _u(key, ep, E0 + 3) * (
                cfg[CFG_R_EV_RAMP + 1] - cfg[CFG_R_EV_RAMP])
        m2 = cfg[CFG_PRM + P_MASS] * (lo + _u(key, ep, E0 + 4) * (hi - lo))
        x[r + EV_MASS] = min(m2, m_cap)
        _draw_inertia(key, ep, E0 + 5, cfg, CFG_R_EV_J, x, r + EV_J)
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
        return 1
    return 0


@nb.njit(inline="always", **_JIT)
def _reset_track(x, key, ep, cfg):
    """The episode's reference: a track family, a random smooth track, or the scenario's."""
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


@nb.njit(inline="always", **_JIT)
def _reset_state(x, key, ep, cfg, randomize, wk):
    """The initial state: the scenario's (or the reference's start), randomized when on."""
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


@nb.njit(inline="always", **_JIT)
def _reset_wind(x, key, ep, cfg):
    """The configured wind row, optionally a random mean wind and turbulence, stationary
    start."""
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


@nb.njit(**_JIT)
def _reset_vehicle(i, X, C, cfg, wk):
    """New episode for vehicle i with its current (key, episode): parameters (randomized),
    events, trajectory, initial state, sensor state. Counters: step = 0, done = 0."""
    x = X[i]
    key = C[i, C_KEY]
    ep = C[i, C_EPISODE]
    C[i, C_STEP] = 0
    C[i, C_DONE] = 0
    x[X_NEV] = _reset_airframe(x, key, ep, cfg)
    # X_PRM holds the nominal airframe (its allocation matrix) here; _apply_events updates
    # the allocation rows if k_tau / k_f differs at t = 0
    _apply_events(x, cfg, 0.0, wk[WK_TMP:WK_TMP + 32])
    _reset_track(x, key, ep, cfg)
    _reset_state(x, key, ep, cfg, cfg[CFG_RAND] > 0.0, wk)
    _reset_wind(x, key, ep, cfg)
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
    for k in range(4 * int(cfg[CFG_HIST]) + 3 * int(cfg[CFG_RATE_HIST])):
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
