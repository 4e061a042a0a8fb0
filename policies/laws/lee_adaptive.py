"""[17] T. Lee's square-root attitude error with adaptive inertia, paired with the paper's
adaptive-mass backstepping position loop (``equations.md`` section 7)::

    e_R = vee(R_d^T R - R^T R_d) / (2 sqrt(1 + tr(R_d^T R)))

the torque of [16] (``policies.laws.lee.torque``) with ``J_hat``, and the inertia law on
``theta = [J11, J22, J33, J12, J13, J23]`` (``policies.adaptation.inertia_theta_law``).
"""

from __future__ import annotations

import math

import numba as nb

from policies.adaptation import inertia_law_runs, inertia_theta_law
from policies.laws import lee
from policies.laws.base import Law
from policies.linalg import JIT
from policies.records import M_RE, allocate_vectors

CODE = 2

(_ER,) = allocate_vectors("lee-adaptive", "e_R")


@nb.njit(inline="always", **JIT)
def attitude(g, dt, att_mode, V, M):
    Re = M[M_RE]
    eR = V[_ER]
    lee.trace_error(Re, eR)
    s = 1.0 + Re[0, 0] + Re[1, 1] + Re[2, 2]
    s = math.sqrt(max(s, 1e-12))
    for i in range(3):
        eR[i] /= s
    lee.torque(g, eR, V)
    if inertia_law_runs(g, att_mode):
        inertia_theta_law(g, dt, eR, V, M)


LAW = Law(name="lee-adaptive", code=CODE, reference="[17]",
          title="[17] Lee 2011, adaptive inertia (+ adaptive-mass backstepping)",
          adapts_mass=True, adapts_inertia=True, attitude_gain_scale=2.0,
          policy_class="LeeAdaptivePolicy")
