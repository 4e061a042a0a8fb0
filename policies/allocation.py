"""Actuator-aware output stage: the wrench the nominal rotors can give under the priority
roll/pitch > thrust > yaw, and the rotor speeds for it (the one mixer, ``quad_env.mixer``, with
``PRIORITY_THRUST``).

Why: the plant's wrench mixer (``quad_env.mixer.mix_wrench``, ``PRIORITY_YAW``) gives yaw torque
priority over collective thrust. A small quadrotor's yaw authority is tiny (the Mambo: 1.5e-3
N m, from rotor drag), so a yaw demand beyond it makes the mixer move the collective thrust to
mid-range to maximize yaw authority, and the vehicle loses altitude control. With the paper's
51-fold inertia jump the yaw loop saturates for seconds after the helix starts (yaw rate step of
0.3 rad/s against 0.3 rad/s^2 of yaw acceleration) and the vehicle climbs away. Giving up yaw
first (what PX4's mixer does) leaves the thrust alone: the output stage hands the plant a wrench
that the rotors can give, so the plant's mixer leaves it as it is. The controller laws
themselves are untouched; this is the allocation step between the controller and the rotors,
computed with the NOMINAL airframe's rotor limits.
"""

from __future__ import annotations

import math

import numba as nb
import numpy as np

from quad_env.mixer import PRIORITY_THRUST, mix_into, thrust_interval4
from quad_env.params import QuadrotorParams

__all__ = ["AllocationModel", "WORK_DIM", "feasible_wrench_one",
           "mix_priority_one"]

_JIT = dict(cache=True, nogil=True, error_model="numpy")


class AllocationModel:
    """Rotor model of an airframe for the output stage: ``ainv`` (16,) row-major ``A^-1``,
    rotor thrust limits ``fmin``, ``fmax`` (N) and ``k_f``."""

    def __init__(self, params: QuadrotorParams):
        self.params = params
        self.ainv = np.ascontiguousarray(params.allocation_inverse.ravel())
        self.fmin = float(params.rotor_thrust_min)
        self.fmax = float(params.rotor_thrust_max)
        self.k_f = float(params.k_f)
        self.n_min = float(params.rotor_speed_min)
        self.n_max = float(params.rotor_speed_max)


@nb.njit(inline="always", **_JIT)
def _thrust_interval(ainv, tx, ty, tz, fmin, fmax):
    """Collective-thrust interval (lo, hi) that leaves the torque ``(tx, ty, tz)`` feasible
    (``quad_env.mixer.thrust_interval4``)."""
    return thrust_interval4(ainv, 0, fmin, fmax,
                            ainv[1] * tx + ainv[2] * ty + ainv[3] * tz,
                            ainv[5] * tx + ainv[6] * ty + ainv[7] * tz,
                            ainv[9] * tx + ainv[10] * ty + ainv[11] * tz,
                            ainv[13] * tx + ainv[14] * ty + ainv[15] * tz)


#: floats of scratch the output-stage functions take (``work``)
WORK_DIM = 20


@nb.njit(inline="always", **_JIT)
def feasible_wrench_one(w, ainv, fmin, fmax, work):
    """The output stage: ``w`` (4,) replaced in place by the wrench the nominal rotors give
    under the priority roll/pitch > thrust > yaw (``quad_env.mixer``, ``PRIORITY_THRUST``), so
    that the plant's mixer (which would favour yaw over thrust) gets a feasible wrench. Returns
    True if changed; ``work`` is (>= WORK_DIM,) scratch."""
    out = work[4:8]
    changed = mix_into(ainv, 0, fmin, fmax, w[0], w[1], w[2], w[3], PRIORITY_THRUST, work[0:4],
                       out, work[8:20])
    for k in range(4):
        w[k] = out[k]
    return changed



@nb.njit(inline="always", **_JIT)
def mix_priority_one(wrench, ainv, fmin, fmax, k_f, n_out, work):
    """Rotor speed commands ``n_out`` (4,) (rad/s) for the wrench (4,) with the priority
    roll/pitch torque > collective thrust > yaw torque (``quad_env.mixer``). ``wrench`` is not
    modified; ``work`` is (>= WORK_DIM,) scratch."""
    mix_into(ainv, 0, fmin, fmax, wrench[0], wrench[1], wrench[2], wrench[3], PRIORITY_THRUST,
             n_out, work[4:8], work[8:20])
    for i in range(4):
        n_out[i] = math.sqrt(n_out[i] / k_f)
