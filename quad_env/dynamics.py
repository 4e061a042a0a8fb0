"""Batched, compiled quadrotor plant (``equations.md`` section 2).

N vehicles advance together by one control period ``ctrl_dt`` in one compiled call, with
``substeps`` steps of the classical 4th-order Runge-Kutta method (default 200 Hz control,
1 kHz physics). A single vehicle is the N = 1 case.

Model (inertial NED, body FRD, ``R`` body -> inertial)::

    p_dot = v
    v_dot = g e3 - (f/m) R e3 + (f_ext + f_drag)/m,     f_drag = -R diag(c_drag) R^T v
    R_dot = R hat(w)
    J w_dot = -w x (J w) + tau + tau_ext
    n_dot = (n_cmd - n) / tau_motor                    (n = n_cmd when tau_motor = 0)
                                                       (integrated exactly: command held)
    [f, tau] = A [k_f n_i^2]

The rotation matrix is integrated entry-wise by RK4 and pulled back onto SO(3) after every
substep with one Newton step of the polar decomposition. RK4 leaves it ``O(h^5)`` off the
manifold, the projection moves it by as much, so the method stays 4th order and
``|R^T R - I|`` stays at round-off level however long the flight.

Actuators (``actuator=``):

- ``"rotors"`` (default): commands are rotor speeds, or a wrench that the mixer turns into rotor
  speeds. Rotor speeds are clipped to ``[n_min, n_max]``; the motor lag is a first-order system
  (its solution from a clipped command stays inside the limits). When a wrench is infeasible
  the mixer keeps, in order of priority, the roll/pitch torque, then the yaw torque, then the
  collective thrust: the thrust is first moved into the interval the torques allow; if no
  thrust makes the torques feasible, the yaw torque is scaled down, and only if roll/pitch alone
  still do not fit are they scaled down (with zero yaw). Any change flags ``saturated``.
- ``"ideal"``: the commanded wrench acts exactly (no mixer, no limits, no lag); for controller
  analysis (Lyapunov tests) where actuator effects must be absent.

External force (inertial, N) and torque (body, N m) act per vehicle: the arrays
``plant.external_force`` / ``plant.external_torque``, plus an optional ``plant.disturbance``
callable ``(time (N,), plant) -> (force (N,3), torque (N,3))`` added on top, evaluated once per
control period (zero-order hold at the control rate).
"""

from __future__ import annotations

import math
import numba as nb
import numpy as np

from quad_env.aero import _aero_wrench, _rhs_aero, _rotor_sums, _sums_between  # noqa: F401
from quad_env.mixer import mix_wrench
from quad_env.params import QuadrotorParams, ground_effect_min_height
from quad_env.rigid_body import _rhs
from quad_env.so3 import orthonormalize_into

__all__ = [  # and, from quad_env.plant: Plant, StepOutput
    "advance_vehicle",
    "pack_params",
    "STATE_DIM",
    "PARAM_DIM",
    "MODE_WRENCH",
    "MODE_ROTOR_SPEEDS",
    "MODE_IDEAL_WRENCH",
]

_JIT = dict(cache=True, nogil=True, error_model="numpy")

# the packed records (quad_env.records): plant state and airframe parameters
from quad_env.records import (  # noqa: E402
    P_A, P_AERO, P_AINV, P_CD, P_DRAG, P_G, P_GE, P_GE_R4SQ, P_GE_ZMIN, P_J, P_JINV, P_KD, P_KF,
    P_KFLAP, P_KH, P_KTAU, P_KZ, P_MASS, P_NMAX, P_NMIN, P_RPOS, P_TAU, PARAM_DIM,
    S_ROT, S_ROTOR, S_VEL, STATE_DIM,
)

MODE_WRENCH = 0
MODE_ROTOR_SPEEDS = 1
MODE_IDEAL_WRENCH = 2



