"""Shared helpers of the controller tests: direct closed loops of a controller core with the
plant (ideal actuator for the Lyapunov checks), and Lyapunov functions."""

from __future__ import annotations

import numpy as np

from quad_env import so3
from quad_env.dynamics import Plant
from quad_env.params import QuadrotorParams

from policies import core
from policies.gains import GeometricGains


def random_rotations(n: int, max_angle: float, rng: np.random.Generator) -> np.ndarray:
    """(n, 3, 3) rotations with uniform axes and angles uniform in [0, max_angle]."""
    axes = rng.normal(size=(n, 3))
    axes /= np.linalg.norm(axes, axis=1, keepdims=True)
    ang = rng.uniform(0.0, max_angle, size=n)
    return so3.exp(axes * ang[:, None])


def attitude_reference(kind: str):
    """A smooth attitude reference ``t -> (R_d, w_d, w_d_dot)`` (desired frame rates).

    ``"regulation"``: identity. ``"tracking"``: ``R_d = exp(phi(t)^)`` with a fixed axis and
    ``phi = 0.8 sin(1.5 t)`` composed with a yaw spin, written as ``R_d = Rz(psi) Ry(th)`` with
    analytic rates."""
    if kind == "regulation":
        def ref(t):
            return np.eye(3), np.zeros(3), np.zeros(3)
        return ref

    def ref(t):
        # R_d = Rz(psi) Ry(th): w_d = Ry^T [0,0,psi_dot] + [0, th_dot, 0]
        psi, psid, psidd = 0.6 * np.sin(0.9 * t), 0.54 * np.cos(0.9 * t), -0.486 * np.sin(0.9 * t)
        th, thd, thdd = 0.8 * np.sin(1.5 * t), 1.2 * np.cos(1.5 * t), -1.8 * np.sin(1.5 * t)
        cz, sz, cy, sy = np.cos(psi), np.sin(psi), np.cos(th), np.sin(th)
        Rz = np.array([[cz, -sz, 0], [sz, cz, 0], [0, 0, 1.0]])
        Ry = np.array([[cy, 0, sy], [0, 1.0, 0], [-sy, 0, cy]])
        Rd = Rz @ Ry
        ez = np.array([0.0, 0.0, 1.0])
        wd = Ry.T @ ez * psid + np.array([0.0, thd, 0.0])
        # d/dt (Ry^T ez) = -hat(th_dot e_y) Ry^T ez
        a = Ry.T @ ez
        da = -np.cross(np.array([0.0, thd, 0.0]), a)
        wdd = a * psidd + da * psid + np.array([0.0, thdd, 0.0])
        return Rd, wd, wdd
    return ref


def attitude_inputs(R, w, Rd, wd, wdd) -> np.ndarray:
    n = R.shape[0]
    inp = np.zeros((n, core.IN_DIM))
    inp[:, core.IN_R:core.IN_R + 9] = R.reshape(n, 9)
    inp[:, core.IN_W:core.IN_W + 3] = w
    inp[:, core.IN_RATT:core.IN_RATT + 9] = np.broadcast_to(Rd, (n, 3, 3)).reshape(n, 9)
    inp[:, core.IN_WATT:core.IN_WATT + 3] = wd
    inp[:, core.IN_WDATT:core.IN_WDATT + 3] = wdd
    inp[:, core.IN_MODE] = 1.0
    return inp


def run_attitude_loop(G, true_params: QuadrotorParams, R0, w0, ref, duration: float,
                      dt: float = 0.001, actuator: str = "ideal", substeps: int = 1):
    """Fly the attitude-only mode (controller every ``dt``) from ``R0`` (N,3,3), ``w0`` (N,3).

    Returns dict with ``t`` (K+1,), ``R`` (K+1,N,3,3), ``w`` (K+1,N,3), ``J_hat`` (K+1,N,3,3)
    (the estimate used at each step), ``Rd``, ``wd`` (K+1,3,3 / 3)."""
    n = R0.shape[0]
    plant = Plant(true_params, n, ctrl_dt=dt, substeps=substeps, actuator=actuator)
    plant.reset(position=np.zeros(3), rotation=R0, body_rates=w0)
    st = core.initial_state(n, G)
    steps = int(round(duration / dt))
    out = dict(t=np.arange(steps + 1) * dt, R=np.empty((steps + 1, n, 3, 3)),
               w=np.empty((steps + 1, n, 3)), J_hat=np.empty((steps + 1, n, 3, 3)),
               Rd=np.empty((steps + 1, 3, 3)), wd=np.empty((steps + 1, 3)))
    for k in range(steps + 1):
        t = k * dt
        Rd, wd, wdd = ref(t)
        out["R"][k] = plant.rotation
        out["w"][k] = plant.body_rates
        out["J_hat"][k] = st[:, core.ST_JHAT:core.ST_JHAT + 9].reshape(n, 3, 3)
        out["Rd"][k] = Rd
        out["wd"][k] = wd
        if k == steps:
            break
        inp = attitude_inputs(plant.rotation, plant.body_rates, Rd, wd, wdd)
        f, tau, st = core.controller_step(inp, st, G, dt)
        plant.step_wrench(f, tau)
    out["state"] = st
    return out


