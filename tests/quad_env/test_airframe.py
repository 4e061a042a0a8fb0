"""The plant's airframe algebra and the one implementation of parameter events."""

import numpy as np
import pytest

from quad_env import airframe
from quad_env.params import QuadrotorParams
from quad_env.scenarios import ParamEvent, params_at


def _reference_params_at(base, events, t):
    """The event semantics written out in plain Python (the oracle of the compiled kernel):
    events in time order, ties in the given order; a jump at t >= time; a ramp from the value
    in force at its start (maybe mid-ramp of an earlier event) to its target."""
    def ramp(state, t):
        t0, dur, before, target = state
        return target if dur == 0.0 or t >= t0 + dur else before + (target - before) * ((t - t0) / dur)

    evs = sorted(events, key=lambda e: e.time)
    out = {}
    for name in ("mass", "inertia", "k_f", "k_tau", "motor_time_constant"):
        base_val = np.array(base.inertia) if name == "inertia" else float(getattr(base, name))
        before, current = base_val, None
        for ev in evs:
            target = getattr(ev, name)
            if target is None:
                continue
            if ev.time > t:
                break
            if current is not None:
                before = ramp(current, ev.time)
            current = (ev.time, ev.ramp_duration, before, target)
        out[name] = base_val if current is None else ramp(current, t)
    return out


@pytest.mark.parametrize("make", [QuadrotorParams.mambo, QuadrotorParams.crazyflie])
def test_allocation_matches_the_airframe_definition(make):
    p = make()
    A, A_inv = airframe.allocation(p.rotor_positions, p.rotor_spins, p.k_f, p.k_tau)
    assert np.array_equal(A, p.allocation_matrix)  # the same entries, bit for bit
    np.testing.assert_allclose(A_inv @ A, np.eye(4), atol=1e-12)
    np.testing.assert_allclose(A_inv, p.allocation_inverse, rtol=1e-12, atol=1e-12)


def test_allocation_follows_the_yaw_ratio():
    p = QuadrotorParams.mambo()
    A, _ = airframe.allocation(p.rotor_positions, p.rotor_spins, p.k_f, 2.0 * p.k_tau)
    np.testing.assert_array_equal(A[3], -p.rotor_spins * (2.0 * p.k_tau / p.k_f))
    np.testing.assert_array_equal(A[:3], p.allocation_matrix[:3])


def test_compiled_events_agree_with_the_scenario_semantics():
    """Overlapping ramps, a jump inside a ramp, ties, fields left alone: the compiled kernel
    the env runs gives the values of ``scenarios.params_at`` at every time."""
    p = QuadrotorParams.mambo()
    J = np.array(p.inertia)
    events = [
        ParamEvent(time=1.0, mass=0.1, ramp_duration=2.0),
        ParamEvent(time=2.0, mass=0.05, inertia=3.0 * J, ramp_duration=1.5),
        ParamEvent(time=2.0, k_f=1.1 * p.k_f),
        ParamEvent(time=4.0, motor_time_constant=0.02, k_tau=0.8 * p.k_tau, ramp_duration=0.5),
        ParamEvent(time=5.0, inertia=J),
    ]
    for t in np.linspace(0.0, 6.0, 97):
        want = _reference_params_at(p, events, t)
        got = params_at(p, events, t)  # scenarios.params_at runs airframe.params_at
        for k in ("mass", "k_f", "k_tau", "motor_time_constant"):
            assert got[k] == pytest.approx(want[k], rel=1e-15, abs=0.0), (k, t)
        np.testing.assert_allclose(got["inertia"], want["inertia"], rtol=1e-15, atol=0.0)


def test_too_many_events_are_refused():
    with pytest.raises(ValueError, match="at most"):
        airframe.pack_events([ParamEvent(time=float(k), mass=0.1) for k in range(20)])
