"""Unit tests of the gains, the projection operator and the compiled controller core."""

from __future__ import annotations

import math

import numpy as np
import pytest

from quad_env import so3
from quad_env.params import QuadrotorParams

import policies
from policies import adaptation, core, geometric, records
from policies.gains import (PAPER_INERTIA_JUMP, GeometricGains, ParameterRanges, c_bound)
from tests.policies.helpers import attitude_inputs

J0 = QuadrotorParams.mambo().inertia


def hover_inputs(n=1, **fields):
    inp = np.zeros((n, core.IN_DIM))
    inp[:, core.IN_R:core.IN_R + 9] = np.eye(3).ravel()
    inp[:, core.IN_RATT:core.IN_RATT + 9] = np.eye(3).ravel()
    for name, value in fields.items():
        off, size = core.IN_FIELDS[name]
        inp[:, off:off + size] = value
    return inp


# ---- gains ----------------------------------------------------------------------------------
def test_declared_ranges_contain_the_paper_values():
    r = ParameterRanges.mambo()
    assert r.mass_min <= 0.063 and r.mass_max >= 0.093
    assert r.contains_inertia(J0) and r.contains_inertia(PAPER_INERTIA_JUMP)
    # every estimate in {h <= 1} stays positive: mass and the diagonal of each J column
    mc, mr, me = r.mass_ball()
    assert mc - mr - me > 0
    jc, jr, je = r.inertia_balls()
    assert np.all(np.diag(jc) - jr - je > 0)


def test_paper_c_bound_values():
    # equations.md section 6: about 7.1 at the nominal inertia, 0.96 after the 51x jump
    g = GeometricGains.mambo(kr=900.0, kw=150.0, c=0.1)
    assert g.c_bound(J0) == pytest.approx(7.1, abs=0.05)
    assert g.c_bound(PAPER_INERTIA_JUMP) == pytest.approx(0.96, abs=0.01)


def test_c_bound_checked_at_construction():
    g = GeometricGains.mambo()
    assert 0 < g.c < g.c_bound()
    with pytest.raises(ValueError, match=r"\bc\b.*bound"):
        GeometricGains.mambo(c=10.0)
    with pytest.raises(ValueError, match="c must be > 0"):
        GeometricGains.mambo(c=0.0)


@pytest.mark.parametrize("field,value,match", [
    ("K_p", -1.0, "K_p"), ("K_w", np.diag([1.0, -1.0, 1.0]), "K_w"),
    ("gamma_m", -0.1, "gamma_m"), ("projection", "ball", "projection"),
    ("rate_source", "magic", "rate_source"), ("nominal_mass", 0.2, "mass range"),
])
def test_bad_gains_raise_naming_the_field(field, value, match):
    with pytest.raises(ValueError, match=match):
        GeometricGains.mambo(**{field: value})


def test_crazyflie_defaults_valid_and_scaled():
    g = GeometricGains.crazyflie()
    cf = QuadrotorParams.crazyflie()
    assert g.nominal_mass == cf.mass
    np.testing.assert_allclose(g.K_r, 1500.0 * cf.inertia)
    assert g.c < g.c_bound()


def test_c_bound_formula():
    Kr, Kw = np.diag([2.0, 3.0, 4.0]), np.diag([1.0, 1.5, 2.0])
    b = c_bound(Kr, Kw, 0.5, 2.0)
    expect = min(math.sqrt(2.0 * 0.5) / 2.0, 4 * 2.0 * 1.0 / (4 * 2.0 * 2.0 * math.pi / 2 + 4.0))
    assert b == pytest.approx(expect)


def test_lee_gains_are_the_expanded_backstepping_gains():
    g = GeometricGains.mambo(saturation_aware=False)
    kx, kv = g.lee_position_gains
    m = g.nominal_mass
    np.testing.assert_allclose(kx, m * (g.K_v @ g.K_p + np.eye(3)))
    np.testing.assert_allclose(kv, m * (g.K_v + g.K_p))
    assert g.pack(core.LAW_LEE_ADAPTIVE)[records.GAIN_KR] == pytest.approx(2 * g.K_r[0, 0])
    assert g.pack(core.LAW_LOGMAP)[records.GAIN_GM] == 0 and g.pack(core.LAW_LOGMAP)[records.GAIN_GJ] == 0


