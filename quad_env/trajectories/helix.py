"""The paper's elliptical helix (section 6.3; code ``CODE_HELIX``; coefficients 0:3 centre,
3 start_time, 4 forward_speed, 5 amplitude_y, 6 amplitude_z, 7 angular_frequency, 8 yaw_amplitude,
9 yaw_frequency)."""

from __future__ import annotations

import math
from dataclasses import dataclass
from typing import ClassVar

import numba as nb
import numpy as np

from quad_env.trajectories.base import (_JIT, _POS, _VEL, _YAW, _YAW_ACC, _YAW_RATE, CODE_HELIX,
                                        Trajectory, _check_fields, _coeffs)
from quad_env.trajectories.harmonics import _add_cos, _add_sin

__all__ = ["EllipticalHelix"]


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
    name: ClassVar[str] = "helix"

    def __post_init__(self) -> None:
        _check_fields(self, nonnegative=("start_time",), vectors=("center",),
                      finite=("forward_speed", "amplitude_y", "amplitude_z", "angular_frequency",
                              "yaw_amplitude", "yaw_frequency"))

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

