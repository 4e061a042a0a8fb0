"""Compiled algebra of one packed airframe row (``quad_env.records.PLANT_PARAMS``) and the one
implementation of parameter events.

The plant owns these facts; the environment kernel, ``Plant.set_params`` and
``scenarios.params_at`` all call the functions here instead of re-deriving them:

- ``allocation_into``: the allocation matrix ``A`` (``[f, tau] = A [rotor thrusts]``, FRD) of the
  row's rotor positions, spin directions and ``k_tau / k_f``, and its inverse;
- ``inverse3_into`` / ``inverse4_into``: the inertia inverse and the allocation inverse;
- ``field_at`` / ``apply_events``: the parameters in force at time ``t`` under a table of
  ``ParamEvent`` rows (``records.EVENT``): events in time order (ties in the given order), a
  jump takes effect at ``t >= time``, a ramp moves linearly from the value in force at its
  start (which may be mid-ramp of an earlier event: the later event takes over) to its target,
  reaching it at ``time + ramp_duration``; inertia ramps are element-wise (the set of rigid-body
  inertias is convex, so the ramp stays valid).
"""

from __future__ import annotations

import math
from typing import Iterable

import numba as nb
import numpy as np

from quad_env.records import (
    B_J, B_KF, B_KTAU, B_MASS, B_TAU, EV_J, EV_KF, EV_KTAU, EV_MASS, EV_RAMP, EV_TAU, EV_TIME,
    EVD, EVENT_PARAMS, MAX_EVENTS, P_A, P_AINV, P_J, P_JINV, P_KF, P_KTAU, P_MASS, P_RPOS, P_TAU,
)

__all__ = ["allocation_into", "inverse3_into", "inverse4_into", "field_at", "apply_events",
           "events_changing", "pack_event", "pack_events", "params_at"]

_JIT = dict(cache=True, nogil=True, error_model="numpy")


# ---------------------------------------------------------------------------------------------
# Inverses and the allocation matrix
# ---------------------------------------------------------------------------------------------
@nb.njit(**_JIT)
def inverse3_into(a, o, out, q):
    """Inverse of the row-major 3x3 ``a[o:o+9]`` into ``out[q:q+9]`` (cofactors)."""
    a0, a1, a2 = a[o], a[o + 1], a[o + 2]
    a3, a4, a5 = a[o + 3], a[o + 4], a[o + 5]
    a6, a7, a8 = a[o + 6], a[o + 7], a[o + 8]
    c0 = a4 * a8 - a5 * a7
    c1 = a5 * a6 - a3 * a8
    c2 = a3 * a7 - a4 * a6
    d = 1.0 / (a0 * c0 + a1 * c1 + a2 * c2)
    out[q] = c0 * d
    out[q + 1] = (a2 * a7 - a1 * a8) * d
    out[q + 2] = (a1 * a5 - a2 * a4) * d
    out[q + 3] = c1 * d
    out[q + 4] = (a0 * a8 - a2 * a6) * d
    out[q + 5] = (a2 * a3 - a0 * a5) * d
    out[q + 6] = c2 * d
    out[q + 7] = (a1 * a6 - a0 * a7) * d
    out[q + 8] = (a0 * a4 - a1 * a3) * d


@nb.njit(**_JIT)
def inverse4_into(x, o, q, m):
    """Inverse of the row-major 4x4 ``x[o:o+16]`` into ``x[q:q+16]`` (Gauss-Jordan with partial
    pivoting); ``m`` is (>= 32,) scratch."""
    for r in range(4):
        for c in range(4):
            m[8 * r + c] = x[o + 4 * r + c]
            m[8 * r + 4 + c] = 1.0 if r == c else 0.0
    for col in range(4):
        piv = col
        best = abs(m[8 * col + col])
        for r in range(col + 1, 4):
            v = abs(m[8 * r + col])
            if v > best:
                best = v
                piv = r
        if piv != col:
            for c in range(8):
                t = m[8 * col + c]
                m[8 * col + c] = m[8 * piv + c]
                m[8 * piv + c] = t
        inv = 1.0 / m[8 * col + col]
        for c in range(8):
            m[8 * col + c] *= inv
        for r in range(4):
            if r != col:
                f = m[8 * r + col]
                if f != 0.0:
                    for c in range(8):
                        m[8 * r + c] -= f * m[8 * col + c]
    for r in range(4):
        for c in range(4):
            x[q + 4 * r + c] = m[8 * r + 4 + c]