# ---- core -------------------------------------------------------------------------------------
@pytest.mark.parametrize("law", sorted(core.LAW_NAMES))
def test_hover_equilibrium(law):
    g = GeometricGains.mambo(saturation_aware=False)
    G = g.pack(law)
    st = core.initial_state(1, G)
    f, tau, st2 = core.controller_step(hover_inputs(), st, G, 0.005)
    assert f[0] == pytest.approx(g.nominal_mass * 9.8)
    np.testing.assert_allclose(tau, 0.0, atol=1e-15)
    assert st2[0, core.ST_MHAT] == pytest.approx(g.nominal_mass)
    # pure: the input state is untouched
    np.testing.assert_array_equal(st, core.initial_state(1, G))


def test_every_path_hands_the_kernels_read_only_gains():
    # numba types a writable and a read-only array differently: a writable gains vector on one
    # path would compile the whole controller a second time (about 35 s, cold)
    G = GeometricGains.mambo().pack("adaptive")
    assert G.flags.writeable
    core.controller_step(hover_inputs(), core.initial_state(1, G), G, 0.005)
    pol = policies.REGISTRY["adaptive"]()
    obs = np.zeros((1, pol.obs_dim), dtype=np.float32)
    for name in ("rotation", "att_ref_rotation"):
        obs[0, pol.obs_layout[name]] = np.eye(3).ravel()
    pol.predict(obs)
    # the entry kernels, which Python calls (loaded from the cache or compiled, their
    # dispatchers list the signatures; the callees inside them are linked in)
    for kernel, gains_arg in ((core._control_serial, 2), (geometric._predict_serial, 4)):
        gains_types = {sig[gains_arg] for sig in kernel.signatures}
        assert gains_types and all(not t.mutable for t in gains_types), gains_types
    assert G.flags.writeable  # the caller's array is left as it was


def test_position_error_tilts_the_right_way():
    # north of the reference -> accelerate south -> thrust (-z body) tilted south -> +pitch
    g = GeometricGains.mambo(saturation_aware=False)
    G = g.pack(core.LAW_LOGMAP)
    st = core.initial_state(1, G)
    _, tau, st = core.controller_step(hover_inputs(position_error=[0.1, 0, 0]), st, G, 0.005)
    assert tau[0, 1] > 0 and abs(tau[0, 0]) < 1e-12
    _, tau, st = core.controller_step(hover_inputs(position_error=[0, 0.1, 0]),
                                      core.initial_state(1, G), G, 0.005)
    assert tau[0, 0] < 0  # east of the reference -> roll to push west


def test_desired_attitude_formula():
    """Section 5: R_d = [x, y, z] with z = -F/|F| and the yaw reference."""
    g = GeometricGains.mambo(saturation_aware=False)
    G = g.pack(core.LAW_LOGMAP)
    rng = np.random.default_rng(0)
    for _ in range(20):
        acc = rng.normal(size=3) * 2
        psi = rng.uniform(-3, 3)
        inp = hover_inputs(ref_acceleration=acc, ref_yaw=[psi, 0, 0])
        _, _, st = core.controller_step(inp, core.initial_state(1, G), G, 0.005)
        Rd = st[0, core.ST_RDPREV:core.ST_RDPREV + 9].reshape(3, 3)
        a = acc - np.array([0, 0, 9.8])
        z = -a / np.linalg.norm(a)
        yc = np.array([-np.sin(psi), np.cos(psi), 0])
        x = np.cross(yc, z)
        x /= np.linalg.norm(x)
        np.testing.assert_allclose(Rd, np.column_stack([x, np.cross(z, x), z]), atol=1e-12)


