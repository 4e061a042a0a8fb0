"""What every attitude law shares: its registry entry (``Law``) and the attitude errors.

An attitude law is a module of ``policies.laws`` with

* ``CODE``: its law code (an int, unique; the packed gains carry it, the kernel dispatches on it),
* ``attitude(g, dt, att_mode, V, M)``: an njit function that writes the torque ``V[V_TAU]`` from
  the errors ``attitude_errors`` left in the workspace (and may update ``J_hat``, ``M[M_JHAT]``,
  counting its projection steps into ``V[V_STATS_J]``),
* ``LAW``: its ``Law`` entry (name, references, how its gains are packed),

and two lines in ``policies/laws/__init__.py`` (``LAWS`` and the dispatch ``attitude_law``).
``docs/design_laws.md`` walks through adding one.
"""

from __future__ import annotations

from dataclasses import dataclass

import numba as nb

from policies.linalg import JIT, cross, mv, mvm, relative_log
from policies.records import (GAIN_KW, M_JHAT, M_R, M_RD, M_RE, V_FF, V_JW, V_RERR, V_TAU, V_W,
                              V_WD, V_WDB, V_WDD, V_WDDB, V_WERR, V_WXJW, V_WXWDB,
                              allocate_vectors)

__all__ = ["Law", "attitude_errors", "rate_terms"]


@dataclass(frozen=True)
class Law:
    """One control law's registry entry (``policies.laws.LAWS``).

    Attributes:
        name: registry name (``policies.make(name)``, ``--controller`` choices).
        code: the law code of the packed gains (the module's ``CODE``).
        reference: short citation for tables (``"[16]"``; ``"ours"`` for the paper's law).
        title: one line for tables and logs.
        adapts_mass: ``gamma_m`` is packed and the mass law runs (else ``gamma_m = 0``).
        adapts_inertia: ``gamma_J`` is packed (the law's inertia law runs; else ``0``).
        projected_thrust: [16]'s position loop: thrust ``-m_nom a_c . R e3`` on the nominal
            model, instead of the backstepping ``m_hat |a_c|``.
        attitude_gain_scale: the packed attitude gain is this multiple of ``K_r`` (the matching
            of ``policies.gains``: 2 for [17]'s half-angle error).
        policy_class: name of its ``GeometricPolicy`` subclass in ``policies.geometric`` (empty:
            one is made from the entry).
    """

    name: str
    code: int
    reference: str
    title: str
    adapts_mass: bool = False
    adapts_inertia: bool = False
    projected_thrust: bool = False
    attitude_gain_scale: float = 1.0
    policy_class: str = ""


(_WDDB_MINUS_WXWDB,) = allocate_vectors("attitude_errors", "w_d_dot_b_minus_w_x_w_db")


@nb.njit(inline="always", **JIT)
def attitude_errors(V, M):
    """From ``R``, ``w``, ``R_d``, ``w_d``, ``w_d_dot`` and ``J_hat`` in the workspace::

        R_e = R^T R_d,  r = log(R_e),  w_db = R_e w_d,  wd_db = R_e w_d_dot,  w_err = w_db - w
        feed_forward = J_hat (wd_db - w x w_db),  gyroscopic = w x J_hat w
    """
    R = M[M_R]
    Rd = M[M_RD]
    Re = M[M_RE]
    r = V[V_RERR]
    relative_log(R, Rd, Re, r)
    wdb = V[V_WDB]
    wddb = V[V_WDDB]
    mvm(Re, V[V_WD], wdb)
    mvm(Re, V[V_WDD], wddb)
    w = V[V_W]
    werr = V[V_WERR]
    for i in range(3):
        werr[i] = wdb[i] - w[i]
    wxwdb = V[V_WXWDB]
    cross(w, wdb, wxwdb)
    t3 = V[_WDDB_MINUS_WXWDB]
    for i in range(3):
        t3[i] = wddb[i] - wxwdb[i]
    J_hat = M[M_JHAT]
    mvm(J_hat, t3, V[V_FF])
    Jw = V[V_JW]
    mvm(J_hat, w, Jw)
    cross(w, Jw, V[V_WXJW])


@nb.njit(inline="always", **JIT)
def rate_terms(g, V, scratch):
    """``K_w w_err`` into ``V[scratch]``; returns it with the rows every torque law sums
    (feed-forward, gyroscopic, both from ``attitude_errors``) and the torque row to write."""
    kw_werr = V[scratch]
    mv(g, GAIN_KW, V[V_WERR], kw_werr)
    return kw_werr, V[V_FF], V[V_WXJW], V[V_TAU]