def pack_params(p: QuadrotorParams, out: np.ndarray | None = None) -> np.ndarray:
    """Pack one airframe into the ``PARAM_DIM`` float64 layout the kernels read."""
    if out is None:
        out = np.empty(PARAM_DIM)
    out[P_MASS] = p.mass
    out[P_J : P_J + 9] = p.inertia.ravel()
    out[P_JINV : P_JINV + 9] = np.linalg.inv(p.inertia).ravel()
    out[P_KF] = p.k_f
    out[P_KTAU] = p.k_tau
    out[P_NMIN] = p.rotor_speed_min
    out[P_NMAX] = p.rotor_speed_max
    out[P_TAU] = p.motor_time_constant
    out[P_DRAG : P_DRAG + 3] = p.drag_coefficients
    out[P_A : P_A + 16] = p.allocation_matrix.ravel()
    out[P_AINV : P_AINV + 16] = p.allocation_inverse.ravel()
    out[P_G] = p.gravity
    # the aerodynamic path also carries the wind's part of the linear drag
    out[P_AERO] = 1.0 if (p.has_aero or np.any(p.drag_coefficients != 0.0)) else 0.0
    out[P_CD:P_CD + 3] = (p.c_Dx, p.c_Dy, p.c_Dz)
    out[P_KD] = p.k_d
    out[P_KZ] = p.k_z
    out[P_KH] = p.k_h
    out[P_KFLAP] = p.k_flap
    out[P_GE] = 1.0 if p.ground_effect else 0.0
    out[P_GE_ZMIN] = ground_effect_min_height(p.rotor_radius, p.ground_effect_max_ratio)
    out[P_GE_R4SQ] = (p.rotor_radius / 4.0) ** 2
    out[P_RPOS:P_RPOS + 12] = p.rotor_positions.ravel()
    return out


# --------------------------------------------------------------------------------------------
# One vehicle over one control period (mixer: quad_env.mixer, right-hand side:
# quad_env.rigid_body, aerodynamics: quad_env.aero; the batched plant: quad_env.plant)
# --------------------------------------------------------------------------------------------
@nb.njit(**_JIT)
def applied_wrench_into(y, prm, ideal, wrench_cmd, out):
    """The wrench ``[f, tau]`` the rotor speeds of state ``y`` produce (``wrench_cmd`` when
    ``ideal``), into ``out`` (4,)."""
    if ideal:
        for k in range(4):
            out[k] = wrench_cmd[k]
        return
    for k in range(4):
        out[k] = 0.0
    for i in range(4):
        n = y[S_ROTOR + i]
        fi = prm[P_KF] * n * n
        for k in range(4):
            out[k] += prm[P_A + 4 * k + i] * fi


@nb.njit(inline="always", **_JIT)
def _stage_rhs(aero, y, prm, ncmd, const_wrench, wrench, fe, te, wind, S, dy):
    if aero:
        _rhs_aero(y, prm, ncmd, const_wrench, wrench, fe, te, wind, S, dy)
    else:
        _rhs(y, prm, ncmd, const_wrench, wrench, fe, te, dy)


@nb.njit(inline="always", **_JIT)
def _lag_stage(yt, x, ncmd_out, decay):
    """The rotor speeds of a stage: the exact motor-lag solution ``n_cmd + (n0 - n_cmd) d``."""
    for i in range(4):
        yt[S_ROTOR + i] = ncmd_out[i] + (x[S_ROTOR + i] - ncmd_out[i]) * decay


