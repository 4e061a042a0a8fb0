"""The paper's figure-8 (section 6.4; code ``CODE_FIGURE8``; coefficients 0:3 centre,
3 start_time, 4 amplitude_x, 5 amplitude_y, 6 frequency_x, 7 frequency_y, 8 yaw)."""

from __future__ import annotations

import math
from dataclasses import dataclass
from typing import ClassVar

import numba as nb
import numpy as np

from quad_env.trajectories.base import (_JIT, _POS, _YAW, CODE_FIGURE8, Trajectory, _check_fields,
                                        _coeffs)
from quad_env.trajectories.harmonics import _add_cos, _add_sin

__all__ = ["Figure8"]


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
    name: ClassVar[str] = "figure8"

    def __post_init__(self) -> None:
        _check_fields(self, nonnegative=("start_time",), vectors=("center",),
                      finite=("amplitude_x", "amplitude_y", "frequency_x", "frequency_y", "yaw"))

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

