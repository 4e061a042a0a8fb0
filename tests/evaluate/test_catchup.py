"""The catch-up bound (evaluate.catchup): a least-squares catch-up of a point mass with bounded
acceleration, checked against a closed-loop policy it must not lose to and its own constraint."""

from __future__ import annotations

import math

import numpy as np
import pytest

from evaluate.catchup import min_ise

A_MAX = 9.8 * math.tan(math.radians(30.0))  # a 30 deg tilt at altitude hold
DT = 0.01


def _straight_line(v=5.6, horizon=6.0):
    t = DT * np.arange(1, int(round(horizon / DT)) + 1)
    return np.stack([v * t, np.zeros_like(t)], axis=1)


def _saturated_pd_ise(ref, kp=2.0, kv=3.0):
    """ISE of a PD loop on the error, its acceleration clipped to A_MAX in norm (a policy the
    bound must not exceed), with the same zero-order hold as min_ise."""
    x, v, ise = np.zeros(2), np.zeros(2), 0.0
    vel = np.gradient(ref, DT, axis=0)
    for k in range(len(ref)):
        a = kp * (ref[k - 1] if k else np.zeros(2)) - kp * x + kv * ((vel[k - 1] if k else vel[0]) - v)
        n = np.linalg.norm(a)
        a = a if n <= A_MAX else a * (A_MAX / n)
        x = x + v * DT + 0.5 * a * DT * DT
        v = v + a * DT
        ise += float(((x - ref[k]) ** 2).sum()) * DT
    return ise


def test_a_step_to_5_6_m_per_s_on_a_straight_line_costs_the_bang_bang_figure():
    ise, acc = min_ise(_straight_line(), np.zeros(2), DT, A_MAX)
    # time-optimal bang-bang: the gap grows to v^2 / 2a = 2.77 m in 0.99 s and closes ~1.4 s
    # later; its integral of e^2 is about 8.2 m^2 s (docs/FIGURE8_TRANSIENT.md)
    assert 7.9 < ise < 8.4
    assert np.all(np.linalg.norm(acc, axis=1) <= A_MAX * (1 + 1e-12))
    # first accelerate at the limit along the track
    assert acc[0, 0] == pytest.approx(A_MAX, rel=1e-3)


def test_the_bound_is_below_a_feedback_law_with_the_same_acceleration_limit():
    ref = _straight_line()
    ise, _ = min_ise(ref, np.zeros(2), DT, A_MAX)
    pd = _saturated_pd_ise(ref)
    assert ise < pd
    assert pd == pytest.approx(10.8, rel=0.05)  # evaluate.catchup's 1D figure for the doc


@pytest.mark.parametrize("a_max", [0.0, -1.0, math.inf, math.nan])
def test_bad_acceleration_limit_is_refused_by_name(a_max):
    with pytest.raises(ValueError, match="a_max"):
        min_ise(_straight_line(horizon=0.5), np.zeros(2), DT, a_max)


def test_a_reference_that_is_not_a_2d_array_is_refused():
    with pytest.raises(ValueError, match="reference"):
        min_ise(np.zeros(10), np.zeros(1), DT, A_MAX)


# ---- with tilt dynamics (min_ise_tilt) ------------------------------------------------------
TILT = math.radians(30.0)
G = 9.8
TDT = 0.05


def _short_line(horizon=2.0, v=5.6):
    t = TDT * np.arange(1, int(round(horizon / TDT)) + 1)
    return np.stack([v * t, np.zeros_like(t)], axis=1)


