"""Reference trajectories (``equations.md`` section 10), encoded for compiled evaluation.

Frames and units: inertial North-East-Down (``z`` down, altitude ``h = -z``), metres, seconds,
radians. Every trajectory is a frozen dataclass that encodes itself as ``(code, coeffs)``: an
integer kind and ``TRAJ_PARAMS`` float64 coefficients. One compiled kernel,
``eval_traj_into(code, coeffs, t, out)``, evaluates any kind at one time and writes one
reference sample of ``TRAJ_OUT = 34`` floats (layout below, the ``REF_*`` constants);
``eval_traj_batch`` does the same for many vehicles at once (each its own kind and time), which
is the vector environment's hot path. The Python method ``evaluate(t)`` goes through the same
kernel, so single and vector environments see bit-identical references.

Sample layout (``DESIGN.md``)::

    pos 0:3, vel 3:6, acc 6:9, jerk 9:12, snap 12:15         inertial, m, m/s, ..., m/s^4
    yaw 15, yaw_rate 16, yaw_acc 17                          rad, rad/s, rad/s^2
    attitude_mode 18                                         1.0 in attitude-only segments
    R_d 19:28 (row-major), w_d 28:31, w_d_dot 31:34          desired frame, rad/s, rad/s^2

``R_d`` is the identity and ``w_d``, ``w_d_dot`` are zero outside attitude-only segments. All
derivatives are analytic (position up to the 4th, yaw up to the 2nd). Segment switches (the
start of the helix and the figure-8, the flip) are steps: the value at the switch time is the
one of the segment that starts there.

Kinds and codes (code 0 is deliberately invalid, so a zero-initialized code array evaluates to
NaN instead of silently hovering at the origin):

====  ===================  ==============================================================
code  class                coefficients (``coeffs[...]``)
====  ===================  ==============================================================
1     ``Hover``            0:3 position, 3 yaw
2     ``EllipticalHelix``  0:3 centre, 3 start_time, 4 forward_speed, 5 amplitude_y,
                           6 amplitude_z, 7 angular_frequency, 8 yaw_amplitude,
                           9 yaw_frequency
3     ``Figure8``          0:3 centre, 3 start_time, 4 amplitude_x, 5 amplitude_y,
                           6 frequency_x, 7 frequency_y, 8 yaw
4     ``Flip``             0:3 hover_position, 3 flip_start, 4 flip_duration, 5:8 axis
                           (unit), 8:11 final_position, 11 yaw
5     ``RandomSmooth``     0:3 position, 3 yaw, 4 start_time, 5:14 amplitudes (axis-major
                           3x3), 14:23 frequencies (3x3), 23:25 yaw_amplitudes,
                           25:27 yaw_frequencies
====  ===================  ==============================================================

Unused coefficients are zero. Random training tracks are drawn with counter-based random numbers
(``quad_env.rng``): ``RandomSmooth.sample(seed, episode, ...)`` for one vehicle and the compiled
``sample_random_smooth_into`` for many; both run the same compiled row kernel and agree bit for
bit.
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from typing import Callable, ClassVar, NamedTuple

import numba as nb
import numpy as np

from quad_env import rng

__all__ = [
    "TRAJ_OUT",
    "TRAJ_PARAMS",
    "REF_POS",
    "REF_VEL",
    "REF_ACC",
    "REF_JERK",
    "REF_SNAP",
    "REF_YAW",
    "REF_YAW_RATE",
    "REF_YAW_ACC",
    "REF_ATT_MODE",
    "REF_RD",
    "REF_WD",
    "REF_WD_DOT",
    "CODE_HOVER",
    "CODE_HELIX",
    "CODE_FIGURE8",
    "CODE_FLIP",
    "CODE_RANDOM_SMOOTH",
    "TrajectorySample",
    "Trajectory",
    "Hover",
    "EllipticalHelix",
    "Figure8",
    "Flip",
    "RandomSmooth",
    "eval_traj_into",
    "eval_traj_batch",
    "sample_random_smooth_into",
    "decode",
    "make_trajectory",
    "trajectory_names",
    "warmup",
]

_JIT = dict(cache=True, nogil=True, error_model="numpy")

# --------------------------------------------------------------------------------------------
# Layout of one reference sample.
# --------------------------------------------------------------------------------------------
# one reference sample is the record quad_env.records.REFERENCE
from quad_env.records import REFERENCE, TRAJ_OUT, TRAJ_PARAMS  # noqa: E402

REF_POS = REFERENCE.slice("position")
REF_VEL = REFERENCE.slice("velocity")
REF_ACC = REFERENCE.slice("acceleration")
REF_JERK = REFERENCE.slice("jerk")
REF_SNAP = REFERENCE.slice("snap")
REF_YAW = REFERENCE.offset("yaw")
REF_YAW_RATE = REFERENCE.offset("yaw_rate")
REF_YAW_ACC = REFERENCE.offset("yaw_acc")
REF_ATT_MODE = REFERENCE.offset("attitude_mode")
REF_RD = REFERENCE.slice("att_rotation")
REF_WD = REFERENCE.slice("att_rates")
REF_WD_DOT = REFERENCE.slice("att_acc")

# integer offsets for the compiled code (numba does not take slice globals)
(_POS, _VEL, _ACC, _JERK, _SNAP, _YAW, _YAW_RATE, _YAW_ACC, _MODE, _RD, _WD,
 _WD_DOT) = REFERENCE.offsets()

CODE_HOVER = 1
CODE_HELIX = 2
CODE_FIGURE8 = 3
CODE_FLIP = 4
CODE_RANDOM_SMOOTH = 5

# RandomSmooth: harmonics per position axis and for yaw, coefficient offsets.
_RS_K = 3
_RS_KY = 2
_RS_POS = 0
_RS_YAW0 = 3
_RS_START = 4
_RS_AMP = 5
_RS_FREQ = _RS_AMP + 3 * _RS_K  # 14
_RS_YAMP = _RS_FREQ + 3 * _RS_K  # 23
_RS_YFREQ = _RS_YAMP + _RS_KY  # 25
_RS_END = _RS_YFREQ + _RS_KY  # 27

# RandomSmooth: random-number indices, offsets from rng.STREAM_TRACK
_RI_FREQ = 0  # + 3 j + k
_RI_AMP = 9  # + 3 j + k (k < K - 1; the last harmonic is fixed by p''(0) = 0)
_RI_INTENSITY = 18
_RI_YFREQ = 19  # + k
_RI_YAMP = 21
_RI_YINTENSITY = 22

# RandomSmooth sampler defaults (shared by the class and the batched sampler).
DEFAULT_EXTENT = (2.0, 2.0, 1.0)
DEFAULT_OMEGA_MIN = 0.2
DEFAULT_OMEGA_MAX = 1.2
DEFAULT_YAW_MAX = 0.5
DEFAULT_YAW_RATE_MAX = 0.5
DEFAULT_INTENSITY_MIN = 0.3


# --------------------------------------------------------------------------------------------
# Compiled kernels
# --------------------------------------------------------------------------------------------
@nb.njit(**_JIT)
def _add_sin(out, axis, a, w, s):
    """Add ``a sin(w s)`` and its first four derivatives to position axis ``axis``."""
    sn = math.sin(w * s)
    cs = math.cos(w * s)
    w2 = w * w
    out[_POS + axis] += a * sn
    out[_VEL + axis] += a * w * cs
    out[_ACC + axis] -= a * w2 * sn
    out[_JERK + axis] -= a * w2 * w * cs
    out[_SNAP + axis] += a * w2 * w2 * sn


@nb.njit(**_JIT)
def _add_cos(out, axis, a, w, s):
    """Add ``a cos(w s)`` and its first four derivatives to position axis ``axis``."""
    sn = math.sin(w * s)
    cs = math.cos(w * s)
    w2 = w * w
    out[_POS + axis] += a * cs
    out[_VEL + axis] -= a * w * sn
    out[_ACC + axis] -= a * w2 * cs
    out[_JERK + axis] += a * w2 * w * sn
    out[_SNAP + axis] += a * w2 * w2 * cs


@nb.njit(**_JIT)
def _add_one_minus_cos(out, axis, a, w, s):
    """Add ``a (1 - cos(w s))`` and its first four derivatives to position axis ``axis``.

    Written as ``a (1 - cos)`` rather than ``a - a cos`` so the value is exactly 0 at s = 0.
    """
    sn = math.sin(w * s)
    cs = math.cos(w * s)
    w2 = w * w
    out[_POS + axis] += a * (1.0 - cs)
    out[_VEL + axis] += a * w * sn
    out[_ACC + axis] += a * w2 * cs
    out[_JERK + axis] -= a * w2 * w * sn
    out[_SNAP + axis] -= a * w2 * w2 * cs


@nb.njit(**_JIT)
def _eval_hover(c, t, out):
    out[_POS + 0] = c[0]
    out[_POS + 1] = c[1]
    out[_POS + 2] = c[2]
    out[_YAW] = c[3]


@nb.njit(**_JIT)
def _eval_helix(c, t, out):
    x0, y0, z0 = c[0], c[1], c[2]
    speed, ay, az, w = c[4], c[5], c[6], c[7]
    yaw_amp, yaw_w = c[8], c[9]
    s = t - c[3]
    if s < 0.0:
        # hold the first reference point, psi(0) = 0, every derivative zero
        out[_POS + 0] = x0
        out[_POS + 1] = y0
        out[_POS + 2] = z0 - az
        return
    out[_POS + 0] = x0 + speed * s
    out[_VEL + 0] = speed
    out[_POS + 1] = y0
    _add_sin(out, 1, ay, w, s)
    out[_POS + 2] = z0
    _add_cos(out, 2, -az, w, s)
    sn = math.sin(yaw_w * s)
    cs = math.cos(yaw_w * s)
    out[_YAW] = yaw_amp * sn
    out[_YAW_RATE] = yaw_amp * yaw_w * cs
    out[_YAW_ACC] = -yaw_amp * yaw_w * yaw_w * sn


@nb.njit(**_JIT)
def _eval_figure8(c, t, out):
    cx, cy, cz = c[0], c[1], c[2]
    ax, ay, wx, wy = c[4], c[5], c[6], c[7]
    out[_YAW] = c[8]
    s = t - c[3]
    if s < 0.0:
        out[_POS + 0] = cx + ax
        out[_POS + 1] = cy
        out[_POS + 2] = cz
        return
    out[_POS + 0] = cx
    _add_cos(out, 0, ax, wx, s)
    out[_POS + 1] = cy
    _add_sin(out, 1, ay, wy, s)
    out[_POS + 2] = cz


@nb.njit(**_JIT)
def _eval_flip(c, t, out):
    t0, dur = c[3], c[4]
    a0, a1, a2 = c[5], c[6], c[7]
    yaw = c[11]
    out[_YAW] = yaw
    s = t - t0
    if s >= dur:
        out[_POS + 0] = c[8]
        out[_POS + 1] = c[9]
        out[_POS + 2] = c[10]
        return
    out[_POS + 0] = c[0]
    out[_POS + 1] = c[1]
    out[_POS + 2] = c[2]
    if s < 0.0:
        return
    # attitude-only segment: R_d = Rz(yaw) exp(w s a^), w = 2 pi / dur (one full turn)
    w = 2.0 * math.pi / dur
    th = w * s
    sn = math.sin(th)
    k = 1.0 - math.cos(th)
    # E = I + sin(th) a^ + (1 - cos th)(a a^T - I)   (equations.md section 10)
    e00 = 1.0 + k * (a0 * a0 - 1.0)
    e11 = 1.0 + k * (a1 * a1 - 1.0)
    e22 = 1.0 + k * (a2 * a2 - 1.0)
    e01 = -sn * a2 + k * a0 * a1
    e10 = sn * a2 + k * a0 * a1
    e02 = sn * a1 + k * a0 * a2
    e20 = -sn * a1 + k * a0 * a2
    e12 = -sn * a0 + k * a1 * a2
    e21 = sn * a0 + k * a1 * a2
    if yaw == 0.0:
        cy = 1.0
        sy = 0.0
    else:
        cy = math.cos(yaw)
        sy = math.sin(yaw)
    out[_MODE] = 1.0
    out[_RD + 0] = cy * e00 - sy * e10
    out[_RD + 1] = cy * e01 - sy * e11
    out[_RD + 2] = cy * e02 - sy * e12
    out[_RD + 3] = sy * e00 + cy * e10
    out[_RD + 4] = sy * e01 + cy * e11
    out[_RD + 5] = sy * e02 + cy * e12
    out[_RD + 6] = e20
    out[_RD + 7] = e21
    out[_RD + 8] = e22
    out[_WD + 0] = w * a0
    out[_WD + 1] = w * a1
    out[_WD + 2] = w * a2
    # w_d_dot stays 0


@nb.njit(**_JIT)
def _eval_random_smooth(c, t, out):
    out[_POS + 0] = c[_RS_POS + 0]
    out[_POS + 1] = c[_RS_POS + 1]
    out[_POS + 2] = c[_RS_POS + 2]
    out[_YAW] = c[_RS_YAW0]
    s = t - c[_RS_START]
    if s < 0.0:
        return
    for j in range(3):
        for k in range(_RS_K):
            _add_one_minus_cos(
                out, j, c[_RS_AMP + _RS_K * j + k], c[_RS_FREQ + _RS_K * j + k], s
            )
    for k in range(_RS_KY):
        b = c[_RS_YAMP + k]
        nu = c[_RS_YFREQ + k]
        sn = math.sin(nu * s)
        cs = math.cos(nu * s)
        out[_YAW] += b * (1.0 - cs)
        out[_YAW_RATE] += b * nu * sn
        out[_YAW_ACC] += b * nu * nu * cs


@nb.njit(**_JIT)
def eval_traj_into(code, coeffs, t, out):
    """Evaluate one encoded trajectory at time ``t`` (s) into ``out`` (``TRAJ_OUT`` floats).

    Args:
        code: trajectory kind (``CODE_*``); an unknown code fills ``out`` with NaN.
        coeffs: (TRAJ_PARAMS,) float64 coefficients from ``Trajectory.encode()``.
        t: time (s).
        out: (TRAJ_OUT,) float64 output, laid out as the ``REF_*`` constants say.
    """
    for i in range(TRAJ_OUT):
        out[i] = 0.0
    out[_RD + 0] = 1.0
    out[_RD + 4] = 1.0
    out[_RD + 8] = 1.0
    if code == CODE_HOVER:
        _eval_hover(coeffs, t, out)
    elif code == CODE_HELIX:
        _eval_helix(coeffs, t, out)
    elif code == CODE_FIGURE8:
        _eval_figure8(coeffs, t, out)
    elif code == CODE_FLIP:
        _eval_flip(coeffs, t, out)
    elif code == CODE_RANDOM_SMOOTH:
        _eval_random_smooth(coeffs, t, out)
    else:
        for i in range(TRAJ_OUT):
            out[i] = np.nan


@nb.njit(**_JIT)
def _eval_many(code, coeffs, t, out):
    for i in range(t.shape[0]):
        eval_traj_into(code, coeffs, t[i], out[i])


@nb.njit(parallel=True, **_JIT)
def eval_traj_batch(codes, coeffs, t, out):
    """Evaluate ``N`` encoded trajectories, row ``i`` at its own time ``t[i]``.

    Each row is independent (``prange``), so the result does not depend on the thread count
    and row ``i`` equals ``eval_traj_into(codes[i], coeffs[i], t[i], out[i])`` bit for bit.
    Allocates nothing.

    Args:
        codes: (N,) int64 trajectory kinds.
        coeffs: (N, TRAJ_PARAMS) float64 coefficients.
        t: (N,) float64 times (s).
        out: (N, TRAJ_OUT) float64 output.

    Raises:
        ValueError: on mismatched shapes.
    """
    n = codes.shape[0]
    if coeffs.shape[0] != n or t.shape[0] != n or out.shape[0] != n:
        raise ValueError("eval_traj_batch: codes, coeffs, t and out need the same length N")
    if coeffs.shape[1] < TRAJ_PARAMS or out.shape[1] < TRAJ_OUT:
        raise ValueError("eval_traj_batch: coeffs must be (N, TRAJ_PARAMS), out (N, TRAJ_OUT)")
    for i in nb.prange(n):
        eval_traj_into(codes[i], coeffs[i], t[i], out[i])


# --------------------------------------------------------------------------------------------
# RandomSmooth sampling (compiled, counter-based)
# --------------------------------------------------------------------------------------------
@nb.njit(**_JIT)
def _check_random_config(
    v_max, a_max, extent, omega_min, omega_max, yaw_max, yaw_rate_max, intensity_min
):
    if not (v_max > 0.0 and math.isfinite(v_max)):
        raise ValueError("v_max must be a finite number > 0")
    if not (a_max > 0.0 and math.isfinite(a_max)):
        raise ValueError("a_max must be a finite number > 0")
    for j in range(3):
        if not (extent[j] >= 0.0 and math.isfinite(extent[j])):
            raise ValueError("extent must be 3 finite numbers >= 0")
    if not (omega_min > 0.0 and omega_max > omega_min and math.isfinite(omega_max)):
        raise ValueError("omega_min, omega_max must satisfy 0 < omega_min < omega_max < inf")
    if not (yaw_max >= 0.0 and math.isfinite(yaw_max)):
        raise ValueError("yaw_max must be a finite number >= 0")
    if not (yaw_rate_max >= 0.0 and math.isfinite(yaw_rate_max)):
        raise ValueError("yaw_rate_max must be a finite number >= 0")
    if not (0.0 <= intensity_min <= 1.0):
        raise ValueError("intensity_min must be in [0, 1]")


@nb.njit(**_JIT)
def _random_smooth_row(
    seed,
    episode,
    v_max,
    a_max,
    p0,
    yaw0,
    start_time,
    extent,
    omega_min,
    omega_max,
    yaw_max,
    yaw_rate_max,
    intensity_min,
    out,
):
    """Draw one RandomSmooth track into ``out`` (TRAJ_PARAMS coefficients; no validation).

    Per position axis ``j``: ``p_j = p0_j + sum_k A_jk (1 - cos(w_jk s))``, ``s = t - start``,
    with ``w_jk`` uniform in band ``k`` of ``[omega_min, omega_max]`` (three bands, so the last
    harmonic is the fastest), raw ``A_j0, A_j1`` uniform in [-1, 1] and ``A_j2`` chosen so that
    ``p''(0) = 0`` (the track starts at rest with zero acceleration and jerk). The amplitudes are
    then scaled so ``2 sum_k |A_jk| <= extent_j``, ``sqrt(sum_j (sum_k |A_jk w_jk|)^2) <= v_max``
    and the same with ``w^2`` for ``a_max`` (triangle-inequality bounds, so the limits hold at
    every time), times an intensity uniform in ``[intensity_min, 1]``. Yaw is the same with two
    harmonics, bounded by ``yaw_max`` (excursion) and ``yaw_rate_max``.
    """
    for i in range(out.shape[0]):
        out[i] = 0.0
    base = rng.STREAM_TRACK
    bw = (omega_max - omega_min) / _RS_K
    vb2 = 0.0
    ab2 = 0.0
    for j in range(3):
        out[_RS_POS + j] = p0[j]
        # frequencies, one per band
        for k in range(_RS_K):
            u = rng.uniform(seed, episode, 0, base + _RI_FREQ + 3 * j + k)
            out[_RS_FREQ + _RS_K * j + k] = omega_min + bw * (k + u)
        # raw amplitudes; the last one cancels the initial acceleration
        acc0 = 0.0
        for k in range(_RS_K - 1):
            u = rng.uniform(seed, episode, 0, base + _RI_AMP + 3 * j + k)
            a = 2.0 * u - 1.0
            w = out[_RS_FREQ + _RS_K * j + k]
            out[_RS_AMP + _RS_K * j + k] = a
            acc0 += a * w * w
        wl = out[_RS_FREQ + _RS_K * j + _RS_K - 1]
        out[_RS_AMP + _RS_K * j + _RS_K - 1] = -acc0 / (wl * wl)
        # excursion bound |p_j - p0_j| <= 2 sum |A| <= extent_j
        sa = 0.0
        for k in range(_RS_K):
            sa += abs(out[_RS_AMP + _RS_K * j + k])
        e = extent[j] / (2.0 * sa) if sa > 0.0 else 0.0
        vb = 0.0
        ab = 0.0
        for k in range(_RS_K):
            a = out[_RS_AMP + _RS_K * j + k] * e
            w = out[_RS_FREQ + _RS_K * j + k]
            out[_RS_AMP + _RS_K * j + k] = a
            vb += abs(a) * w
            ab += abs(a) * w * w
        vb2 += vb * vb
        ab2 += ab * ab
    g = 1.0
    vb = math.sqrt(vb2)
    ab = math.sqrt(ab2)
    if vb * g > v_max:
        g = v_max / vb
    if ab * g > a_max:
        g = a_max / ab
    u = rng.uniform(seed, episode, 0, base + _RI_INTENSITY)
    g *= intensity_min + (1.0 - intensity_min) * u
    for i in range(3 * _RS_K):
        out[_RS_AMP + i] *= g
    # yaw
    out[_RS_YAW0] = yaw0
    out[_RS_START] = start_time
    bwy = (omega_max - omega_min) / _RS_KY
    for k in range(_RS_KY):
        u = rng.uniform(seed, episode, 0, base + _RI_YFREQ + k)
        out[_RS_YFREQ + k] = omega_min + bwy * (k + u)
    u = rng.uniform(seed, episode, 0, base + _RI_YAMP)
    b0 = 2.0 * u - 1.0
    nu0 = out[_RS_YFREQ]
    nu1 = out[_RS_YFREQ + 1]
    b1 = -b0 * nu0 * nu0 / (nu1 * nu1)
    sb = abs(b0) + abs(b1)
    sbr = abs(b0) * nu0 + abs(b1) * nu1
    gy = 0.0
    if sb > 0.0:
        gy = yaw_max / (2.0 * sb)
        if gy * sbr > yaw_rate_max:
            gy = yaw_rate_max / sbr
    u = rng.uniform(seed, episode, 0, base + _RI_YINTENSITY)
    gy *= intensity_min + (1.0 - intensity_min) * u
    out[_RS_YAMP] = b0 * gy
    out[_RS_YAMP + 1] = b1 * gy


@nb.njit(parallel=True, **_JIT)
def sample_random_smooth_into(
    seeds,
    episodes,
    v_max,
    a_max,
    p0,
    codes_out,
    coeffs_out,
    yaw0=0.0,
    start_time=0.0,
    extent=DEFAULT_EXTENT,
    omega_min=DEFAULT_OMEGA_MIN,
    omega_max=DEFAULT_OMEGA_MAX,
    yaw_max=DEFAULT_YAW_MAX,
    yaw_rate_max=DEFAULT_YAW_RATE_MAX,
    intensity_min=DEFAULT_INTENSITY_MIN,
):
    """Draw ``N`` RandomSmooth tracks (compiled, parallel over vehicles, no allocation per row).

    Row ``i`` is exactly (bit for bit) the encoding of
    ``RandomSmooth.sample(seeds[i], episodes[i], v_max, a_max, p0[i], ...)`` with the same
    keyword values; see ``RandomSmooth.sample`` for the meaning of the parameters.

    Args:
        seeds: (N,) uint64 per-vehicle seeds.
        episodes: (N,) uint64 per-vehicle episode counters.
        v_max: speed bound (m/s), > 0.
        a_max: acceleration bound (m/s^2), > 0.
        p0: (N, 3) or (3,) start positions (m, NED).
        codes_out: (N,) int64, receives ``CODE_RANDOM_SMOOTH``.
        coeffs_out: (N, TRAJ_PARAMS) float64, receives the coefficients.
        yaw0: start yaw (rad). start_time: time the track starts moving (s).
        extent: 3-tuple, largest excursion ``|p_j - p0_j|`` per axis (m).
        omega_min, omega_max: angular-frequency range of the harmonics (rad/s).
        yaw_max: largest yaw excursion (rad). yaw_rate_max: yaw-rate bound (rad/s).
        intensity_min: lower end of the random amplitude scale in [intensity_min, 1].

    Raises:
        ValueError: on mismatched shapes or invalid bounds.
    """
    n = seeds.shape[0]
    if episodes.shape[0] != n or codes_out.shape[0] != n or coeffs_out.shape[0] != n:
        raise ValueError("sample_random_smooth_into: seeds, episodes, codes_out, coeffs_out "
                         "need the same length N")
    if coeffs_out.shape[1] != TRAJ_PARAMS:
        raise ValueError("sample_random_smooth_into: coeffs_out must be (N, TRAJ_PARAMS)")
    _check_random_config(
        v_max, a_max, extent, omega_min, omega_max, yaw_max, yaw_rate_max, intensity_min
    )
    pb = np.broadcast_to(p0, (n, 3))
    for i in nb.prange(n):
        codes_out[i] = CODE_RANDOM_SMOOTH
        _random_smooth_row(
            seeds[i],
            episodes[i],
            v_max,
            a_max,
            pb[i],
            yaw0,
            start_time,
            extent,
            omega_min,
            omega_max,
            yaw_max,
            yaw_rate_max,
            intensity_min,
            coeffs_out[i],
        )


# --------------------------------------------------------------------------------------------
# Python API
# --------------------------------------------------------------------------------------------
class TrajectorySample(NamedTuple):
    """Reference samples at ``T`` times (leading axis ``T``; inertial NED, SI units).

    Attributes:
        position, velocity, acceleration, jerk, snap: (T, 3) ``p_ref`` and its derivatives
            (m, m/s, m/s^2, m/s^3, m/s^4).
        yaw, yaw_rate, yaw_acc: (T,) ``psi_ref`` (rad) and derivatives (rad/s, rad/s^2).
        attitude_mode: (T,) 1.0 in attitude-only segments, else 0.0.
        R_d: (T, 3, 3) desired attitude of attitude-only segments (identity otherwise).
        w_d, w_d_dot: (T, 3) desired body rates (desired frame, rad/s) and their derivative
            (rad/s^2); zero outside attitude-only segments.
    """

    position: np.ndarray
    velocity: np.ndarray
    acceleration: np.ndarray
    jerk: np.ndarray
    snap: np.ndarray
    yaw: np.ndarray
    yaw_rate: np.ndarray
    yaw_acc: np.ndarray
    attitude_mode: np.ndarray
    R_d: np.ndarray
    w_d: np.ndarray
    w_d_dot: np.ndarray

    @classmethod
    def from_packed(cls, packed: np.ndarray) -> "TrajectorySample":
        """Split packed samples (T, TRAJ_OUT) into named fields (views, no copy)."""
        p = np.asarray(packed, dtype=np.float64)
        if p.ndim != 2 or p.shape[1] != TRAJ_OUT:
            raise ValueError(f"packed samples must have shape (T, {TRAJ_OUT}), got {p.shape}")
        return cls(
            position=p[:, REF_POS],
            velocity=p[:, REF_VEL],
            acceleration=p[:, REF_ACC],
            jerk=p[:, REF_JERK],
            snap=p[:, REF_SNAP],
            yaw=p[:, REF_YAW],
            yaw_rate=p[:, REF_YAW_RATE],
            yaw_acc=p[:, REF_YAW_ACC],
            attitude_mode=p[:, REF_ATT_MODE],
            R_d=p[:, REF_RD].reshape(-1, 3, 3),
            w_d=p[:, REF_WD],
            w_d_dot=p[:, REF_WD_DOT],
        )


def _finite(name: str, value, *, positive: bool = False, nonnegative: bool = False) -> float:
    try:
        v = float(value)
    except (TypeError, ValueError):
        raise ValueError(f"{name} must be a number, got {value!r}") from None
    if not math.isfinite(v):
        raise ValueError(f"{name} must be finite, got {value!r}")
    if positive and v <= 0.0:
        raise ValueError(f"{name} must be > 0, got {value!r}")
    if nonnegative and v < 0.0:
        raise ValueError(f"{name} must be >= 0, got {value!r}")
    return v


def _vec(name: str, value, n: int = 3) -> tuple:
    a = np.asarray(value, dtype=np.float64)
    if a.shape != (n,) or not np.all(np.isfinite(a)):
        raise ValueError(f"{name} must be {n} finite numbers, got {value!r}")
    return tuple(float(x) for x in a)


def _mat(name: str, value, shape: tuple) -> tuple:
    a = np.asarray(value, dtype=np.float64)
    if a.shape != shape or not np.all(np.isfinite(a)):
        raise ValueError(f"{name} must be a finite array of shape {shape}, got {value!r}")
    return tuple(tuple(float(x) for x in row) for row in a)


class Trajectory:
    """Base class: a reference ``p_ref(t)``, ``psi_ref(t)`` (and attitude segments).

    Subclasses are frozen dataclasses that implement ``encode()``; evaluation always goes
    through the compiled ``eval_traj_into``.
    """

    code: ClassVar[int] = 0

    def encode(self) -> tuple[int, np.ndarray]:
        """``(code, coeffs)``: the kind and its (TRAJ_PARAMS,) float64 coefficients."""
        raise NotImplementedError

    @classmethod
    def _from_coeffs(cls, coeffs: np.ndarray) -> "Trajectory":
        raise NotImplementedError

    @property
    def duration_hint(self) -> float | None:
        """A natural end time (s) of the reference, or None when it has none."""
        return None

    def evaluate_packed(self, t) -> np.ndarray:
        """Packed samples (T, TRAJ_OUT) at times ``t`` (s; scalar or 1-D; scalar gives T = 1)."""
        tt = np.asarray(t, dtype=np.float64)
        if tt.ndim > 1:
            raise ValueError(f"t must be a scalar or a 1-D array, got shape {tt.shape}")
        tt = np.ascontiguousarray(np.atleast_1d(tt))
        code, coeffs = self.encode()
        out = np.empty((tt.shape[0], TRAJ_OUT))
        _eval_many(np.int64(code), coeffs, tt, out)
        return out

    def evaluate(self, t) -> TrajectorySample:
        """Reference at times ``t`` (s; scalar or 1-D array): a ``TrajectorySample`` whose
        arrays have a leading time axis (length 1 for a scalar ``t``)."""
        return TrajectorySample.from_packed(self.evaluate_packed(t))


def _coeffs(*values) -> np.ndarray:
    c = np.zeros(TRAJ_PARAMS)
    flat = []
    for v in values:
        if isinstance(v, tuple):
            for x in v:
                flat.extend(x if isinstance(x, tuple) else (x,))
        else:
            flat.append(v)
    c[: len(flat)] = flat
    return c


@dataclass(frozen=True)
class Hover(Trajectory):
    """Hold a fixed position and yaw.

    Attributes:
        position: (3,) hover point (m, NED; ``(0, 0, -4)`` is 4 m above the origin).
        yaw: yaw reference (rad).
    """

    position: tuple = (0.0, 0.0, -4.0)
    yaw: float = 0.0
    code: ClassVar[int] = CODE_HOVER

    def __post_init__(self) -> None:
        object.__setattr__(self, "position", _vec("position", self.position))
        object.__setattr__(self, "yaw", _finite("yaw", self.yaw))

    def encode(self) -> tuple[int, np.ndarray]:
        return self.code, _coeffs(self.position, self.yaw)

    @classmethod
    def _from_coeffs(cls, c: np.ndarray) -> "Hover":
        return cls(position=tuple(c[0:3]), yaw=c[3])


@dataclass(frozen=True)
class EllipticalHelix(Trajectory):
    """The paper's elliptical helix (section 6.3), with its values as defaults.

    Before ``start_time`` hold the first point ``(x0, y0, z0 - amplitude_z)`` with zero yaw
    and zero derivatives; from then on, with ``s = t - start_time``::

        p_ref = (x0 + forward_speed s, y0 + amplitude_y sin(w s), z0 - amplitude_z cos(w s))
        psi_ref = yaw_amplitude sin(yaw_frequency s)

    Defaults give the paper's ``p_ref = (s, sin(pi s/7), -4 - cos(pi s/7))``,
    ``psi_ref = sin(0.3 s)``, held at ``(0, 0, -5)`` until 10 s. The reference velocity steps
    from 0 to ``(forward_speed, amplitude_y w, 0)`` at the start.

    Attributes:
        start_time: time the helix starts (s), >= 0.
        center: (3,) ``(x0, y0, z0)`` (m, NED).
        forward_speed: speed along x (m/s).
        amplitude_y, amplitude_z: semi-axes of the cross-section (m).
        angular_frequency: ``w`` of the cross-section (rad/s).
        yaw_amplitude: (rad). yaw_frequency: (rad/s).
    """

    start_time: float = 10.0
    center: tuple = (0.0, 0.0, -4.0)
    forward_speed: float = 1.0
    amplitude_y: float = 1.0
    amplitude_z: float = 1.0
    angular_frequency: float = math.pi / 7.0
    yaw_amplitude: float = 1.0
    yaw_frequency: float = 0.3
    code: ClassVar[int] = CODE_HELIX

    def __post_init__(self) -> None:
        s = lambda k, v: object.__setattr__(self, k, v)  # noqa: E731 (frozen dataclass)
        s("start_time", _finite("start_time", self.start_time, nonnegative=True))
        s("center", _vec("center", self.center))
        for name in ("forward_speed", "amplitude_y", "amplitude_z", "angular_frequency",
                     "yaw_amplitude", "yaw_frequency"):
            s(name, _finite(name, getattr(self, name)))

    def encode(self) -> tuple[int, np.ndarray]:
        return self.code, _coeffs(
            self.center, self.start_time, self.forward_speed, self.amplitude_y,
            self.amplitude_z, self.angular_frequency, self.yaw_amplitude, self.yaw_frequency,
        )

    @classmethod
    def _from_coeffs(cls, c: np.ndarray) -> "EllipticalHelix":
        return cls(start_time=c[3], center=tuple(c[0:3]), forward_speed=c[4],
                   amplitude_y=c[5], amplitude_z=c[6], angular_frequency=c[7],
                   yaw_amplitude=c[8], yaw_frequency=c[9])


@dataclass(frozen=True)
class Figure8(Trajectory):
    """The paper's figure-8 (section 6.4), with its values as defaults.

    Before ``start_time`` hold the first point ``(cx + amplitude_x, cy, cz)``; from then on,
    with ``s = t - start_time``::

        p_ref = (cx + amplitude_x cos(frequency_x s), cy + amplitude_y sin(frequency_y s), cz)

    and a constant ``psi_ref = yaw``. Defaults give ``(8 cos(0.35 s), 8 sin(0.7 s), -4)`` held at
    ``(8, 0, -4)`` until 10 s: peak speed 6.26 m/s, peak acceleration 3.98 m/s^2, and a velocity
    step of ``amplitude_y frequency_y = 5.6`` m/s (along y) at the start.

    Attributes:
        start_time: time the figure-8 starts (s), >= 0.
        center: (3,) (m, NED).
        amplitude_x, amplitude_y: (m). frequency_x, frequency_y: (rad/s).
        yaw: constant yaw reference (rad).
    """

    start_time: float = 10.0
    center: tuple = (0.0, 0.0, -4.0)
    amplitude_x: float = 8.0
    amplitude_y: float = 8.0
    frequency_x: float = 0.35
    frequency_y: float = 0.7
    yaw: float = 0.0
    code: ClassVar[int] = CODE_FIGURE8

    def __post_init__(self) -> None:
        s = lambda k, v: object.__setattr__(self, k, v)  # noqa: E731 (frozen dataclass)
        s("start_time", _finite("start_time", self.start_time, nonnegative=True))
        s("center", _vec("center", self.center))
        for name in ("amplitude_x", "amplitude_y", "frequency_x", "frequency_y", "yaw"):
            s(name, _finite(name, getattr(self, name)))

    @property
    def duration_hint(self) -> float | None:
        """End of the first period of the x motion, ``start_time + 2 pi / frequency_x`` (s): one
        full figure-8 when ``frequency_y = 2 frequency_x``."""
        if self.frequency_x == 0.0:
            return None
        return self.start_time + 2.0 * math.pi / abs(self.frequency_x)

    def encode(self) -> tuple[int, np.ndarray]:
        return self.code, _coeffs(
            self.center, self.start_time, self.amplitude_x, self.amplitude_y,
            self.frequency_x, self.frequency_y, self.yaw,
        )

    @classmethod
    def _from_coeffs(cls, c: np.ndarray) -> "Figure8":
        return cls(start_time=c[3], center=tuple(c[0:3]), amplitude_x=c[4], amplitude_y=c[5],
                   frequency_x=c[6], frequency_y=c[7], yaw=c[8])


@dataclass(frozen=True)
class Flip(Trajectory):
    """The paper's flip (section 6.2): hover, one full attitude-only turn, hover elsewhere.

    Position reference ``hover_position`` before and during the flip, ``final_position`` from
    ``flip_start + flip_duration`` on (a step); yaw ``yaw`` throughout. During
    ``[flip_start, flip_start + flip_duration)`` the sample has ``attitude_mode = 1`` and, with
    ``t' = t - flip_start``, ``w = 2 pi / flip_duration`` (4 pi rad/s for 0.5 s)::

        R_d(t) = Rz(yaw) (I + sin(w t') a^ + (1 - cos(w t')) (a a^T - I))
        w_d = w a  (desired frame, rad/s),   w_d_dot = 0

    With ``yaw = 0`` this is exactly equations.md's formula. Outside the segment
    ``attitude_mode = 0``, ``R_d = I``, ``w_d = w_d_dot = 0``. ``w_d`` steps at both ends of the
    segment (outside the paper's C^3 Assumption 1).

    Attributes:
        hover_position: (3,) (m, NED).
        flip_start: (s), >= 0.
        flip_duration: (s), > 0.
        axis: (3,) rotation axis in the desired frame; normalized on construction.
        final_position: (3,) (m, NED).
        yaw: (rad).
    """

    hover_position: tuple = (0.0, 0.0, -4.0)
    flip_start: float = 15.0
    flip_duration: float = 0.5
    axis: tuple = (0.0, 1.0, 0.0)
    final_position: tuple = (0.0, 0.0, -2.0)
    yaw: float = 0.0
    code: ClassVar[int] = CODE_FLIP

    def __post_init__(self) -> None:
        s = lambda k, v: object.__setattr__(self, k, v)  # noqa: E731 (frozen dataclass)
        s("hover_position", _vec("hover_position", self.hover_position))
        s("flip_start", _finite("flip_start", self.flip_start, nonnegative=True))
        s("flip_duration", _finite("flip_duration", self.flip_duration, positive=True))
        a = np.array(_vec("axis", self.axis))
        n = float(np.linalg.norm(a))
        if n == 0.0:
            raise ValueError("axis must be a nonzero 3-vector")
        if abs(n - 1.0) > 1e-15:
            a = a / n
        s("axis", tuple(float(x) for x in a))
        s("final_position", _vec("final_position", self.final_position))
        s("yaw", _finite("yaw", self.yaw))

    @property
    def rate(self) -> float:
        """Turn rate ``w = 2 pi / flip_duration`` (rad/s)."""
        return 2.0 * math.pi / self.flip_duration

    @property
    def flip_end(self) -> float:
        """``flip_start + flip_duration`` (s)."""
        return self.flip_start + self.flip_duration

    @property
    def duration_hint(self) -> float | None:
        """End of the attitude-only segment (s)."""
        return self.flip_end

    def encode(self) -> tuple[int, np.ndarray]:
        return self.code, _coeffs(
            self.hover_position, self.flip_start, self.flip_duration, self.axis,
            self.final_position, self.yaw,
        )

    @classmethod
    def _from_coeffs(cls, c: np.ndarray) -> "Flip":
        return cls(hover_position=tuple(c[0:3]), flip_start=c[3], flip_duration=c[4],
                   axis=tuple(c[5:8]), final_position=tuple(c[8:11]), yaw=c[11])


@dataclass(frozen=True)
class RandomSmooth(Trajectory):
    """Smooth random training track: sums of ``(1 - cos)`` harmonics, starting at rest.

    With ``s = t - start_time`` (hold ``position``, ``yaw`` before)::

        p_j(t)   = position_j + sum_k amplitudes[j][k] (1 - cos(frequencies[j][k] s))
        psi(t)   = yaw + sum_k yaw_amplitudes[k] (1 - cos(yaw_frequencies[k] s))

    so ``p(start) = position`` and the velocity and jerk are zero there; ``sample`` also picks
    amplitudes with zero acceleration (and zero yaw acceleration) at the start, so the track
    joins the hold C^3-continuously (only the snap steps). Use ``sample`` to draw one.

    Attributes:
        position: (3,) start point (m, NED).
        yaw: start yaw (rad).
        start_time: (s).
        amplitudes: 3x3 ``A[j][k]`` (m), axis ``j``, harmonic ``k``.
        frequencies: 3x3 ``w[j][k]`` (rad/s).
        yaw_amplitudes: (2,) (rad). yaw_frequencies: (2,) (rad/s).
    """

    position: tuple = (0.0, 0.0, -4.0)
    yaw: float = 0.0
    start_time: float = 0.0
    amplitudes: tuple = ((0.0,) * 3,) * 3
    frequencies: tuple = ((1.0,) * 3,) * 3
    yaw_amplitudes: tuple = (0.0, 0.0)
    yaw_frequencies: tuple = (1.0, 1.0)
    code: ClassVar[int] = CODE_RANDOM_SMOOTH

    def __post_init__(self) -> None:
        s = lambda k, v: object.__setattr__(self, k, v)  # noqa: E731 (frozen dataclass)
        s("position", _vec("position", self.position))
        s("yaw", _finite("yaw", self.yaw))
        s("start_time", _finite("start_time", self.start_time))
        s("amplitudes", _mat("amplitudes", self.amplitudes, (3, _RS_K)))
        s("frequencies", _mat("frequencies", self.frequencies, (3, _RS_K)))
        s("yaw_amplitudes", _vec("yaw_amplitudes", self.yaw_amplitudes, _RS_KY))
        s("yaw_frequencies", _vec("yaw_frequencies", self.yaw_frequencies, _RS_KY))

    def encode(self) -> tuple[int, np.ndarray]:
        return self.code, _coeffs(
            self.position, self.yaw, self.start_time, self.amplitudes, self.frequencies,
            self.yaw_amplitudes, self.yaw_frequencies,
        )

    @classmethod
    def _from_coeffs(cls, c: np.ndarray) -> "RandomSmooth":
        return cls(
            position=tuple(c[_RS_POS:_RS_POS + 3]),
            yaw=c[_RS_YAW0],
            start_time=c[_RS_START],
            amplitudes=c[_RS_AMP:_RS_FREQ].reshape(3, _RS_K),
            frequencies=c[_RS_FREQ:_RS_YAMP].reshape(3, _RS_K),
            yaw_amplitudes=tuple(c[_RS_YAMP:_RS_YFREQ]),
            yaw_frequencies=tuple(c[_RS_YFREQ:_RS_END]),
        )

    @classmethod
    def sample(
        cls,
        seed: int,
        episode: int,
        v_max: float = 2.0,
        a_max: float = 3.0,
        p0=(0.0, 0.0, -4.0),
        *,
        yaw0: float = 0.0,
        start_time: float = 0.0,
        extent=DEFAULT_EXTENT,
        omega_min: float = DEFAULT_OMEGA_MIN,
        omega_max: float = DEFAULT_OMEGA_MAX,
        yaw_max: float = DEFAULT_YAW_MAX,
        yaw_rate_max: float = DEFAULT_YAW_RATE_MAX,
        intensity_min: float = DEFAULT_INTENSITY_MIN,
    ) -> "RandomSmooth":
        """Draw a track from the counter-based RNG: a pure function of ``(seed, episode)``.

        Draws ``rng.uniform(seed, episode, 0, rng.STREAM_TRACK + i)``. Per axis three harmonics
        with frequencies in three bands of ``[omega_min, omega_max]``; the amplitudes are scaled
        so that at every time ``|v| <= v_max``, ``|a| <= a_max``, ``|p_j - p0_j| <= extent_j``,
        ``|psi - yaw0| <= yaw_max`` and ``|psi_dot| <= yaw_rate_max`` (triangle-inequality
        bounds), times a random intensity in ``[intensity_min, 1]``. The track starts at rest at
        ``p0`` with zero acceleration and jerk. ``sample_random_smooth_into`` gives the same
        coefficients bit for bit.

        Args:
            seed: any int (reduced to 64 bits as ``rng.seed_to_key`` does).
            episode: episode counter, int >= 0 (reduced to 64 bits).
            v_max: speed bound (m/s), > 0.
            a_max: acceleration bound (m/s^2), > 0.
            p0: (3,) start position (m, NED).
            yaw0: start yaw (rad).
            start_time: time the track starts moving (s).
            extent: (3,) largest excursion per axis (m), >= 0.
            omega_min, omega_max: angular-frequency range of the harmonics (rad/s).
            yaw_max: largest yaw excursion (rad), >= 0 (0 disables yaw motion).
            yaw_rate_max: yaw-rate bound (rad/s), >= 0.
            intensity_min: lower end of the random amplitude scale, in [0, 1].

        Raises:
            ValueError: on invalid bounds.
        """
        p0v = np.array(_vec("p0", p0))
        ext = _vec("extent", extent)
        args = (
            _finite("v_max", v_max), _finite("a_max", a_max), p0v, _finite("yaw0", yaw0),
            _finite("start_time", start_time), ext, float(omega_min), float(omega_max),
            float(yaw_max), float(yaw_rate_max), float(intensity_min),
        )
        _check_random_config(args[0], args[1], ext, *args[6:])
        coeffs = np.zeros(TRAJ_PARAMS)
        _random_smooth_row(
            np.uint64(rng.seed_to_key(seed)),
            np.uint64(int(episode) & 0xFFFFFFFFFFFFFFFF),
            *args,
            coeffs,
        )
        return cls._from_coeffs(coeffs)


_BY_CODE: dict[int, type] = {
    CODE_HOVER: Hover,
    CODE_HELIX: EllipticalHelix,
    CODE_FIGURE8: Figure8,
    CODE_FLIP: Flip,
    CODE_RANDOM_SMOOTH: RandomSmooth,
}


def decode(code: int, coeffs) -> Trajectory:
    """The trajectory object of an encoding (inverse of ``encode``).

    Raises:
        ValueError: unknown code or coefficients of the wrong length.
    """
    c = np.asarray(coeffs, dtype=np.float64)
    if c.shape != (TRAJ_PARAMS,):
        raise ValueError(f"coeffs must have shape ({TRAJ_PARAMS},), got {c.shape}")
    try:
        cls = _BY_CODE[int(code)]
    except KeyError:
        raise ValueError(f"unknown trajectory code {code}; known: {sorted(_BY_CODE)}") from None
    return cls._from_coeffs(c)


def _random_factory(seed: int = 0, episode: int = 0, **kw) -> RandomSmooth:
    return RandomSmooth.sample(seed, episode, **kw)


_FACTORIES: dict[str, Callable[..., Trajectory]] = {
    "hover": Hover,
    "helix": EllipticalHelix,
    "figure8": Figure8,
    "flip": Flip,
    "random": _random_factory,
}


def trajectory_names() -> list[str]:
    """Names accepted by ``make_trajectory``."""
    return list(_FACTORIES)


def make_trajectory(name: str, **kw) -> Trajectory:
    """Build a trajectory by name: ``"hover"``, ``"helix"``, ``"figure8"``, ``"flip"``
    (keyword arguments go to the class) or ``"random"`` (``RandomSmooth.sample``; ``seed`` and
    ``episode`` default to 0, the other keywords as ``sample`` takes them).

    Raises:
        KeyError: unknown name; the message lists the known names.
    """
    try:
        factory = _FACTORIES[name]
    except KeyError:
        raise KeyError(
            f"unknown trajectory {name!r}; known trajectories: {', '.join(_FACTORIES)}"
        ) from None
    return factory(**kw)


def warmup() -> None:
    """Compile (or load from the cache) every kernel with the argument types the environments
    use: ``eval_traj_batch``, ``sample_random_smooth_into`` with (3,) and (N, 3) ``p0``, and
    the single-trajectory path of ``evaluate`` and ``RandomSmooth.sample``."""
    n = 2
    codes = np.empty(n, dtype=np.int64)
    coeffs = np.empty((n, TRAJ_PARAMS))
    seeds = np.zeros(n, dtype=np.uint64)
    sample_random_smooth_into(seeds, seeds, 2.0, 3.0, np.zeros(3), codes, coeffs)
    sample_random_smooth_into(seeds, seeds, 2.0, 3.0, np.zeros((n, 3)), codes, coeffs)
    out = np.empty((n, TRAJ_OUT))
    eval_traj_batch(codes, coeffs, np.zeros(n), out)
    eval_traj_into(np.int64(CODE_HOVER), coeffs[0], 0.0, out[0])
    for traj in (Hover(), EllipticalHelix(), Figure8(), Flip(), RandomSmooth.sample(0, 0)):
        traj.evaluate(0.0)
