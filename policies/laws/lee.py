"""[16] Lee, Leok, McClamroch 2010: trace attitude error on the nominal model::

    e_R = vee(R_d^T R - R^T R_d)/2,  e_W = -w_err,
    tau = -k_R e_R - k_W e_W + w x J w + J (wd_db - w x w_db)

with the PD position loop whose thrust is projected on the current body axis (``Law``'s
``projected_thrust``). ``trace_error`` and ``torque`` also serve [17] (``lee_adaptive``).
"""

from __future__ import annotations

import numba as nb

from policies.laws.base import Law, rate_terms
from policies.linalg import JIT, mv
from policies.records import GAIN_KR, M_RE, allocate_vectors

CODE = 1

_ER, _KR_ER, _KW_WERR = allocate_vectors("lee", "e_R", "k_R_e_R", "k_W_w_err")


@nb.njit(inline="always", **JIT)
def trace_error(Re, eR):
    """``e_R = vee(A - A^T)/2`` with ``A = R_d^T R = R_e^T``."""
    eR[0] = 0.5 * (Re[1, 2] - Re[2, 1])
    eR[1] = 0.5 * (Re[2, 0] - Re[0, 2])
    eR[2] = 0.5 * (Re[0, 1] - Re[1, 0])


@nb.njit(inline="always", **JIT)
def torque(g, eR, V):
    """``V[V_TAU] = -k_R e_R - k_W e_W`` + feed-forward + gyroscopic, ``e_W = -w_err``."""
    kr_er = V[_KR_ER]
    mv(g, GAIN_KR, eR, kr_er)
    kw_werr, ff, wxJw, tau = rate_terms(g, V, _KW_WERR)
    for i in range(3):
        tau[i] = -kr_er[i] + kw_werr[i] + ff[i] + wxJw[i]


@nb.njit(inline="always", **JIT)
def attitude(g, dt, att_mode, V, M):
    eR = V[_ER]
    trace_error(M[M_RE], eR)
    torque(g, eR, V)


LAW = Law(name="lee", code=CODE, reference="[16]", title="[16] Lee et al. 2010, geometric SE(3)",
          projected_thrust=True, policy_class="LeeGeometricPolicy")
