"""The paper's law: the log-map torque with ``J_hat`` (``policies.laws.logmap.torque``) and the
inertia law on the columns of ``J_hat`` (``policies.adaptation.inertia_columns_law``), with the
backstepping position loop's adaptive mass."""

from __future__ import annotations

import numba as nb

from policies.adaptation import inertia_columns_law, inertia_law_runs
from policies.laws import logmap
from policies.laws.base import Law
from policies.linalg import JIT

CODE = 0


@nb.njit(inline="always", **JIT)
def attitude(g, dt, att_mode, V, M):
    logmap.torque(g, V, M)
    if inertia_law_runs(g, att_mode):
        inertia_columns_law(g, dt, V, M)


LAW = Law(name="adaptive", code=CODE, reference="ours",
          title="ours (the paper's): backstepping + log map, adaptive m and J",
          adapts_mass=True, adapts_inertia=True, policy_class="AdaptiveGeometricPolicy")
