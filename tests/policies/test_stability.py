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

from policies import core, records
from policies.gains import PAPER_INERTIA_JUMP, GeometricGains
from evaluate.rollout import fly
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
    from policies import laws

    g = GeometricGains.mambo()
    G = g.pack(laws.get(controller).code)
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
    g = GeometricGains.mambo(saturation_aware=False)  # the paper's law (Theorem 1)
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
    g = GeometricGains.mambo(saturation_aware=False)  # the paper's law (Theorem 1)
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
    G[records.GAIN_GJ] *= sign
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
    from evaluate.rollout import fly

    r = fly("flip", "adaptive", duration=16.0)
    seg = (r["t"] >= 15.0) & (r["t"] < 15.5)
    J = r["J_hat"][:, 0]
    first, last = np.flatnonzero(seg)[[0, -1]]
    assert np.array_equal(J[first], J[last])
    assert np.abs(r["torque_cmd"][seg, 0][:, [0, 2]]).max() < 1e-12


# ---- saturation-aware stage (issue 12) -----------------------------------------------------------
# What is proven: with the thrust vector the rotors apply, F_app = m_hat a_app, the translational
# error obeys v_err' = -K_v v_err - p_err + delta_a - (m_tilde/m) a_app, delta_a = a_app - a_c.
# The augmented error eps = (p_err, v_err) - xi, with xi' = A xi + B delta_a (Theorem 1's error
# dynamics driven by delta_a), obeys Theorem 1's equations with regressor a_app, so
# V_a = |eps_p|^2/2 + |eps_v|^2/2 + m_tilde^2/(2 gamma_m m) is non-increasing for ANY delta_a
# (bound active or not, attitude lagging or not), m_hat stays in its projection set and does not
# wind up. xi itself is a stable linear filter of a bounded input (bounded). What is only
# measured: that the true error p_err = eps_p + xi_p returns to zero (it needs the saturation to
# end, i.e. a feasible reference), and the whole cascade with the attitude loop and the rotors'
# torque saturation (the figure-8 runs).
def _saturated_translation_loop(G, mass, p0, duration, dt, thrust_cap, ref=None):
    """Translational subsystem with a kinematic attitude: the applied force is
    ``-min(f, thrust_cap) R e3`` with R the attitude the controller saw (one step behind its
    own R_d, as an ideal attitude loop with one period of delay); returns p_err, v_err_obs,
    m_hat, xi per step and the count of steps with the bound active."""
    from quad_env.dynamics import Plant

    n = p0.shape[0]
    plant = Plant(mambo_with(mass=mass), n, ctrl_dt=dt, substeps=1, actuator="ideal")
    plant.reset(position=p0, velocity=np.zeros((n, 3)))
    st = core.initial_state(n, G)
    steps = int(round(duration / dt))
    R = np.broadcast_to(np.eye(3), (n, 3, 3)).copy()
    out = dict(t=np.arange(steps + 1) * dt, p_err=np.empty((steps + 1, n, 3)),
               v_err_obs=np.empty((steps + 1, n, 3)), m_hat=np.empty((steps + 1, n)),
               xi=np.empty((steps + 1, n, 6)))
    inp = np.zeros((n, core.IN_DIM))
    inp[:, core.IN_RATT:core.IN_RATT + 9] = np.eye(3).ravel()
    if ref is None:
        def ref(t):
            return np.array([0.0, 0.0, -4.0]), np.zeros(3), np.zeros(3)
    for k in range(steps + 1):
        pr, vr, ar = ref(k * dt)
        pe = plant.position - pr
        ve = plant.velocity - vr
        out["p_err"][k] = pe
        out["v_err_obs"][k] = ve
        out["m_hat"][k] = st[:, core.ST_MHAT]
        out["xi"][k] = st[:, core.ST_XI:core.ST_XI + 6]
        if k == steps:
            break
        inp[:, core.IN_PERR:core.IN_PERR + 3] = pe
        inp[:, core.IN_VERR:core.IN_VERR + 3] = ve
        inp[:, core.IN_ACC:core.IN_ACC + 3] = ar
        inp[:, core.IN_R:core.IN_R + 9] = R.reshape(n, 9)
        f, tau, st = core.controller_step(inp, st, G, dt)
        plant.external_force[:] = -np.minimum(f, thrust_cap)[:, None] * R[:, :, 2]
        plant.step_wrench(np.zeros(n), np.zeros((n, 3)))
        R = st[:, core.ST_RDPREV:core.ST_RDPREV + 9].reshape(n, 3, 3).copy()
    out["bound_active"] = st[:, core.ST_SAT].copy()
    return out


