"""The catch-up bound: ``python -m evaluate.catchup``.

Nearly all of the figure-8's tracking error (t >= 10 s) is the catch-up after its 5.6 m/s
reference velocity step (docs/FIGURE8_TRANSIENT.md). This computes how small that error can be
for a vehicle held to a tilt limit, as the least integral of the squared horizontal position
error over the catch-up for a point mass that starts at rest on the reference and whose
horizontal acceleration is at most ``a_max = g tan(max_tilt)`` (the tilt limit at altitude
hold; no attitude dynamics, no thrust lag). Any controller that keeps its altitude and its tilt
within ``max_tilt`` has at least this error; one that gives up altitude can do a little better.
The script flies the adaptive controller on the same track for comparison.

The optimum is found with L-BFGS over the piecewise-constant accelerations, written
``a = a_max u / sqrt(1 + |u|^2)`` so that the bound on ``|a|`` holds for every ``u``.

``min_ise_tilt`` adds the attitude dynamics that the point mass leaves out: the horizontal
acceleration is that of the tilt vector ``theta`` (2,), ``a = g tan|theta| theta / |theta|``, and
the tilt's angular acceleration is at most ``alpha_max`` per axis, the largest roll or pitch
acceleration the rotors can give the true inertia (all rotors on one side at full thrust, the
others at their minimum: ``2 l (f_max - f_min) / J``; after the paper's 51x inertia jump about 9
rad/s^2 against 485 before). SLSQP optimizes the piecewise-constant angular accelerations (as
bounds) under the tilt limit (as constraints). What it gives is the best catch-up found for that
model (small-angle tilt kinematics, no motor lag, altitude hold, the collective thrust not taken
from the torque): a local optimum of a non-convex problem on a time grid, not a bound. A
controller that gives up altitude, or a finer grid of decisions, can do better.
"""

from __future__ import annotations

import argparse
import math

import numpy as np

__all__ = ["min_ise", "min_ise_tilt", "roll_pitch_acceleration_limit", "main"]


def _position_map(n: int, dt: float) -> np.ndarray:
    """(n, n): positions after k+1 steps of piecewise-constant accelerations from rest,
    ``x_k = sum_{j<=k} a_j dt^2 (k - j + 1/2)`` (exact)."""
    k = np.arange(n)[:, None]
    j = np.arange(n)[None, :]
    return np.where(j <= k, dt * dt * (k - j + 0.5), 0.0)


def min_ise(reference: np.ndarray, start: np.ndarray, dt: float, a_max: float) -> tuple[float, np.ndarray]:
    """Least ``sum_k |x_k - reference_k|^2 dt`` (m^2 s) of a point mass at rest at ``start``
    (d,) at time 0, with accelerations ``|a_k| <= a_max`` (m/s^2) held over each step ``dt``
    (s); ``reference`` (n, d) the reference positions after each step. Returns the ISE and the
    accelerations (n, d)."""
    from scipy.optimize import minimize

    ref = np.asarray(reference, dtype=np.float64)
    if ref.ndim != 2:
        raise ValueError(f"reference must have shape (n, d), got {ref.shape}")
    if not (a_max > 0 and math.isfinite(a_max)):
        raise ValueError(f"a_max must be a positive number, got {a_max!r}")
    n, d = ref.shape
    K = _position_map(n, dt)
    p0 = np.asarray(start, dtype=np.float64).reshape(1, d)

    def cost(u):
        u = u.reshape(n, d)
        s = np.sqrt(1.0 + (u * u).sum(axis=1))[:, None]
        a = a_max * u / s
        e = p0 + K @ a - ref
        grad_a = 2.0 * dt * (K.T @ e)
        # d(a_max u / s) / du = a_max (I / s - u u^T / s^3)
        grad_u = a_max * (grad_a / s - u * (u * grad_a).sum(axis=1)[:, None] / s**3)
        return float((e * e).sum() * dt), grad_u.ravel()

    res = minimize(cost, np.zeros(n * d), jac=True, method="L-BFGS-B",
                   options={"maxiter": 20000, "maxfun": 40000})
    u = res.x.reshape(n, d)
    return float(res.fun), a_max * u / np.sqrt(1.0 + (u * u).sum(axis=1))[:, None]


