"""The hover: hold a fixed position and yaw (code ``CODE_HOVER``; coefficients 0:3 position,
3 yaw)."""

from __future__ import annotations

from dataclasses import dataclass
from typing import ClassVar

import numba as nb
import numpy as np

from quad_env.trajectories.base import (_JIT, _POS, _YAW, CODE_HOVER, Trajectory, _check_fields,
                                        _coeffs)

__all__ = ["Hover"]


@nb.njit(**_JIT)
def _eval_hover(c, t, out):
    out[_POS + 0] = c[0]
    out[_POS + 1] = c[1]
    out[_POS + 2] = c[2]
    out[_YAW] = c[3]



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
    name: ClassVar[str] = "hover"

    def __post_init__(self) -> None:
        _check_fields(self, vectors=("position",), finite=("yaw",))

    def encode(self) -> tuple[int, np.ndarray]:
        return self.code, _coeffs(self.position, self.yaw)

    @classmethod
    def _from_coeffs(cls, c: np.ndarray) -> "Hover":
        return cls(position=tuple(c[0:3]), yaw=c[3])

