"""The saturation-aware output stage, after the torque is known (``saturation_aware`` gain;
policies/README.md has the equations and the proof; njit).

The thrust the rotors will apply: the commanded ``f`` clipped to the interval that the
commanded roll/pitch torque leaves (the plant's mixer keeps roll/pitch first), on the model
airframe (``model_allocation_inverse``, rotor thrust range). Applied thrust vector per unit
model mass: ``a_app = (f_app / m) (-R e3)``; ``delta_a = a_app - a_c``. The mass law runs on
the augmented error ``v_err - xi_v`` with regressor ``a_app`` (frozen when roll/pitch alone
exceed the rotors), and ``xi`` advances by the exact zero-order-hold discretization
(``xi_transition``, ``xi_input``) of ``xi_p' = xi_v - K_p xi_p``,
``xi_v' = -K_v xi_v - xi_p + delta_a``.
"""

from __future__ import annotations

import math

import numba as nb

from policies.adaptation import mass_law
from policies.allocation import _thrust_interval
from policies.linalg import JIT, mv
from policies.records import (GAIN_AINV, GAIN_GM, GAIN_JUMP_ACC, GAIN_KP, GAIN_KV, GAIN_MASS_LAW,
                              GAIN_MNOM, GAIN_PROJ_THRUST, GAIN_RFMAX, GAIN_RFMIN, GAIN_XDT,
                              GAIN_XGAM, GAIN_XPHI, IN_ACC, IN_VERR, M_R, ST_VPREV, V_AC, V_TAU, V_XI,
                              allocate_vectors)

__all__ = ["saturation_stage", "absorb_reference_jump"]


@nb.njit(inline="always", **JIT)
def absorb_reference_jump(inp, g, dt, st, V):
    """Reference-jump absorption (policies/README.md): the change of the velocity error
    ``v - p_ref_dot`` since the last call (``st[ST_VPREV]``), less the smooth reference's own
    part ``-p_ref_ddot dt``, is the vehicle's ``a dt`` unless the reference jumped; the part of
    it beyond what any thrust can do in ``dt`` (``g[GAIN_JUMP_ACC] dt``) is a jump of the
    reference (a velocity step), not a model error: it is added to ``xi_v``, so that the
    augmented error ``eps_v`` of the mass law stays continuous across it. Returns True when it
    absorbed one."""
    lim = g[GAIN_JUMP_ACC] * dt
    d0 = inp[IN_VERR] - st[ST_VPREV] + inp[IN_ACC] * dt
    d1 = inp[IN_VERR + 1] - st[ST_VPREV + 1] + inp[IN_ACC + 1] * dt
    d2 = inp[IN_VERR + 2] - st[ST_VPREV + 2] + inp[IN_ACC + 2] * dt
    n = math.sqrt(d0 * d0 + d1 * d1 + d2 * d2)
    if not n > lim:
        return False
    s = 1.0 - lim / n
    xi = V[V_XI:V_XI + 2].reshape(6)
    xi[3] += s * d0
    xi[4] += s * d1
    xi[5] += s * d2
    return True

_A_APP, _DELTA_A, _XI_NEXT, _XI_NEXT_2, _KP_XIP, _KV_XIV = allocate_vectors(
    "saturation_stage", "a_app", "delta_a", "xi_next", "xi_next_2", "K_p_xi_p", "K_v_xi_v")


@nb.njit(inline="always", **JIT)
def saturation_stage(inp, g, f, m_hat, dt, V, M):
    """Advance ``xi`` (``V[V_XI]``, 6 floats) and return ``m_hat`` after the augmented mass
    law, for the commanded thrust ``f`` and torque ``V[V_TAU]``."""
    tau = V[V_TAU]
    R = M[M_R]
    fapp = f
    fits = True
    if g[GAIN_RFMAX] < math.inf:
        lo, hi = _thrust_interval(g[GAIN_AINV:GAIN_AINV + 16], tau[0], tau[1], 0.0,
                                  g[GAIN_RFMIN], g[GAIN_RFMAX])
        if lo > hi:
            fits = False  # roll/pitch alone saturate the rotors: no model of f_app
        else:
            fapp = min(max(f, lo), hi)
    mmod = g[GAIN_MNOM] if g[GAIN_PROJ_THRUST] > 0.5 else m_hat
    aapp = V[_A_APP]
    for i in range(3):
        aapp[i] = -(fapp / mmod) * R[i, 2]
    ac = V[V_AC]
    da = V[_DELTA_A]
    for i in range(3):
        da[i] = aapp[i] - ac[i]
    xi = V[V_XI:V_XI + 2].reshape(6)
    if g[GAIN_GM] != 0.0 and g[GAIN_MASS_LAW] > 0.5 and fits:
        # augmented error eps_v = v_err - xi_v and regressor a_app: Theorem 1's Lyapunov
        # argument holds for eps with the applied input (policies/README.md)
        m_hat = mass_law(inp, g, m_hat, xi[3:6], aapp, dt, V)
    # xi_{k+1} = Phi xi_k + Gamma delta_a_k: exact zero-order-hold discretization of
    # xi_p' = xi_v - K_p xi_p, xi_v' = -K_v xi_v - xi_p + delta_a
    xn = V[_XI_NEXT:_XI_NEXT + 2].reshape(6)
    if abs(g[GAIN_XDT] - dt) <= 1e-12 * dt:
        for r6 in range(6):
            acc = 0.0
            for c6 in range(6):
                acc += g[GAIN_XPHI + 6 * r6 + c6] * xi[c6]
            for c3 in range(3):
                acc += g[GAIN_XGAM + 3 * r6 + c3] * da[c3]
            xn[r6] = acc
    else:
        xp = xi[0:3]
        xv = xi[3:6]
        t1 = V[_KP_XIP]
        t2 = V[_KV_XIV]
        mv(g, GAIN_KP, xp, t1)
        mv(g, GAIN_KV, xv, t2)
        for i in range(3):
            xn[i] = xp[i] + dt * (xv[i] - t1[i])
            xn[3 + i] = xv[i] + dt * (-t2[i] - xp[i] + da[i])
    for r6 in range(6):
        xi[r6] = xn[r6]
    return m_hat
