"""The stability suite of issue 4: large-angle attitude convergence, Lyapunov functions
(the only checks of the corrected adaptive-law signs), hover recovery.

Lyapunov checks run the controller at every physics step (ideal actuator: the commanded wrench
acts exactly, no mixer, no saturation, no motor lag) with analytic desired rates, and require
``V[k+1] - V[k] <= 1e-9 V[0]`` at every step and for every vehicle.
"""

from __future__ import annotations

import numpy as np
import pytest

from quad_env.params import QuadrotorParams

from policies import core
from policies.gains import PAPER_INERTIA_JUMP, GeometricGains
from policies.simulate import fly
from tests.policies.helpers import (attitude_errors, attitude_reference, exact_gains, mambo_with,
                                    position_reference, random_rotations, run_attitude_loop,
                                    run_translation_loop, v2, v4, v5, worst_increase)

TOL = 1e-9
J0 = QuadrotorParams.mambo().inertia


# ---- attitude from large angles ----------------------------------------------------------------
@pytest.mark.parametrize("controller", ["adaptive", "lee", "lee-adaptive", "logmap"])
def test_attitude_from_500_random_attitudes(controller):
    """500 attitudes with uniform axes and angles up to 179 deg, zero rates, nominal parameters,
    the real rotors (saturation): the attitude error falls below 1e-3 rad within 3 s.

    Excluded by the theories: exactly 180 deg (an equilibrium of [16]'s trace error, the cut
    locus of the log map, where [17]'s error is undefined); the sample stays below 179 deg."""
    from policies.simulate import LAWS

    g = GeometricGains.mambo()
    G = g.pack(LAWS[controller])
    rng = np.random.default_rng(4)
    R0 = random_rotations(500, np.radians(179.0), rng)
    worst = 0.0
    for part in (slice(0, 250), slice(250, 500)):  # batches below the plant's thread threshold
        out = run_attitude_loop(G, QuadrotorParams.mambo(), R0[part], np.zeros((250, 3)),
                                attitude_reference("regulation"), 3.0, dt=0.005,
                                actuator="rotors", substeps=1)
        r, _ = attitude_errors(out["R"], out["w"], out["Rd"][:, None], out["wd"][:, None])
        ang = np.linalg.norm(r, axis=-1)
        assert np.all(ang[-1] < 1e-3), f"{controller}: final errors up to {ang[-1].max():.3g} rad"
        worst = max(worst, float(out["t"][np.argmax(ang < 1e-3, axis=0)].max()))
    assert worst <= 3.0


# ---- Lyapunov: V4 (exact parameters, no adaptation) -----------------------------------------
@pytest.mark.parametrize("kind", ["regulation", "tracking"])
def test_v4_nonincreasing(kind):
    g = exact_gains(J0)
    rng = np.random.default_rng(5)
    R0 = random_rotations(16, 2.8, rng)
    w0 = rng.normal(size=(16, 3)) * 2.0
    # 0.5 ms: at 1 ms the zero-order hold of the first step (angular accelerations of
    # ~4000 rad/s^2 from 2.8 rad errors, while w_err ~ 0 makes V4_dot ~ 0) adds 8e-6 V(0)
    out = run_attitude_loop(g.pack(core.LAW_LOGMAP), mambo_with(), R0, w0,
                            attitude_reference(kind), 2.0, dt=0.0005)
    r, we = attitude_errors(out["R"], out["w"], out["Rd"][:, None], out["wd"][:, None])
    V = v4(r, we, g.K_r, J0)
    assert worst_increase(V) <= TOL
    assert np.all(V[-1] < 1e-3 * V[0])


# ---- Lyapunov: V2 (translational subsystem, thrust vector applied directly) ----------------
@pytest.mark.parametrize("kind", ["regulation", "tracking"])
def test_v2_nonincreasing(kind):
    g = GeometricGains.mambo()
    rng = np.random.default_rng(6)
    p0 = np.array([0.0, 0.0, -4.0]) + rng.uniform(-2, 2, size=(16, 3))
    v0 = rng.uniform(-2, 2, size=(16, 3))
    out = run_translation_loop(g.pack(core.LAW_LOGMAP), mambo_with(), p0, v0,
                               position_reference(kind), 5.0)
    V = v2(out["p_err"], out["v_err_obs"], g.K_p)
    assert worst_increase(V) <= TOL
    assert np.all(V[-1] < 1e-3 * V[0])