@nb.njit(**_JIT)
def allocation_into(prm, po, spins, so, m):
    """``A`` and ``A^-1`` of the airframe row ``prm[po:]`` from its rotor positions (FRD),
    ``k_tau / k_f`` and the spin directions ``spins[so:so+4]`` (+1: the rotor's drag torque is
    along -z): rows ``[1, ...]``, ``[-y_i]``, ``[x_i]``, ``[-s_i k_tau / k_f]``. ``m`` is
    (>= 32,) scratch."""
    ratio = prm[po + P_KTAU] / prm[po + P_KF]
    a = po + P_A
    for i in range(4):
        prm[a + i] = 1.0
        prm[a + 4 + i] = -prm[po + P_RPOS + 3 * i + 1]
        prm[a + 8 + i] = prm[po + P_RPOS + 3 * i]
        prm[a + 12 + i] = -spins[so + i] * ratio
    inverse4_into(prm, a, po + P_AINV, m)


def allocation(rotor_positions: np.ndarray, rotor_spins: np.ndarray, k_f: float,
               k_tau: float) -> tuple[np.ndarray, np.ndarray]:
    """(A, A^-1), each (4, 4), of an airframe (the numpy face of ``allocation_into``)."""
    from quad_env.records import PARAM_DIM
    prm = np.zeros(PARAM_DIM)
    prm[P_KF] = k_f
    prm[P_KTAU] = k_tau
    prm[P_RPOS:P_RPOS + 12] = np.asarray(rotor_positions, dtype=np.float64).ravel()
    allocation_into(prm, 0, np.asarray(rotor_spins, dtype=np.float64), 0, np.empty(32))
    return prm[P_A:P_A + 16].reshape(4, 4).copy(), prm[P_AINV:P_AINV + 16].reshape(4, 4).copy()


# ---------------------------------------------------------------------------------------------
# Parameter events
# ---------------------------------------------------------------------------------------------
@nb.njit(**_JIT)
def _ramp(t0, ramp, before, target, t):
    if ramp == 0.0 or t >= t0 + ramp:
        return target
    return before + (target - before) * ((t - t0) / ramp)


@nb.njit(**_JIT)
def field_at(src, ev0, nev, col, width, base_off, t, out, oo, tmp):
    """Value of an event field (``col`` in the event rows ``src[ev0 + e EVD:]``, ``width``
    floats; its t = 0 value at ``src[base_off:]``) in force at ``t``, into
    ``out[oo:oo+width]``. The ``nev`` rows are sorted by time; NaN: the event leaves the field
    alone. ``tmp`` is (>= width,) scratch holding the value in force before the current event."""
    cur = -1
    for e in range(nev):
        r = ev0 + e * EVD
        if math.isnan(src[r + col]):
            continue
        te = src[r + EV_TIME]
        if te > t:
            break
        if cur < 0:
            for k in range(width):
                tmp[k] = src[base_off + k]
        else:
            rc = ev0 + cur * EVD
            for k in range(width):
                tmp[k] = _ramp(src[rc + EV_TIME], src[rc + EV_RAMP], tmp[k], src[rc + col + k], te)
        cur = e
    if cur < 0:
        for k in range(width):
            out[oo + k] = src[base_off + k]
    else:
        rc = ev0 + cur * EVD
        for k in range(width):
            out[oo + k] = _ramp(src[rc + EV_TIME], src[rc + EV_RAMP], tmp[k], src[rc + col + k], t)


