"""Paper behaviour (helix, flip) on the real plant (rotor saturation, the scenario's motor
lag), through ``evaluate.rollout.fly``. (The projection test under noise is in
test_policy_api.py: it runs through the environment's fused IMU + filter kernel.)

MSE convention (``equations.md`` section 10): position MSE per axis over the tracking phase
``t >= 10 s`` of the 60 s run. Default gains (``GeometricGains.mambo()``) throughout.
"""

from __future__ import annotations

import numpy as np
import pytest

from quad_env import scenarios

from evaluate.rollout import fly, tracking_mse


@pytest.mark.parametrize("controller", ["adaptive", "lee", "lee-adaptive", "logmap"])
def test_nominal_helix(controller):
    res = fly("helix-nominal", controller)
    mse = tracking_mse(res)[0]
    assert np.all(mse < 2e-3), f"{controller}: MSE {mse}"


def test_logmap_fails_after_the_inertia_jump():
    """[22] (no adaptation) on helix-J: diverges or exceeds 1 m^2 MSE."""
    res = fly("helix-J", "logmap")
    mse = tracking_mse(res)[0]
    assert res["diverged"][0] or np.any(mse > 1.0)


def test_adaptive_survives_both_jumps():
    res = fly("helix-mJ", "adaptive")
    mse = tracking_mse(res)[0]
    assert not res["diverged"][0]
    assert np.all(mse < 5e-3), f"MSE {mse}"
    assert abs(res["m_hat"][-1, 0] - 0.093) < 0.05 * 0.093
    # the estimates stayed in their sets all along
    assert res["clamp_mass"][0] == 0


@pytest.mark.parametrize("controller", ["adaptive", "lee", "lee-adaptive", "logmap"])
def test_flip(controller):
    """Attitude-only turn about body y in 0.5 s at 15 s (thrust held at m_hat g), then hover
    at (0, 0, -2)."""
    sc = scenarios.get("flip")
    traj = sc.trajectory
    res = fly(sc, controller)
    t = res["t"]
    seg = (t >= traj.flip_start) & (t < traj.flip_end)
    R = res["rotation"][:, 0]
    pitch = np.unwrap(np.arctan2(R[:, 0, 2], R[:, 2, 2]))
    assert np.ptp(pitch[seg]) > np.radians(330)  # sweeps through +-180 deg
    wy_int = res["body_rates"][seg, 0, 1].sum() * res["ctrl_dt"]
    assert abs(wy_int - 2 * np.pi) < 0.3
    assert np.linalg.norm(res["r_err"][seg, 0], axis=1).max() < 0.5
    after = t >= traj.flip_end + 5.0
    dist = np.linalg.norm(res["position"][after, 0] - np.array(traj.final_position), axis=1)
    assert dist.max() < 0.2
    assert np.all(res["attitude_mode"][seg] == 1.0)


def test_events_are_applied_at_their_times():
    res = fly("helix-mJ", "adaptive", duration=21.0)
    t = res["t"]
    assert np.all(res["true_mass"][t < 20.0 - 1e-9, 0] == 0.063)
    assert np.all(res["true_mass"][t >= 20.0, 0] == 0.093)
    assert res["true_inertia"][np.searchsorted(t, 9.99), 0, 0, 0] == pytest.approx(5.82857e-5)
    assert res["true_inertia"][np.searchsorted(t, 10.0), 0, 0, 0] == pytest.approx(0.003)


def test_crazyflie_defaults_fly_the_helix_and_adapt_the_mass():
    from quad_env.params import QuadrotorParams

    cf = QuadrotorParams.crazyflie()
    sc = scenarios.get("helix-nominal").replace(
        params=cf, events=(scenarios.ParamEvent(time=20.0, mass=1.4 * cf.mass),))
    from policies.gains import GeometricGains

    # the Crazyflie's explicit override (its 30 ms motor lag needs the small inertia gain)
    res = fly(sc, "adaptive", gains=GeometricGains.crazyflie())
    assert res["gains"].name == "crazyflie"
    assert np.all(tracking_mse(res)[0] < 2e-3)
    assert abs(res["m_hat"][-1, 0] - 1.4 * cf.mass) < 0.05 * 1.4 * cf.mass


def test_options_fly_the_nominal_helix():
    """The paper's zero-centred projection bound and the analytic desired rates."""
    from policies.gains import GeometricGains

    for kw in (dict(projection="zero"), dict(rate_source="analytic")):
        res = fly("helix-mJ", "adaptive", gains=GeometricGains.mambo(**kw))
        assert not res["diverged"][0]
        assert np.all(tracking_mse(res)[0] < 6e-3), kw