@nb.njit(inline="always", **_JIT)
def _substeps(x, prm, ncmd_out, const_wrench, wrench, fe, te, wind, h, substeps, lagged,
              decay_half, decay_full, aero, scratch):
    """``substeps`` RK4 steps of ``h``; the rotor speeds follow the exact motor-lag solution,
    ``R`` is pulled back onto SO(3) after each.

    With aerodynamics (``aero``) each stage's external wrench includes the aerodynamic wrench of
    the stage state. The stages' rotor speeds are ``n_cmd + c (n0 - n_cmd)`` (``n0`` those at
    the start of the period, ``c`` the motor lag's decay since then; 1 without lag), and the
    rotor sums of the aerodynamic wrench are linear in them: they are computed once per period
    for ``n_cmd`` and ``n0`` and interpolated with the stage's ``c`` (the same numbers up to
    round-off)."""
    k1 = scratch[0]
    k2 = scratch[1]
    k3 = scratch[2]
    k4 = scratch[3]
    yt = scratch[4]
    R = x[S_ROT : S_ROT + 9].reshape((3, 3))
    n = S_ROTOR
    S0 = _NO_SUMS
    Sc = _NO_SUMS
    if aero:
        S0 = _rotor_sums(prm, x[n], x[n + 1], x[n + 2], x[n + 3])
        Sc = S0
        if lagged:
            Sc = _rotor_sums(prm, ncmd_out[0], ncmd_out[1], ncmd_out[2], ncmd_out[3])
    c = 1.0  # decay of the rotor speeds' distance to the command since the period's start
    for _ in range(substeps):
        # The four stages in a loop: the right-hand side is inlined once per variant, not
        # four times (numba's inlining and typing of the copies took most of a minute of
        # compile time; the numbers are the same, operation for operation).
        for stage in range(4):
            k = scratch[stage]
            if stage == 0:
                y = x
                c_stage = c
            else:
                a = 1.0 if stage == 3 else 0.5
                k_prev = scratch[stage - 1]
                for j in range(STATE_DIM):
                    yt[j] = x[j] + a * h * k_prev[j]
                decay = decay_full if stage == 3 else decay_half
                if lagged:
                    _lag_stage(yt, x, ncmd_out, decay)
                y = yt
                c_stage = c * decay
            S = _sums_between(Sc, S0, c_stage) if aero else _NO_SUMS
            _stage_rhs(aero, y, prm, ncmd_out, const_wrench, wrench, fe, te, wind, S, k)
        c *= decay_full
        for j in range(S_ROTOR):
            x[j] += (h / 6.0) * (k1[j] + 2.0 * k2[j] + 2.0 * k3[j] + k4[j])
        if lagged:
            _lag_stage(x, x, ncmd_out, decay_full)
        orthonormalize_into(R)


_NO_SUMS = (0.0, 0.0, 0.0, 0.0, 0.0, 0.0, 0.0, 0.0, 0.0, 0.0)  # no aerodynamics: no rotor sums


@nb.njit(inline="always", **_JIT)
def specific_force_into(x, prm, ncmd, const_wrench, wrench, fe, te, wind, aero, dy, sf_out):
    """The specific force of state ``x`` in body axes, what an ideal accelerometer reads:
    ``R^T (v_dot - g e3) = -(f/m) e3 + R^T (f_ext + f_drag + f_aero) / m``, into ``sf_out``
    (3,); ``dy`` is (STATE_DIM,) scratch. The wrench comes from the rotor speeds in ``x``
    unless ``const_wrench`` (then ``wrench``)."""
    if aero:
        n = S_ROTOR
        _rhs_aero(x, prm, ncmd, const_wrench, wrench, fe, te, wind,
                  _rotor_sums(prm, x[n], x[n + 1], x[n + 2], x[n + 3]), dy)
    else:
        _rhs(x, prm, ncmd, const_wrench, wrench, fe, te, dy)
    a0 = dy[S_VEL]
    a1 = dy[S_VEL + 1]
    a2 = dy[S_VEL + 2] - prm[P_G]
    r = S_ROT
    for i in range(3):
        sf_out[i] = x[r + i] * a0 + x[r + 3 + i] * a1 + x[r + 6 + i] * a2


