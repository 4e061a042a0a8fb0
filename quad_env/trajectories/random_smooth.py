"""Smooth random training tracks (code ``CODE_RANDOM_SMOOTH``): sums of ``(1 - cos)`` harmonics
starting at rest. Coefficients: 0:3 position, 3 yaw, 4 start_time, 5:14 amplitudes (axis-major
3x3), 14:23 frequencies (3x3), 23:25 yaw_amplitudes, 25:27 yaw_frequencies. Tracks are drawn by
``quad_env.trajectories.sampler`` (``RandomSmooth.sample`` for one, ``sample_random_smooth_into``
for many)."""

from __future__ import annotations

import math
from dataclasses import dataclass
from typing import ClassVar

import numba as nb
import numpy as np

from quad_env import rng
from quad_env.trajectories.base import (_JIT, _POS, _YAW, _YAW_ACC, _YAW_RATE, CODE_RANDOM_SMOOTH,
                                        TRAJ_PARAMS, Trajectory, _check_fields, _coeffs,
                                        _finite, _mat, _vec)
from quad_env.trajectories.harmonics import _add_one_minus_cos

__all__ = ["RandomSmooth", "DEFAULT_EXTENT", "DEFAULT_OMEGA_MIN", "DEFAULT_OMEGA_MAX",
           "DEFAULT_YAW_MAX", "DEFAULT_YAW_RATE_MAX", "DEFAULT_INTENSITY_MIN"]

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


# RandomSmooth sampler defaults (shared by the class and the batched sampler).
DEFAULT_EXTENT = (2.0, 2.0, 1.0)
DEFAULT_OMEGA_MIN = 0.2
DEFAULT_OMEGA_MAX = 1.2
DEFAULT_YAW_MAX = 0.5
DEFAULT_YAW_RATE_MAX = 0.5
DEFAULT_INTENSITY_MIN = 0.3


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
    name: ClassVar[str] = "random"

    def __post_init__(self) -> None:
        _check_fields(self, vectors=("position",), finite=("yaw", "start_time"))
        s = lambda k, v: object.__setattr__(self, k, v)  # noqa: E731 (frozen dataclass)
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
    def make(cls, seed: int = 0, episode: int = 0, **kw) -> "RandomSmooth":
        """``make_trajectory("random", ...)``: ``sample(seed, episode, **kw)``."""
        return cls.sample(seed, episode, **kw)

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
        from quad_env.trajectories.sampler import _check_random_config, _random_smooth_row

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