def _sat_gains(**kw):
    # no rotor model (airframe=None): the applied thrust is the commanded one up to the cap
    return GeometricGains.mambo(airframe=None, thrust_max=0.8, max_tilt=np.radians(25.0), **kw)


def test_augmented_error_lyapunov_nonincreasing_under_saturation():
    """V_a is non-increasing while the thrust-vector bound is active most of the time (6 m
    offsets, 25 deg tilt limit, 0.8 N of thrust for a 0.093 kg vehicle estimated at 0.063 kg)."""
    g = _sat_gains()
    m = 0.093
    dt = 0.0005
    rng = np.random.default_rng(12)
    p0 = np.array([0.0, 0.0, -4.0]) + rng.uniform(-6, 6, size=(8, 3))
    out = _saturated_translation_loop(g.pack(core.LAW_ADAPTIVE, dt), m, p0, 4.0, dt, np.inf)
    K_p = g.K_p
    v_err = out["v_err_obs"] + np.einsum("ij,...j->...i", K_p, out["p_err"])
    ep = out["p_err"] - out["xi"][..., :3]
    ev = v_err - out["xi"][..., 3:]
    mt = m - out["m_hat"]
    V = 0.5 * np.sum(ep**2, -1) + 0.5 * np.sum(ev**2, -1) + mt**2 / (2.0 * g.gamma_m * m)
    assert np.all(out["bound_active"] > 0.3 * out["t"][-1] / dt)  # saturated a third of the time
    assert worst_increase(V) <= TOL
    # the plain Theorem 1 function on the true error is NOT monotone here (so the check above
    # says something about the augmented error)
    V3 = v2(out["p_err"], out["v_err_obs"], K_p) + mt**2 / (2.0 * g.gamma_m * m)
    assert worst_increase(V3) > 1e3 * TOL


def _dash(distance, duration):
    """A smooth 'dash' of ``distance`` m along x in ``duration`` s (s = 3 u^2 - 2 u^3), from
    rest to rest at 4 m altitude: peak acceleration 6 d / T^2."""
    def ref(t):
        u = min(max(t / duration, 0.0), 1.0)
        s = 3 * u**2 - 2 * u**3
        sd = (6 * u - 6 * u**2) / duration if 0.0 < u < 1.0 else 0.0
        sdd = (6 - 12 * u) / duration**2 if 0.0 < u < 1.0 else 0.0
        return (np.array([distance * s, 0.0, -4.0]), np.array([distance * sd, 0.0, 0.0]),
                np.array([distance * sdd, 0.0, 0.0]))
    return ref


