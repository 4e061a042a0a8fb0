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
