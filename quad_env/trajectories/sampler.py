"""The random-track sampler: ``RandomSmooth`` tracks drawn from counter-based random numbers
(``quad_env.rng``), compiled. ``_random_smooth_row`` draws one track (the environments' kernel
calls it per vehicle); ``sample_random_smooth_into`` draws many, row ``i`` bit for bit
``RandomSmooth.sample(seeds[i], episodes[i], ...)``."""

from __future__ import annotations

import math

import numba as nb
import numpy as np

from quad_env import rng, threads
from quad_env.trajectories.base import _JIT, CODE_RANDOM_SMOOTH, TRAJ_PARAMS  # noqa: F401 (body)
from quad_env.trajectories.random_smooth import (
    _RS_AMP, _RS_FREQ, _RS_K, _RS_KY, _RS_POS, _RS_START, _RS_YAMP, _RS_YAW0, _RS_YFREQ,
    DEFAULT_EXTENT, DEFAULT_INTENSITY_MIN, DEFAULT_OMEGA_MAX, DEFAULT_OMEGA_MIN, DEFAULT_YAW_MAX,
    DEFAULT_YAW_RATE_MAX,
)

__all__ = ["sample_random_smooth_into"]

# RandomSmooth: random-number indices, offsets from rng.STREAM_TRACK
_RI_FREQ = 0  # + 3 j + k
_RI_AMP = 9  # + 3 j + k (k < K - 1; the last harmonic is fixed by p''(0) = 0)
_RI_INTENSITY = 18
_RI_YFREQ = 19  # + k
_RI_YAMP = 21
_RI_YINTENSITY = 22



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
def _random_smooth_row(seed, episode, v_max, a_max, p0, yaw0, start_time, extent, omega_min,
                       omega_max, yaw_max, yaw_rate_max, intensity_min, out):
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



_sample_serial, _sample_parallel = threads.row_kernels(
    "sample_random_smooth",
    "seeds, episodes, v_max, a_max, p0, yaw0, start_time, extent, omega_min, omega_max, yaw_max, "
    "yaw_rate_max, intensity_min, codes_out, coeffs_out", """
    codes_out[i] = CODE_RANDOM_SMOOTH
    _random_smooth_row(seeds[i], episodes[i], v_max, a_max, p0[i], yaw0, start_time, extent,
                       omega_min, omega_max, yaw_max, yaw_rate_max, intensity_min, coeffs_out[i])
    """, globals())


def sample_random_smooth_into(seeds, episodes, v_max, a_max, p0, codes_out, coeffs_out, yaw0=0.0,
                              start_time=0.0, extent=DEFAULT_EXTENT, omega_min=DEFAULT_OMEGA_MIN,
                              omega_max=DEFAULT_OMEGA_MAX, yaw_max=DEFAULT_YAW_MAX,
                              yaw_rate_max=DEFAULT_YAW_RATE_MAX,
                              intensity_min=DEFAULT_INTENSITY_MIN):
    """Draw ``N`` RandomSmooth tracks (compiled, serial below ``threads.PARALLEL_MIN_VEHICLES``
    vehicles, else parallel; no allocation per row).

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
    pb = np.broadcast_to(np.asarray(p0, dtype=np.float64), (n, 3))
    threads.run_rows(_sample_serial, _sample_parallel, seeds, episodes, v_max, a_max, pb, yaw0,
                     start_time, extent, omega_min, omega_max, yaw_max, yaw_rate_max,
                     intensity_min, codes_out, coeffs_out)