def attitude_errors(R, w, Rd, wd):
    """r_err = log(R^T R_d), w_err = R^T R_d w_d - w for (..., 3, 3) / (..., 3)."""
    Re = np.swapaxes(R, -1, -2) @ Rd
    r = so3.log(Re)
    werr = np.einsum("...ij,...j->...i", Re, np.broadcast_to(wd, w.shape)) - w
    return r, werr


def v4(r, werr, K_r, J):
    return 0.5 * np.einsum("...i,ij,...j->...", r, K_r, r) + 0.5 * np.einsum("...i,ij,...j->...", werr, J, werr)


def v5(r, werr, J_hat, K_r, J, c, gamma_J):
    Jt = J - J_hat
    return (v4(r, werr, K_r, J) + c * np.einsum("...i,ij,...j->...", werr, J, r)
            + 0.5 / gamma_J * np.sum(Jt * Jt, axis=(-2, -1)))


def worst_increase(V: np.ndarray) -> float:
    """max over steps and vehicles of (V[k+1] - V[k]) / V[0] (positive = an increase)."""
    d = np.diff(V, axis=0) / V[0]
    return float(d.max())


def mambo_with(inertia=None, mass=None) -> QuadrotorParams:
    kw = {}
    if inertia is not None:
        kw["inertia"] = inertia
    if mass is not None:
        kw["mass"] = mass
    return QuadrotorParams.mambo(**kw)


def exact_gains(J, m=0.063, **kw) -> GeometricGains:
    """Gains whose nominal model is the true one (``J``, ``m``), analytic rates, and the inertia
    law running in attitude-only mode (the attitude-loop Lyapunov tests fly that mode)."""
    base = GeometricGains.mambo()
    kw.setdefault("adapt_inertia_in_attitude_mode", True)
    return base.replace(nominal_inertia=J, nominal_mass=m, rate_source="analytic", **kw)


def position_reference(kind: str):
    """``t -> (p, v, a, jerk, snap)`` of a hover point or a smooth 3-D curve (m, NED)."""
    if kind == "regulation":
        def ref(t):
            z = np.zeros(3)
            return np.array([0.0, 0.0, -4.0]), z, z, z, z
        return ref
    amp = np.array([1.0, 0.5, 0.3])
    om = np.array([0.8, 0.6, 1.0])
    ph = np.array([0.0, np.pi / 2, 0.0])
    off = np.array([0.0, 0.0, -4.0])

    def ref(t):
        s, c = np.sin(om * t + ph), np.cos(om * t + ph)
        return (off + amp * s, amp * om * c, -amp * om**2 * s, -amp * om**3 * c, amp * om**4 * s)
    return ref


def run_translation_loop(G, true_params: QuadrotorParams, p0, v0, ref, duration: float,
                         dt: float = 0.001):
    """The translational subsystem with the controller's thrust vector ``F = -f R_d e3``
    applied directly (as an external force; no rotor thrust, attitude untouched).

    Returns dict with ``t``, ``p_err`` (K+1,N,3), ``v_err_obs`` (v - p_ref_dot), ``m_hat``
    (K+1,N) (the estimate used at each step), ``state``."""
    n = p0.shape[0]
    plant = Plant(true_params, n, ctrl_dt=dt, substeps=1, actuator="ideal")
    plant.reset(position=p0, velocity=v0)
    st = core.initial_state(n, G)
    steps = int(round(duration / dt))
    out = dict(t=np.arange(steps + 1) * dt, p_err=np.empty((steps + 1, n, 3)),
               v_err_obs=np.empty((steps + 1, n, 3)), m_hat=np.empty((steps + 1, n)))
    inp = np.zeros((n, core.IN_DIM))
    inp[:, core.IN_R:core.IN_R + 9] = np.eye(3).ravel()
    inp[:, core.IN_RATT:core.IN_RATT + 9] = np.eye(3).ravel()
    for k in range(steps + 1):
        p, v, a, j, s = ref(k * dt)
        pe = plant.position - p
        ve = plant.velocity - v
        out["p_err"][k] = pe
        out["v_err_obs"][k] = ve
        out["m_hat"][k] = st[:, core.ST_MHAT]
        if k == steps:
            break
        inp[:, core.IN_PERR:core.IN_PERR + 3] = pe
        inp[:, core.IN_VERR:core.IN_VERR + 3] = ve
        inp[:, core.IN_ACC:core.IN_ACC + 3] = a
        inp[:, core.IN_JERK:core.IN_JERK + 3] = j
        inp[:, core.IN_SNAP:core.IN_SNAP + 3] = s
        f, tau, st = core.controller_step(inp, st, G, dt)
        zd = st[:, core.ST_RDPREV:core.ST_RDPREV + 9].reshape(n, 3, 3)[:, :, 2]
        plant.external_force[:] = -f[:, None] * zd
        plant.step_wrench(np.zeros(n), np.zeros((n, 3)))
    out["state"] = st
    return out


def v2(p_err, v_err_obs, K_p):
    v_err = v_err_obs + np.einsum("ij,...j->...i", K_p, p_err)
    return 0.5 * np.sum(p_err**2, axis=-1) + 0.5 * np.sum(v_err**2, axis=-1)
