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
from quad_env import wind as W
from quad_env.airframe import events_changing
from quad_env.dynamics import MODE_ROTOR_SPEEDS, MODE_WRENCH, advance_vehicle
from quad_env.envs.observe_kernel import _measure, _observe, _observe_extras
from quad_env.envs.reset_kernel import (HAVE_RANDOM_TRACKS, _apply_events,  # noqa: F401
                                        _reset_vehicle, _rest_of_reset)
from quad_env.records import (  # the packed layouts and codes (the envs and tests read T.*)
    ACT_CTBR, ACT_MOTOR_SPEEDS, ACT_THRUST_TORQUE, AR_DISABLED, AR_NEXT, AR_SAME,  # noqa: F401
    CFG_ACTION, CFG_AUTORESET, CFG_CTBR_GAIN, CFG_CTBR_RATE, CFG_CTBR_TRUE_J, CFG_DT, CFG_HIST, CFG_JNOM, CFG_RATE_HIST,
    CFG_MAX_THRUST, CFG_MAX_TORQUE, CFG_NMAX, CFG_NMIN, CFG_REPEAT, CFG_SUBSTEPS, CFG_WIND_ON,
    C_DONE, C_EPISODE, C_KEY, C_STEP, N_TERMS, OBS_DIM, OP_OBSERVE, OP_REMEASURE, OP_RESET,
    OP_STEP, PARAM_DIM, P_J, STATE_DIM, TERM_BODY_RATE, TERM_CRASH, TERM_INVALID, TERM_NON_FINITE,
    TERM_NONE, TERM_OUT_OF_BOUNDS, T_TERMINATION, UD, U_CMD, U_FE, U_NCMD, U_TE, WK, WK_SUM,
    WK_TMP, XD, X_AERO, X_EV, X_GYRO, X_NEV, X_PREV, X_PRM, X_SAT, X_SF, X_STATE, X_WIND,
    X_WRENCH, YD, Y_REWARD, Y_TERMS,
)

_JIT = dict(cache=True, nogil=True, error_model="numpy")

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
    # ctbr: tau = J K (w_c - w_m) + w_m x J w_m, J nominal (or true: ctbr_inertia)
    w0 = x[X_GYRO]
    w1 = x[X_GYRO + 1]
    w2 = x[X_GYRO + 2]
    e0 = cfg[CFG_CTBR_GAIN] * (a[1] * cfg[CFG_CTBR_RATE] - w0)
    e1 = cfg[CFG_CTBR_GAIN + 1] * (a[2] * cfg[CFG_CTBR_RATE + 1] - w1)
    e2 = cfg[CFG_CTBR_GAIN + 2] * (a[3] * cfg[CFG_CTBR_RATE + 2] - w2)
    if cfg[CFG_CTBR_TRUE_J] > 0.5:  # the oracle loop: the inertia in force (events applied)
        _ctbr_torque(x, X_PRM + P_J, w0, w1, w2, e0, e1, e2, cmd)
    else:
        _ctbr_torque(cfg, CFG_JNOM, w0, w1, w2, e0, e1, e2, cmd)
    return MODE_WRENCH


@nb.njit(inline="always", **_JIT)
def _ctbr_torque(src, J, w0, w1, w2, e0, e1, e2, cmd):
    """``cmd[1:4] = J e + w x J w`` with the 3x3 inertia at ``src[J:J + 9]`` (row-major)."""
    h0 = src[J] * w0 + src[J + 1] * w1 + src[J + 2] * w2
    h1 = src[J + 3] * w0 + src[J + 4] * w1 + src[J + 5] * w2
    h2 = src[J + 6] * w0 + src[J + 7] * w1 + src[J + 8] * w2
    cmd[1] = src[J] * e0 + src[J + 1] * e1 + src[J + 2] * e2 + (w1 * h2 - w2 * h1)
    cmd[2] = src[J + 3] * e0 + src[J + 4] * e1 + src[J + 5] * e2 + (w2 * h0 - w0 * h2)
    cmd[3] = src[J + 6] * e0 + src[J + 7] * e1 + src[J + 8] * e2 + (w0 * h1 - w1 * h0)


@nb.njit(**_JIT)
def _copy_final(i, obs, Y, fobs, fY):
    for k in range(obs.shape[1]):
        fobs[i, k] = obs[i, k]
    for k in range(YD):
        fY[i, k] = Y[i, k]


@nb.njit(inline="always", **_JIT)
def _push_histories(x, a, cfg):
    """Push this decision's action and the rates its observation showed onto the vehicle's
    history rings (``ObsOptions.action_history`` / ``rate_history``, most recent first)."""
    nh = 4 * int(cfg[CFG_HIST])
    if nh > 0:
        for k in range(nh - 1, 3, -1):
            x[XD + k] = x[XD + k - 4]
        for k in range(4):
            x[XD + k] = a[k]
    nw = 3 * int(cfg[CFG_RATE_HIST])
    if nw > 0:
        for k in range(nw - 1, 2, -1):
            x[XD + nh + k] = x[XD + nh + k - 3]
        for k in range(3):
            x[XD + nh + k] = x[X_GYRO + k]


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
        _push_histories(x, a, cfg)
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