def test_desired_attitude_sign_flip_near_singularity():
    """Thrust axis near y_c: x_B_des is taken on the current attitude's side."""
    g = GeometricGains.mambo(saturation_aware=False)
    G = g.pack(core.LAW_LOGMAP)
    # demand a horizontal thrust along +y (z_B_des close to -y_c) with the body x axis along -x
    acc = np.array([0.0, 200.0, 0.0])  # a_c ~ (0, 200, -9.8): z ~ (0, -1, 0.05)
    R = so3.exp(np.array([0.0, 0.0, np.pi]))  # yawed by 180 deg: body x = -x
    inp = hover_inputs(ref_acceleration=acc, rotation=R.ravel())
    _, _, st = core.controller_step(inp, core.initial_state(1, G), G, 0.005)
    Rd = st[0, core.ST_RDPREV:core.ST_RDPREV + 9].reshape(3, 3)
    assert Rd[:, 0] @ R[:, 0] > 0
    np.testing.assert_allclose(Rd.T @ Rd, np.eye(3), atol=1e-12)
    assert np.linalg.det(Rd) == pytest.approx(1.0)


def test_analytic_rates_match_the_derivative_of_R_d():
    """Along a reference with zero tracking error, the analytic w_d / w_d_dot are the
    derivatives of the R_d the controller commands (finite differences)."""
    g = GeometricGains.mambo(rate_source="analytic", saturation_aware=False)
    G = g.pack(core.LAW_LOGMAP)

    def ref(t):
        acc = np.array([np.sin(t), 0.5 * np.cos(1.3 * t), 0.3 * np.sin(0.7 * t)])
        jerk = np.array([np.cos(t), -0.65 * np.sin(1.3 * t), 0.21 * np.cos(0.7 * t)])
        snap = np.array([-np.sin(t), -0.845 * np.cos(1.3 * t), -0.147 * np.sin(0.7 * t)])
        yaw = [0.4 * np.sin(0.5 * t), 0.2 * np.cos(0.5 * t), -0.1 * np.sin(0.5 * t)]
        return hover_inputs(ref_acceleration=acc, ref_jerk=jerk, ref_snap=snap, ref_yaw=yaw)

    h = 1e-4
    Rs, W, WD = [], [], []
    for t in (1.0 - h, 1.0, 1.0 + h):
        _, _, st = core.controller_step(ref(t), core.initial_state(1, G), G, 0.005)
        Rs.append(st[0, core.ST_RDPREV:core.ST_RDPREV + 9].reshape(3, 3))
        # w_d, w_d_dot are stored as the filter memories
        W.append(st[0, core.ST_WDF:core.ST_WDF + 3].copy())
        WD.append(st[0, core.ST_WDDF:core.ST_WDDF + 3].copy())
    w_fd = so3.log(Rs[0].T @ Rs[2]) / (2 * h)
    np.testing.assert_allclose(W[1], w_fd, atol=1e-6)
    np.testing.assert_allclose(WD[1], (W[2] - W[0]) / (2 * h), atol=1e-5)


def test_numeric_rates_follow_a_rotating_reference():
    """The filtered numerical differentiation converges to the true w_d of a steady yaw spin."""
    g = GeometricGains.mambo(saturation_aware=False)
    G = g.pack(core.LAW_LOGMAP)
    st = core.initial_state(1, G)
    rate = 0.8
    for k in range(200):
        t = k * 0.005
        _, _, st = core.controller_step(hover_inputs(ref_yaw=[rate * t, rate, 0.0]), st, G, 0.005)
    np.testing.assert_allclose(st[0, core.ST_WDF:core.ST_WDF + 3], [0, 0, rate], atol=1e-6)
    assert np.linalg.norm(st[0, core.ST_WDDF:core.ST_WDDF + 3]) < 1e-3