def _tan_ratio(r: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """``h(r) = tan(r) / r`` and ``h'(r) / r`` (both smooth at 0: series below 1e-3)."""
    small = r < 1e-3
    rs = np.where(small, 1.0, r)
    h = np.where(small, 1.0 + r * r / 3.0, np.tan(rs) / rs)
    # h'(r) = (r sec^2 r - tan r) / r^2; h'(r) / r -> 2/3 at 0
    dh_r = np.where(small, 2.0 / 3.0, (rs / np.cos(rs) ** 2 - np.tan(rs)) / rs**3)
    return h, dh_r


def min_ise_tilt(reference: np.ndarray, start: np.ndarray, dt: float, tilt_max: float,
                 alpha_max: float, gravity: float = 9.81) -> tuple[float, np.ndarray, bool]:
    """``min_ise`` for a point mass whose horizontal acceleration comes from a tilt vector
    (``a = g tan|theta| theta/|theta|``, ``|theta| <= tilt_max`` rad) that starts level and at
    rest and whose angular acceleration, held over each step ``dt``, is at most ``alpha_max``
    (rad/s^2) per axis. Returns the ISE (m^2 s), the tilt vectors after each step (n, 2) (rad)
    and whether the optimizer (SLSQP: the angular accelerations as bounds, the tilt limit as
    constraints) reported convergence. A local optimum of a non-convex problem."""
    from scipy.optimize import minimize

    ref = np.asarray(reference, dtype=np.float64)
    if ref.ndim != 2 or ref.shape[1] != 2:
        raise ValueError(f"reference must have shape (n, 2), got {ref.shape}")
    for name, v in (("tilt_max", tilt_max), ("alpha_max", alpha_max), ("dt", dt)):
        if not (v > 0 and math.isfinite(v)):
            raise ValueError(f"{name} must be a positive number, got {v!r}")
    if not tilt_max < math.pi / 2:
        raise ValueError(f"tilt_max must be below pi/2 rad, got {tilt_max!r}")
    n = ref.shape[0]
    K = _position_map(n, dt)  # also the tilts after each step from the angular accelerations
    # the tilt at the middle of each step, which sets that step's acceleration (second order in
    # dt; the tilt at the step's end would lead by half a step)
    K_mid = np.tril(K - 0.5 * dt * dt, -1) + np.eye(n) * (dt * dt / 8.0)
    p0 = np.asarray(start, dtype=np.float64).reshape(1, 2)

    def parts(u):
        th = K_mid @ u.reshape(n, 2)
        h, dh_r = _tan_ratio(np.minimum(np.sqrt((th * th).sum(axis=1)), 1.5))
        return th, h, dh_r, p0 + K @ (gravity * h[:, None] * th) - ref

    def cost(u):
        th, h, dh_r, e = parts(u)
        g_a = 2.0 * dt * (K.T @ e)
        # da/dtheta = g (h I + (h'/r) theta theta^T)
        g_th = gravity * (h[:, None] * g_a + dh_r[:, None] * th * (th * g_a).sum(axis=1)[:, None])
        return float((e * e).sum() * dt), (K_mid.T @ g_th).ravel()

    # the tilt limit at the middle and at the end of every step
    K_lim = np.vstack([K_mid, K])

    def tilt_slack(u):  # tilt_max^2 - |theta|^2 >= 0
        th = K_lim @ u.reshape(n, 2)
        return tilt_max * tilt_max - (th * th).sum(axis=1)

    def tilt_slack_jac(u):
        th = K_lim @ u.reshape(n, 2)
        return (-2.0 * th[:, None, :] * K_lim[:, :, None]).reshape(2 * n, 2 * n)

    res = minimize(cost, np.zeros(2 * n), jac=True, method="SLSQP",
                   bounds=[(-alpha_max, alpha_max)] * (2 * n),
                   constraints=[{"type": "ineq", "fun": tilt_slack, "jac": tilt_slack_jac}],
                   options={"maxiter": 3000, "ftol": 1e-12})
    _, _, _, e = parts(res.x)
    return float((e * e).sum() * dt), K @ res.x.reshape(n, 2), bool(res.success)


def roll_pitch_acceleration_limit(params, inertia=None) -> float:
    """The largest roll or pitch angular acceleration (rad/s^2) the rotors of ``params`` (a
    ``QuadrotorParams``) can give the inertia ``inertia`` (3, 3; default the airframe's): each
    axis's rotors on one side at full thrust and the others at their minimum, over that axis's
    diagonal inertia, the larger of the two axes (the collective thrust and the cross-coupling
    are ignored)."""
    J = np.asarray(params.inertia if inertia is None else inertia, dtype=np.float64)
    f_max = params.k_f * params.rotor_speed_max**2
    f_min = params.k_f * params.rotor_speed_min**2
    pos = np.asarray(params.rotor_positions, dtype=np.float64)

    def largest(arm):  # max |sum arm_i f_i| over f_i in [f_min, f_max]
        up = np.where(arm > 0, arm * f_max, arm * f_min).sum()
        down = np.where(arm < 0, arm * f_max, arm * f_min).sum()
        return max(abs(up), abs(down))

    # roll torque from the rotors' y arms, pitch torque from their x arms
    return float(max(largest(pos[:, 1]) / J[0, 0], largest(pos[:, 0]) / J[1, 1]))


def _fly(scenario: str, t0: float, t1: float):
    """The adaptive controller on ``scenario`` (``evaluate.rollout.fly``, the env's closed
    loop): times from ``t0`` to ``t1``, reference and vehicle positions, its tilt limit, the
    control period."""
    from evaluate.rollout import fly

    run = fly(scenario, "adaptive", duration=t1)
    keep = run["t"] >= t0 - 1e-9
    return (run["t"][keep], run["ref_position"][keep, 0], run["position"][keep, 0],
            float(run["gains"].max_tilt), float(run["ctrl_dt"]))


def main(argv: list[str] | None = None) -> int:
    p = argparse.ArgumentParser(prog="python -m evaluate.catchup", description=__doc__.split("\n\n")[0])
    p.add_argument("--scenario", default="figure8-nominal", help="figure-8 scenario (default figure8-nominal)")
    p.add_argument("--window", type=float, default=40.0,
                   help="length (s) of the MSE window the ISE is divided by (default 40: t >= 10 s of 50 s)")
    p.add_argument("--horizon", type=float, default=6.0, help="seconds after the step that are optimized (default 6)")
    p.add_argument("--tilt-dt", type=float, default=0.05,
                   help="step (s) of the tilt-dynamics optimization (default 0.05; 0 skips it)")
    a = p.parse_args(argv)
    from quad_env import scenarios

    t0 = 10.0
    t, ref, pos, tilt, dt = _fly(a.scenario, t0, t0 + a.horizon)
    a_max = 9.8 * math.tan(tilt)
    base = float(((pos - ref) ** 2).sum() * dt)
    # sample k is the state at t_k: the point mass starts at the vehicle's t0 state (at rest on
    # the reference) and min_ise's positions are those after each step
    bound, _ = min_ise(ref[1:, :2], pos[0, :2], dt, a_max)
    print(f"{a.scenario}, {a.horizon:g} s after the step at t = {t0:g} s, tilt limit {math.degrees(tilt):.0f} deg "
          f"(a_max {a_max:.2f} m/s^2):")
    print(f"  adaptive controller   ISE {base:.3f} m^2 s   MSE over {a.window:g} s {base / a.window:.4f} m^2")
    print(f"  point-mass bound      ISE {bound:.3f} m^2 s   MSE over {a.window:g} s {bound / a.window:.4f} m^2 "
          f"({100 * (1 - bound / base):.0f} % below the controller)")
    if a.tilt_dt > 0:
        sc = scenarios.get(a.scenario)
        true_params = sc.params_at(t0 + 1e-9)  # just after the step (the J event is at t0)
        params = sc.base_params.replace(k_f=true_params["k_f"])
        alpha = roll_pitch_acceleration_limit(params, true_params["inertia"])
        f_all = 4.0 * params.k_f * params.rotor_speed_max**2
        altitude_hold_tilt = math.acos(min(1.0, true_params["mass"] * params.gravity / f_all))
        step = max(1, int(round(a.tilt_dt / dt)))
        r = ref[step::step, :2]
        print(f"  best catch-up found with tilt dynamics (roll/pitch acceleration <= {alpha:.1f} rad/s^2 "
              f"at the true inertia, steps of {step * dt:g} s; a local optimum, not a bound):")
        for label, limit in (("base's tilt limit", tilt), ("altitude-hold limit", altitude_hold_tilt)):
            ise, _, ok = min_ise_tilt(r, pos[0, :2], step * dt, limit, alpha, params.gravity)
            print(f"    {label} {math.degrees(limit):2.0f} deg  ISE {ise:.3f} m^2 s   MSE {ise / a.window:.4f} m^2 "
                  f"({100 * (ise / base - 1):+.0f} % against the controller){'' if ok else '  (not converged)'}")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