# ---- Lyapunov: V3 (mass adaptation on) ----------------------------------------------------------
@pytest.mark.parametrize("kind", ["regulation", "tracking"])
def test_v3_nonincreasing_with_mass_adaptation(kind):
    """True mass 0.093 kg, estimate from 0.063 kg. dt = 0.5 ms: at 1 ms the O(dt^2) term of the
    Euler-integrated mass law, gamma_m y_m^2 dt^2 / (2 m), reaches ~2e-9 V(0) late in the
    transient (where V3_dot = -p K_p p - v K_v v is nearly zero)."""
    g = GeometricGains.mambo()
    m = 0.093
    rng = np.random.default_rng(7)
    p0 = np.array([0.0, 0.0, -4.0]) + rng.uniform(-2, 2, size=(16, 3))
    v0 = rng.uniform(-2, 2, size=(16, 3))
    out = run_translation_loop(g.pack(core.LAW_ADAPTIVE), mambo_with(mass=m), p0, v0,
                               position_reference(kind), 5.0, dt=0.0005)
    mt = m - out["m_hat"]
    V = v2(out["p_err"], out["v_err_obs"], g.K_p) + mt**2 / (2.0 * g.gamma_m * m)
    assert worst_increase(V) <= TOL
    assert np.all(np.abs(out["m_hat"][-1] - m) < 0.03 * m)


# ---- Lyapunov: V5 (inertia adaptation on, 51x inertia) -------------------------------------
def _v5_run(sign: float):
    # the attitude loop alone runs in attitude-only mode: keep its inertia law on there
    g = GeometricGains.mambo(rate_source="analytic", adapt_inertia_in_attitude_mode=True)
    assert g.c < g.c_bound(PAPER_INERTIA_JUMP)
    G = g.pack(core.LAW_ADAPTIVE)
    G[core.G_GJ] *= sign
    rng = np.random.default_rng(8)
    R0 = random_rotations(8, 2.0, rng)
    w0 = rng.normal(size=(8, 3))
    out = run_attitude_loop(G, mambo_with(inertia=PAPER_INERTIA_JUMP), R0, w0,
                            attitude_reference("tracking"), 3.0)
    r, we = attitude_errors(out["R"], out["w"], out["Rd"][:, None], out["wd"][:, None])
    V = v5(r, we, out["J_hat"], g.K_r, PAPER_INERTIA_JUMP, g.c, g.gamma_J)
    return V, out


def test_v5_nonincreasing_with_inertia_adaptation():
    V, out = _v5_run(+1.0)
    assert worst_increase(V) <= TOL
    assert np.all(out["state"][:, core.ST_ACTIVE_J] > 0)  # the projection took part


def test_v5_detects_a_flipped_inertia_law():
    """Flipping the sign of the inertia law must make the V5 check fail."""
    V, _ = _v5_run(-1.0)
    assert worst_increase(V) > 1e3 * TOL


# ---- hover recovery ----------------------------------------------------------------------------
@pytest.mark.parametrize("controller", ["adaptive", "logmap"])
def test_hover_recovery(controller):
    """100 random offsets up to 2 m and velocities up to 2 m/s (uniform directions): the
    position error is below 5 cm from 5 s on (real rotors)."""
    rng = np.random.default_rng(9)
    n = 100

    def ball(radius):
        d = rng.normal(size=(n, 3))
        d /= np.linalg.norm(d, axis=1, keepdims=True)
        return d * radius * rng.uniform(0, 1, size=(n, 1)) ** (1 / 3)

    p0 = np.array([0.0, 0.0, -4.0]) + ball(2.0)
    res = fly("hover", controller, num_vehicles=n, initial_position=p0,
              initial_velocity=ball(2.0), duration=8.0)
    err = np.linalg.norm(res["position_error"], axis=-1)
    after = res["t"] >= 5.0
    assert not res["diverged"].any()
    assert err[after].max() < 0.05, f"worst error after 5 s: {err[after].max():.3f} m"


def test_flip_freezes_the_inertia_estimate_by_default():
    """The flip's w_d step lies outside Assumption 1: the inertia law is frozen in the
    attitude-only segment, so J_hat leaves the segment as it entered it and the roll torque
    (about the axes the flip does not turn) stays zero."""
    from policies.simulate import fly

    r = fly("flip", "adaptive", duration=16.0)
    seg = (r["t"] >= 15.0) & (r["t"] < 15.5)
    J = r["J_hat"][:, 0]
    first, last = np.flatnonzero(seg)[[0, -1]]
    assert np.array_equal(J[first], J[last])
    assert np.abs(r["torque_cmd"][seg, 0][:, [0, 2]]).max() < 1e-12
