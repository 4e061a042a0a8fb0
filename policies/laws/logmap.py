"""[22] the log-map geometric tracking controller (nominal mass and inertia)::

    tau = J (wd_db - w x w_db) + w x J w + J_l(r)^-T K_r r + K_w w_err

``torque`` is also the paper's torque law (``policies.laws.adaptive`` adds the inertia law).
"""

from __future__ import annotations

import numba as nb

from quad_env.so3 import jacobian_into

from policies.laws.base import Law, rate_terms
from policies.linalg import JIT, mtvm, mv
from policies.records import GAIN_KR, V_RERR, allocate_matrices, allocate_vectors

CODE = 3

_KR_R, _FEEDBACK, _KW_WERR = allocate_vectors("logmap", "K_r_r", "J_l_inv_T_K_r_r", "K_w_w_err")
(_JL_INV,) = allocate_matrices("logmap", "J_l_inv")


@nb.njit(inline="always", **JIT)
def torque(g, V, M):
    """``V[V_TAU]`` = feed-forward + gyroscopic + ``J_l(r)^-T K_r r + K_w w_err`` (eq. 32)."""
    r = V[V_RERR]
    Jli = M[_JL_INV]
    jacobian_into(r[0], r[1], r[2], True, Jli)
    kr_r = V[_KR_R]
    mv(g, GAIN_KR, r, kr_r)
    fb = V[_FEEDBACK]
    mtvm(Jli, kr_r, fb)
    kw_werr, ff, wxJw, tau = rate_terms(g, V, _KW_WERR)
    for i in range(3):
        tau[i] = ff[i] + wxJw[i] + fb[i] + kw_werr[i]


@nb.njit(inline="always", **JIT)
def attitude(g, dt, att_mode, V, M):
    torque(g, V, M)


LAW = Law(name="logmap", code=CODE, reference="[22]",
          title="[22] log-map geometric, nominal model", policy_class="LogMapGeometricPolicy")
