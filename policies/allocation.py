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

from quad_env.mixer import PRIORITY_THRUST, mix_into, thrust_interval
from quad_env.params import QuadrotorParams

__all__ = ["AllocationModel", "feasible_wrench_one", "limit_yaw_one", "limit_yaw_batch",
           "mix_priority_one", "mix_priority_batch"]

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


@nb.njit(**_JIT)
def _thrust_interval(ainv, tx, ty, tz, fmin, fmax):
    """Collective-thrust interval (lo, hi) that leaves the torque ``(tx, ty, tz)`` feasible
    (``quad_env.mixer.thrust_interval``)."""
    tr = np.empty(4)
    tyaw = np.empty(4)
    for i in range(4):
        tr[i] = ainv[4 * i + 1] * tx + ainv[4 * i + 2] * ty
        tyaw[i] = ainv[4 * i + 3] * tz
    return thrust_interval(ainv, 0, fmin, fmax, 1.0, 1.0, tr, tyaw)


@nb.njit(**_JIT)
def feasible_wrench_one(w, ainv, fmin, fmax):
    """The output stage: ``w`` (4,) replaced in place by the wrench the nominal rotors give
    under the priority roll/pitch > thrust > yaw (``quad_env.mixer``, ``PRIORITY_THRUST``), so
    that the plant's mixer (which would favour yaw over thrust) gets a feasible wrench. Returns
    True if changed."""
    thrusts = np.empty(4)
    out = np.empty(4)
    work = np.empty(12)
    changed = mix_into(ainv, 0, fmin, fmax, w[0], w[1], w[2], w[3], PRIORITY_THRUST, thrusts,
                       out, work)
    for k in range(4):
        w[k] = out[k]
    return changed


#: the former name of the output stage (it clipped the yaw torque only)
limit_yaw_one = feasible_wrench_one


@nb.njit(**_JIT)
def limit_yaw_batch(wrench, ainv, fmin, fmax):
    """``feasible_wrench_one`` for every row of ``wrench`` (N, 4), in place."""
    for n in range(wrench.shape[0]):
        feasible_wrench_one(wrench[n], ainv, fmin, fmax)


@nb.njit(**_JIT)
def mix_priority_one(wrench, ainv, fmin, fmax, k_f, n_out):
    """Rotor speed commands ``n_out`` (4,) (rad/s) for the wrench (4,) with the priority
    roll/pitch torque > collective thrust > yaw torque (``quad_env.mixer``). ``wrench`` is not
    modified."""
    out = np.empty(4)
    work = np.empty(12)
    mix_into(ainv, 0, fmin, fmax, wrench[0], wrench[1], wrench[2], wrench[3], PRIORITY_THRUST,
             n_out, out, work)
    for i in range(4):
        n_out[i] = math.sqrt(n_out[i] / k_f)


@nb.njit(**_JIT)
def mix_priority_batch(wrench, ainv, fmin, fmax, k_f, n_out):
    """``mix_priority_one`` for every row: wrenches (N, 4) -> rotor speeds ``n_out`` (N, 4)."""
    for n in range(wrench.shape[0]):
        mix_priority_one(wrench[n], ainv, fmin, fmax, k_f, n_out[n])