def test_no_mass_windup_in_a_saturated_transient():
    """A dash of 10 m in 2 s (peak 15 m/s^2, far beyond the 30 deg tilt limit and the 0.8 N
    thrust cap of the plant, which the stage knows), starting on the reference: the whole error
    is caused by the saturation. m_hat stays within 20 % of the true mass after the first
    second (and in fact throughout), inside its projection set. The paper's law under the
    same cap winds m_hat up beyond 20 % (the test can fail)."""
    m = 0.063
    dt = 0.001
    p0 = np.array([[0.0, 0.0, -4.0]])
    g = _sat_gains()
    out = _saturated_translation_loop(g.pack(core.LAW_ADAPTIVE, dt), m, p0, 8.0, dt, 0.8,
                                      ref=_dash(10.0, 2.0))
    late = out["t"] >= 1.0
    rel = np.abs(out["m_hat"][late] - m) / m
    assert out["bound_active"][0] > 500  # saturated for more than half a second
    assert np.abs(out["p_err"][:, 0]).max() > 1.0  # a real transient
    assert rel.max() < 0.2, f"m_hat off by {rel.max():.0%}"
    mc, mr, me = g.ranges.mass_ball()
    assert np.all(np.abs(out["m_hat"] - mc) <= mr + me + 1e-12)
    paper = g.replace(saturation_aware=False)
    out0 = _saturated_translation_loop(paper.pack(core.LAW_ADAPTIVE, dt), m, p0, 8.0, dt, 0.8,
                                       ref=_dash(10.0, 2.0))
    rel0 = np.abs(out0["m_hat"][late] - m) / m
    assert rel0.max() > 0.2, f"paper law: m_hat off by {rel0.max():.0%} only"


def test_projection_bounds_hold_in_saturated_flight():
    """Figure-8 under the inertia and mass jumps, default (saturation-aware) configuration on
    the real rotors: the bound is active; m_hat never needs the discrete-time clamp and stays in
    its set; every column of J_hat stays in its ball at every step. The inertia law's Euler step
    does land past h = 1 + 1% on a few steps (20 of 4400 here, after the 51x jump; the paper's
    law on helix-mJ does too, 7 times) and is put back by the clamp: counted, not hidden."""
    from quad_env import scenarios

    sc = scenarios.get("figure8-nominal").with_uncertainty("mJ")
    r = fly(sc, "adaptive", duration=22.0)
    g = r["gains"]
    st = r["final_state"][0]
    assert st[core.ST_SAT] > 0
    assert not r["diverged"][0]
    assert r["clamp_mass"][0] == 0 and st[core.ST_HMAX_M] <= 1.0
    mc, mr, me = g.ranges.mass_ball()
    assert np.all(np.abs(r["m_hat"][:, 0] - mc) <= mr + me + 1e-12)
    jc, jr, je = g.ranges.inertia_balls()
    J = r["J_hat"][:, 0]
    for j in range(3):
        d = np.linalg.norm(J[:, :, j] - jc[:, j], axis=-1)
        assert np.all(d <= (jr[j] + je[j]) * (1 + 1e-9))
    assert r["clamp_inertia"][0] < 0.01 * 3 * len(r["t"])  # under 1 % of the column-steps


def test_paper_law_exactly_when_the_stage_is_off():
    """saturation_aware=False: the augmented-error state stays zero and the wrench equals the
    one of a configuration with no limits at all (the paper's law)."""
    g0 = GeometricGains.mambo(saturation_aware=False)
    g1 = GeometricGains.mambo(saturation_aware=False, thrust_max=0.1, max_tilt=0.1, airframe=None)
    rng = np.random.default_rng(3)
    n = 16
    inp = np.zeros((n, core.IN_DIM))
    inp[:, core.IN_PERR:core.IN_PERR + 6] = rng.normal(size=(n, 6)) * 3.0
    inp[:, core.IN_R:core.IN_R + 9] = random_rotations(n, 1.0, rng).reshape(n, 9)
    inp[:, core.IN_RATT:core.IN_RATT + 9] = np.eye(3).ravel()
    G0, G1 = g0.pack(core.LAW_ADAPTIVE), g1.pack(core.LAW_ADAPTIVE)
    f0, t0, s0 = core.controller_step(inp, core.initial_state(n, G0), G0, 0.005)
    f1, t1, s1 = core.controller_step(inp, core.initial_state(n, G1), G1, 0.005)
    assert np.array_equal(f0, f1) and np.array_equal(t0, t1)
    assert np.all(s0[:, core.ST_XI:core.ST_XI + 6] == 0) and np.all(s0[:, core.ST_SAT] == 0)