@nb.njit(**_JIT)
def apply_events(src, ev0, nev, base, t, prm, po, nominal, no, spins, so, tmp):
    """Write the parameters in force at ``t`` into the airframe row ``prm[po:]``: mass, J,
    J^-1, k_f, k_tau, motor time constant, and ``A``, ``A^-1`` when ``k_tau / k_f`` changed.
    ``src[base:]`` holds the t = 0 values (``records.EVENT_PARAMS``), ``nominal[no:]`` the
    t = 0 airframe row (its allocation is copied back, bit for bit, when the ratio returns to
    it). ``tmp`` is (>= 32,) scratch."""
    field_at(src, ev0, nev, EV_MASS, 1, base + B_MASS, t, prm, po + P_MASS, tmp)
    field_at(src, ev0, nev, EV_J, 9, base + B_J, t, prm, po + P_J, tmp)
    inverse3_into(prm, po + P_J, prm, po + P_JINV)
    kf_old = prm[po + P_KF]
    kt_old = prm[po + P_KTAU]
    field_at(src, ev0, nev, EV_KF, 1, base + B_KF, t, prm, po + P_KF, tmp)
    field_at(src, ev0, nev, EV_KTAU, 1, base + B_KTAU, t, prm, po + P_KTAU, tmp)
    field_at(src, ev0, nev, EV_TAU, 1, base + B_TAU, t, prm, po + P_TAU, tmp)
    kf = prm[po + P_KF]
    kt = prm[po + P_KTAU]
    if kf == kf_old and kt == kt_old:
        return
    ratio = kt / kf
    nominal_ratio = nominal[no + P_KTAU] / nominal[no + P_KF]
    if abs(ratio - nominal_ratio) <= 1e-12 * abs(nominal_ratio):
        if prm[po + P_A + 12] != nominal[no + P_A + 12]:
            for k in range(32):
                prm[po + P_A + k] = nominal[no + P_A + k]
    elif prm[po + P_A + 12] != -spins[so] * ratio:
        allocation_into(prm, po, spins, so, tmp)


@nb.njit(**_JIT)
def events_changing(src, ev0, nev, t, t_prev):
    """True when an event changes a parameter somewhere in ``(t_prev, t]``."""
    for e in range(nev):
        r = ev0 + e * EVD
        te = src[r + EV_TIME]
        if te <= t and t_prev < te + src[r + EV_RAMP]:
            return True
    return False


def pack_event(ev, row: np.ndarray) -> None:
    """One ``ParamEvent`` into an ``records.EVENT`` row (NaN: field not changed)."""
    row[:] = np.nan
    row[EV_TIME] = ev.time
    row[EV_RAMP] = ev.ramp_duration
    if ev.mass is not None:
        row[EV_MASS] = ev.mass
    if ev.inertia is not None:
        row[EV_J:EV_J + 9] = np.asarray(ev.inertia, dtype=np.float64).ravel()
    if ev.k_f is not None:
        row[EV_KF] = ev.k_f
    if ev.k_tau is not None:
        row[EV_KTAU] = ev.k_tau
    if ev.motor_time_constant is not None:
        row[EV_TAU] = ev.motor_time_constant


def pack_events(events: Iterable, rows: np.ndarray | None = None) -> tuple[int, np.ndarray]:
    """(count, (MAX_EVENTS, EVD) table) of ``events`` sorted by time (stable: ties keep their
    order)."""
    evs = sorted(events, key=lambda e: e.time)
    if len(evs) > MAX_EVENTS:
        raise ValueError(f"at most {MAX_EVENTS} parameter events, got {len(evs)}")
    if rows is None:
        rows = np.full((MAX_EVENTS, EVD), np.nan)
    for k, ev in enumerate(evs):
        pack_event(ev, rows[k])
    return len(evs), rows


def params_at(base, events: Iterable, t: float) -> dict:
    """Parameter values in force at time ``t`` (s) of the airframe ``base``
    (``QuadrotorParams``) under ``events`` (``ParamEvent``), by the compiled ``field_at`` that
    the environments run: dict with ``mass`` (kg), ``inertia`` ((3, 3), kg m^2), ``k_f``,
    ``k_tau`` and ``motor_time_constant`` (s)."""
    nev, rows = pack_events(events)
    src = np.concatenate([rows.ravel(), np.zeros(EVENT_PARAMS.size)])
    b = MAX_EVENTS * EVD
    src[b + B_MASS] = base.mass
    src[b + B_J:b + B_J + 9] = np.asarray(base.inertia, dtype=np.float64).ravel()
    src[b + B_KF] = base.k_f
    src[b + B_KTAU] = base.k_tau
    src[b + B_TAU] = base.motor_time_constant
    out = np.empty(EVENT_PARAMS.size)
    tmp = np.empty(9)
    for col, off, width in ((EV_MASS, B_MASS, 1), (EV_J, B_J, 9), (EV_KF, B_KF, 1),
                            (EV_KTAU, B_KTAU, 1), (EV_TAU, B_TAU, 1)):
        field_at(src, 0, nev, col, width, b + off, float(t), out, off, tmp)
    return {"mass": float(out[B_MASS]), "inertia": out[B_J:B_J + 9].reshape(3, 3).copy(),
            "k_f": float(out[B_KF]), "k_tau": float(out[B_KTAU]),
            "motor_time_constant": float(out[B_TAU])}