def test_lee_error_functions_small_angle():
    """[16] e_R ~ -r and [17] e_R ~ -r/2 at small angles, so k_R = K_r and k_R = 2 K_r match."""
    g = GeometricGains.mambo(saturation_aware=False)
    phi = np.array([0.001, -0.002, 0.0015])
    R = so3.exp(-phi)  # R^T R_d = exp(phi) with R_d = I
    taus = {}
    for law in sorted(core.LAW_NAMES):
        G = g.pack(law)
        inp = attitude_inputs(R[None], np.zeros((1, 3)), np.eye(3), np.zeros(3), np.zeros(3))
        _, tau, _ = core.controller_step(inp, core.initial_state(1, G), G, 0.005)
        taus[law] = tau[0]
    for law in (core.LAW_LEE, core.LAW_LEE_ADAPTIVE):
        np.testing.assert_allclose(taus[law], taus[core.LAW_LOGMAP], rtol=2e-3, atol=1e-9)


def test_projection_keeps_estimates_in_their_sets():
    """Drive the mass and inertia laws hard outward: estimates end on the boundary h = 1,
    never beyond, and the Lyapunov property of the projection holds for the true value."""
    g = GeometricGains.mambo(saturation_aware=False)
    G = g.pack(core.LAW_ADAPTIVE)
    th = np.array([0.08])
    center = G
    y = np.array([1e3])
    for _ in range(200):
        h, cl = adaptation.proj_step(th, y, 1, 0.1, center, records.GAIN_MC, 1, G[records.GAIN_MR], G[records.GAIN_MEPS], 0.005)
    rmax = G[records.GAIN_MR] + G[records.GAIN_MEPS]
    assert th[0] == pytest.approx(G[records.GAIN_MC] + rmax, rel=1e-9)
    # inertia column, random directions; the true column of the jump stays closer (Proj prop.)
    rng = np.random.default_rng(3)
    for j in range(3):
        col = J0[:, j].copy()
        true = PAPER_INERTIA_JUMP[:, j]
        for _ in range(2000):
            yv = rng.normal(size=3) * 50
            before = col.copy()
            adaptation.proj_step(col, yv, 3, 1e-2, G, records.GAIN_JC + j, 3, G[records.GAIN_JR + j],
                            G[records.GAIN_JEPS + j], 0.005)
            d = col - G[records.GAIN_JC + j:records.GAIN_JC + j + 9:3]
            assert np.linalg.norm(d) <= (G[records.GAIN_JR + j] + G[records.GAIN_JEPS + j]) * (1 + 1e-12)
            # (theta - theta*)^T (Proj(y) - y) <= 0 up to O(step^2): the estimate never moves
            # away from the true value faster than the unprojected law would
            free = before + 0.005 * 1e-2 * yv
            assert np.linalg.norm(col - true) <= np.linalg.norm(free - true) + 1e-12


# ---- one configuration per airframe (issue 12) -------------------------------------------------
def test_for_airframe_derives_the_configuration_from_the_airframe():
    """Gains scale with the airframe's nominal model; the output-stage limits come from its
    rotors; the declared ranges hold the paper's jumps."""
    for p in (QuadrotorParams.mambo(), QuadrotorParams.crazyflie()):
        g = GeometricGains.for_airframe(p)
        np.testing.assert_allclose(g.K_r, 1500.0 * p.inertia)
        assert g.gamma_m == pytest.approx(0.03 / 0.063 * p.mass)
        assert g.thrust_max == pytest.approx(p.max_thrust)
        assert g.thrust_min == pytest.approx(4 * p.rotor_thrust_min)
        assert g.max_tilt_error == pytest.approx(
            max(p.max_torque[0] / g.K_r[0, 0], p.max_torque[1] / g.K_r[1, 1]))
        assert g.saturation_aware and g.airframe is p
        assert g.ranges.contains_mass(1.48 * p.mass)
        assert g.ranges.contains_inertia(51.0 * p.inertia)
    assert GeometricGains.for_airframe(QuadrotorParams.mambo()).ranges.contains_inertia(
        PAPER_INERTIA_JUMP)


def test_no_scenario_presets_left():
    from policies import gains

    assert not hasattr(GeometricGains, "for_scenario")
    assert not hasattr(gains, "SCENARIO_PRESETS")