def _velocity_step(v_step, t_step):
    """At rest at 4 m altitude, then (from ``t_step`` on) a reference moving along x at
    ``v_step`` m/s: the position is continuous, the velocity jumps (the figure-8's start)."""
    def ref(t):
        s = max(t - t_step, 0.0)
        return (np.array([v_step * s, 0.0, -4.0]),
                np.array([v_step if t >= t_step else 0.0, 0.0, 0.0]), np.zeros(3))
    return ref


def _augmented_lyapunov(g, out, m):
    v_err = out["v_err_obs"] + np.einsum("ij,...j->...i", g.K_p, out["p_err"])
    ep = out["p_err"] - out["xi"][..., :3]
    ev = v_err - out["xi"][..., 3:]
    return 0.5 * np.sum(ep**2, -1) + 0.5 * np.sum(ev**2, -1) + (m - out["m_hat"])**2 / (
        2.0 * g.gamma_m * m)


def test_reference_jump_absorption_keeps_the_augmented_lyapunov_function_nonincreasing():
    """A 5 m/s reference velocity step (no thrust can follow it in one period): with the
    absorption the jump goes into xi_v, eps stays continuous and V_a stays non-increasing
    through the step and the saturated catch-up (Theorem 1's argument with the jump treated as
    an input the vehicle could not apply); without it V_a jumps up by |5 m/s|^2 / 2 at the
    step (the windup's source: that jump is what the mass law then learns from). The vehicle
    (0.08 kg, estimated at 0.063 kg) starts 3.7 m off the reference, as in the test above."""
    m = 0.08
    dt = 0.0005
    p0 = np.array([[-3.0, 2.0, -5.0]])
    g = _sat_gains()
    out = _saturated_translation_loop(g.pack(core.LAW_ADAPTIVE, dt), m, p0, 4.0, dt, 0.8,
                                      ref=_velocity_step(5.0, 0.5))
    # the sample at the step itself pairs the jumped error with the xi of the call before (the
    # call at that sample absorbs the jump): V_a is compared across it
    k = int(np.flatnonzero(out["t"] >= 0.5 - 1e-12)[0])
    V = np.delete(_augmented_lyapunov(g, out, m), k, axis=0)
    assert out["bound_active"][0] > 200  # the catch-up saturates
    assert worst_increase(V) <= TOL
    off = g.replace(absorb_reference_jumps=False)
    out0 = _saturated_translation_loop(off.pack(core.LAW_ADAPTIVE, dt), m, p0, 4.0, dt, 0.8,
                                       ref=_velocity_step(5.0, 0.5))
    V0 = np.delete(_augmented_lyapunov(off, out0, m), k, axis=0)
    assert np.max(np.diff(V0[:, 0])) > 0.5 * 0.5 * 5.0**2


def test_no_mass_windup_after_the_figure8_velocity_step():
    """The paper's figure-8 under J (the 51x inertia jump at the 5.6 m/s reference step, no
    mass change): m_hat stays within 20 % of the true mass after the first second of the
    saturated catch-up (11-20 s). The step is absorbed once. Without the absorption m_hat winds
    down to its projection bound (about half the mass): the test can fail."""
    from quad_env import scenarios

    sc = scenarios.get("figure8-nominal").with_uncertainty("J")
    win = None
    dev = {}
    for absorb in (True, False):
        r = fly(sc, "adaptive", duration=20.0,
                gains=GeometricGains.for_airframe(sc.params, absorb_reference_jumps=absorb))
        win = (r["t"] >= 11.0) & (r["t"] < 20.0)
        assert r["final_state"][0][core.ST_SAT] > 0 and not r["diverged"][0]
        dev[absorb] = np.max(np.abs(r["m_hat"][win, 0] / r["true_mass"][win, 0] - 1.0))
        if absorb:
            assert r["final_state"][0][core.ST_JUMPS] == 1
    assert dev[True] < 0.2, f"m_hat off by {dev[True]:.0%}"
    assert dev[False] > 0.4, f"without absorption m_hat off by only {dev[False]:.0%}"
