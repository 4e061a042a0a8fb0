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
"""

from __future__ import annotations

import argparse
import math

import numpy as np

__all__ = ["min_ise", "main"]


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
    a = p.parse_args(argv)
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
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