def _tilt_policy_ise(ref, alpha, hold_steps, ramp_steps):
    """ISE of a feasible open-loop tilt schedule along x: bang-bang up to a tilt, hold, and
    bang-bang back, with the same discretization as min_ise_tilt (a policy it must not lose to)."""
    from evaluate.catchup import _position_map

    n = len(ref)
    u = np.zeros(n)
    seq = [alpha] * ramp_steps + [-alpha] * ramp_steps + [0.0] * hold_steps \
        + [-alpha] * ramp_steps + [alpha] * ramp_steps
    u[:min(n, len(seq))] = seq[:n]
    K = _position_map(n, TDT)
    # min_ise_tilt's discretization: each step's acceleration from the tilt at its middle
    K_mid = np.tril(TDT * TDT * (np.arange(n)[:, None] - np.arange(n)[None, :]), -1) \
        + np.eye(n) * TDT * TDT / 8.0
    assert max(np.abs(K @ u).max(), np.abs(K_mid @ u).max()) <= TILT + 1e-12  # feasible
    x = K @ (G * np.tan(K_mid @ u))
    return float(((x - ref[:, 0]) ** 2 + ref[:, 1] ** 2).sum() * TDT)


def test_with_a_fast_attitude_the_tilt_model_approaches_the_point_mass_as_the_grid_refines():
    # decisions are held over a step, so the tilt starts late by about one step: the excess
    # over the point mass (same grid) is first order in the step and nothing else
    from evaluate.catchup import min_ise_tilt

    excess = []
    for dt in (0.05, 0.025):
        t = dt * np.arange(1, int(round(1.5 / dt)) + 1)
        ref = np.stack([5.6 * t, np.zeros_like(t)], axis=1)
        pm, _ = min_ise(ref, np.zeros(2), dt, G * math.tan(TILT))
        tilt, th, ok = min_ise_tilt(ref, np.zeros(2), dt, TILT, 1e4, G)
        assert ok
        assert np.sqrt((th * th).sum(axis=1)).max() <= TILT * (1 + 1e-6)
        excess.append(tilt - pm)
    assert excess[0] > 0.0 and 0.3 < excess[1] / excess[0] < 0.6


def test_a_slower_attitude_costs_more_and_the_optimum_beats_feasible_schedules():
    from evaluate.catchup import min_ise_tilt

    ref = _short_line()
    costs = []
    for alpha in (100.0, 9.4):
        ise, th, ok = min_ise_tilt(ref, np.zeros(2), TDT, TILT, alpha, G)
        assert ok
        # the limits hold: tilt, and the angular acceleration (second differences from rest)
        assert np.sqrt((th * th).sum(axis=1)).max() <= TILT * (1 + 1e-6)
        d2 = np.diff(np.vstack([np.zeros((2, 2)), th]), n=2, axis=0)
        assert np.abs(d2).max() <= alpha * TDT**2 * (1 + 1e-6)
        costs.append(ise)
        ramp = int(math.floor(math.sqrt(TILT / alpha) / TDT))  # up to (at most) the limit
        for hold in (0, 5, 10, 20):
            assert ise <= _tilt_policy_ise(ref, alpha, hold, ramp) * (1 + 1e-9)
    assert costs[1] > 1.5 * costs[0]


def test_roll_pitch_acceleration_limit_of_the_mambo_before_and_after_the_inertia_jump():
    from evaluate.catchup import roll_pitch_acceleration_limit
    from quad_env import QuadrotorParams

    p = QuadrotorParams.mambo()
    l = abs(p.rotor_positions[0, 1])
    df = p.k_f * (p.rotor_speed_max**2 - p.rotor_speed_min**2)
    # two rotors of each side at full thrust, two at their minimum, over the roll inertia
    assert roll_pitch_acceleration_limit(p) == pytest.approx(2 * l * df / p.inertia[0, 0], rel=1e-12)
    J = np.diag([0.003, 0.0037, 0.0051])  # the paper's inertia after the jump
    assert roll_pitch_acceleration_limit(p, J) == pytest.approx(9.42, abs=0.01)


@pytest.mark.parametrize("kw", [dict(tilt_max=0.0), dict(tilt_max=2.0), dict(alpha_max=-1.0),
                                dict(alpha_max=math.nan), dict(dt=0.0)])
def test_bad_tilt_arguments_are_refused_by_name(kw):
    from evaluate.catchup import min_ise_tilt

    args = dict(dt=TDT, tilt_max=TILT, alpha_max=9.4)
    args.update(kw)
    with pytest.raises(ValueError, match=next(iter(kw))):
        min_ise_tilt(_short_line(0.5), np.zeros(2), **args)