@nb.njit(**_JIT)
def advance_vehicle(x, prm, cmd, mode, fe, te, wind, dt, substeps, scratch, wrench_out, sf_out,
                    ncmd_out, aero_out):
    """Advance one vehicle's packed state ``x`` (in place) by ``dt`` in ``substeps`` RK4 steps.

    Args:
        x: (STATE_DIM,) packed state, updated in place.
        prm: (PARAM_DIM,) packed parameters.
        cmd: (4,) command: wrench ``[f, tau_x, tau_y, tau_z]`` (modes 0, 2) or rotor speed
            commands in rad/s (mode 1).
        mode: MODE_WRENCH, MODE_ROTOR_SPEEDS or MODE_IDEAL_WRENCH.
        fe, te: (3,) external force (inertial, N) and torque (body, N m), held over ``dt``.
        wind: (3,) wind velocity (inertial NED, m/s), held over ``dt``; acts through the
            aerodynamic terms only.
        scratch: (6, STATE_DIM) work space.
        wrench_out: (4,) wrench produced at the end of the period.
        sf_out: (3,) specific force in body axes at the end of the period (m/s^2), what an
            ideal accelerometer reads: ``R^T (v_dot - g e3)``.
        ncmd_out: (4,) rotor speed commands after mixing and clipping (zeros in ideal mode).
        aero_out: (6,) aerodynamic force (N) and moment (N m), body axes, at the end of the
            period (not written without aerodynamics).

    Returns:
        True when the command was saturated (changed to fit the rotor limits).
    """
    ideal = mode == MODE_IDEAL_WRENCH
    saturated = False
    if mode == MODE_WRENCH:
        saturated = mix_wrench(prm, cmd[0], cmd[1], cmd[2], cmd[3], ncmd_out, scratch[5])
    elif mode == MODE_ROTOR_SPEEDS:
        lo = prm[P_NMIN]
        hi = prm[P_NMAX]
        for i in range(4):
            c = cmd[i]
            if c < lo:
                c = lo
                saturated = True
            elif c > hi:
                c = hi
                saturated = True
            ncmd_out[i] = c
    else:
        for i in range(4):
            ncmd_out[i] = 0.0
    # With static motors (or ideal actuators) the wrench is constant over the period: compute
    # it once and let the RHS skip the rotor model.
    const_wrench = ideal or prm[P_TAU] <= 0.0
    wrench = cmd
    if not ideal and prm[P_TAU] <= 0.0:
        for i in range(4):
            x[S_ROTOR + i] = ncmd_out[i]
        wrench = scratch[5, 8:12]
        applied_wrench_into(x, prm, False, cmd, wrench)
    k1 = scratch[0]
    h = dt / substeps
    # The motor lag is linear with a constant command, so the rotor speeds are known exactly
    # over a substep, n(s) = n_cmd + (n0 - n_cmd) exp(-s / tau): the stages use those values
    # (stable and exact for any tau > 0, however short next to the physics step).
    lagged = not const_wrench
    decay_half = 1.0
    decay_full = 1.0
    if lagged:
        decay_half = math.exp(-0.5 * h / prm[P_TAU])
        decay_full = decay_half * decay_half
    aero = prm[P_AERO] != 0.0
    if aero:
        # (a constant flag per call: the two inlined copies are compiled without the other's
        # branches)
        _substeps(x, prm, ncmd_out, const_wrench, wrench, fe, te, wind, h, substeps, lagged,
                  decay_half, decay_full, True, scratch)
    else:
        _substeps(x, prm, ncmd_out, const_wrench, wrench, fe, te, wind, h, substeps, lagged,
                  decay_half, decay_full, False, scratch)
    applied_wrench_into(x, prm, ideal, cmd, wrench_out)
    if aero:  # (left untouched without aerodynamics: the caller keeps it zero)
        A0, A1, A2, B0, B1, B2 = _aero_wrench(x, prm, wind)
        aero_out[0] = A0
        aero_out[1] = A1
        aero_out[2] = A2
        aero_out[3] = B0
        aero_out[4] = B1
        aero_out[5] = B2
    specific_force_into(x, prm, ncmd_out, const_wrench, wrench, fe, te, wind, aero, k1, sf_out)
    return saturated


def __getattr__(name):  # the batched plant lives in quad_env.plant (it imports this module)
    if name in ("Plant", "StepOutput", "PARALLEL_MIN_VEHICLES"):
        from quad_env import plant

        return getattr(plant, name)
    raise AttributeError(f"module 'quad_env.dynamics' has no attribute {name!r}")
