"""The paper's flip (section 6.2; code ``CODE_FLIP``; coefficients 0:3 hover_position,
3 flip_start, 4 flip_duration, 5:8 axis (unit), 8:11 final_position, 11 yaw): the one family with
an attitude-only segment (``attitude_mode``, ``R_d``, ``w_d`` of the sample)."""

from __future__ import annotations

import math
from dataclasses import dataclass
from typing import ClassVar

import numba as nb
import numpy as np

from quad_env.trajectories.base import (_JIT, _MODE, _POS, _RD, _WD, _YAW, CODE_FLIP, Trajectory,
                                        _check_fields, _coeffs, _vec)

__all__ = ["Flip"]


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
    name: ClassVar[str] = "flip"

    def __post_init__(self) -> None:
        _check_fields(self, vectors=("hover_position", "final_position"), finite=("yaw",),
                      nonnegative=("flip_start",), positive=("flip_duration",))
        a = np.array(_vec("axis", self.axis))
        n = float(np.linalg.norm(a))
        if n == 0.0:
            raise ValueError("axis must be a nonzero 3-vector")
        if abs(n - 1.0) > 1e-15:
            a = a / n
        object.__setattr__(self, "axis", tuple(float(x) for x in a))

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

