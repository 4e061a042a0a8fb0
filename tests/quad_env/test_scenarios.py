"""Tests of quad_env.scenarios: presets, registry, paper uncertainty events, params_at."""

from __future__ import annotations

import numpy as np
import pytest

from quad_env import scenarios as sc
from quad_env import trajectories as tr
from quad_env.params import QuadrotorParams

PRESETS = ["figure8-nominal", "figure8-uncertain", "flip", "helix-J", "helix-m", "helix-mJ",
           "helix-nominal", "hover"]
J_AFTER = np.diag([0.0030, 0.0037, 0.0051])
MAMBO = QuadrotorParams.mambo()


# --------------------------------------------------------------------------------------------
# registry
# --------------------------------------------------------------------------------------------
def test_registry_contains_the_paper_presets():
    assert set(PRESETS) <= set(sc.names())
    assert sc.names() == sorted(sc.names())
    for name in PRESETS:
        s = sc.get(name)
        assert isinstance(s, sc.Scenario) and s.name == name and s.description


def test_unknown_name_keyerror_lists_known_names():
    with pytest.raises(KeyError) as e:
        sc.get("helix-xyz")
    msg = str(e.value)
    assert "helix-xyz" in msg
    for name in PRESETS:
        assert name in msg


def test_register_and_duplicate():
    s = sc.Scenario(name="test-register-tmp", description="tmp", trajectory=tr.Hover(),
                    duration=1.0, initial_position=(0, 0, -4))
    try:
        assert sc.register(s) is s
        assert sc.get("test-register-tmp") is s
        assert "test-register-tmp" in sc.names()
        with pytest.raises(ValueError, match="already registered"):
            sc.register(s)
        s2 = s.replace(duration=2.0)
        sc.register(s2, overwrite=True)
        assert sc.get("test-register-tmp").duration == 2.0
        with pytest.raises(TypeError):
            sc.register("hover")  # type: ignore[arg-type]
    finally:
        sc._REGISTRY.pop("test-register-tmp", None)


# --------------------------------------------------------------------------------------------
# presets (equations.md section 10)
# --------------------------------------------------------------------------------------------
@pytest.mark.parametrize(
    "name, duration, p0, kind",
    [
        ("hover", 10.0, (0, 0, -4), tr.Hover),
        ("flip", 22.0, (0, 0, -4), tr.Flip),
        ("helix-nominal", 60.0, (0, 0, -5), tr.EllipticalHelix),
        ("helix-m", 60.0, (0, 0, -5), tr.EllipticalHelix),
        ("helix-J", 60.0, (0, 0, -5), tr.EllipticalHelix),
        ("helix-mJ", 60.0, (0, 0, -5), tr.EllipticalHelix),
        ("figure8-nominal", 50.0, (8, 0, -4), tr.Figure8),
        ("figure8-uncertain", 50.0, (8, 0, -4), tr.Figure8),
    ],
)
def test_preset_duration_start_and_trajectory(name, duration, p0, kind):
    s = sc.get(name)
    assert s.duration == duration
    assert isinstance(s.trajectory, kind)
    np.testing.assert_array_equal(s.initial_position, p0)
    # starts at rest, level, on the reference
    assert not s.initial_velocity.any() and not s.initial_body_rates.any()
    np.testing.assert_array_equal(s.initial_rotation, np.eye(3))
    ref = s.trajectory.evaluate(0.0)
    np.testing.assert_allclose(ref.position[0], p0, atol=1e-12)
    assert not ref.velocity.any()
    assert s.params == MAMBO
    assert s.estimator == "none" and not s.randomize


def test_preset_uncertainty_labels_and_options():
    expect = {"hover": "none", "flip": "none", "helix-nominal": "none", "helix-m": "m",
              "helix-J": "J", "helix-mJ": "mJ", "figure8-nominal": "none",
              "figure8-uncertain": "mJ"}
    for name, kind in expect.items():
        s = sc.get(name)
        assert s.uncertainty == kind, name
        assert s.events == sc.uncertainty_events(kind), name
    for name in PRESETS:
        s = sc.get(name)
        if name == "figure8-uncertain":
            assert s.imu and s.motor_time_constant == 0.02
            assert s.base_params.motor_time_constant == 0.02
        else:
            assert not s.imu and s.motor_time_constant is None
            assert s.base_params == s.params


def test_flip_preset_matches_paper():
    f = sc.get("flip").trajectory
    assert f.flip_start == 15.0 and f.flip_duration == 0.5 and f.axis == (0.0, 1.0, 0.0)
    assert f.hover_position == (0.0, 0.0, -4.0) and f.final_position == (0.0, 0.0, -2.0)
    assert sc.get("flip").events == ()


def test_helix_preset_params_timeline():
    s = sc.get("helix-mJ")
    p = s.params_at(9.999)
    assert p["mass"] == MAMBO.mass and np.array_equal(p["inertia"], MAMBO.inertia)
    p = s.params_at(10.0)
    assert p["mass"] == MAMBO.mass and np.array_equal(p["inertia"], J_AFTER)
    p = s.params_at(20.0)
    assert p["mass"] == 0.093 and np.array_equal(p["inertia"], J_AFTER)
    p = sc.get("helix-m").params_at(59.0)
    assert p["mass"] == 0.093 and np.array_equal(p["inertia"], MAMBO.inertia)
    p = sc.get("helix-J").params_at(59.0)
    assert p["mass"] == MAMBO.mass and np.array_equal(p["inertia"], J_AFTER)


# --------------------------------------------------------------------------------------------
# uncertainty events
# --------------------------------------------------------------------------------------------
def test_uncertainty_events_values_and_times():
    assert sc.uncertainty_events("none") == ()
    (m,) = sc.uncertainty_events("m")
    assert m.time == 20.0 and m.mass == 0.093 and m.inertia is None and m.ramp_duration == 0
    (J,) = sc.uncertainty_events("J")
    assert J.time == 10.0 and J.mass is None and np.array_equal(J.inertia, J_AFTER)
    mJ = sc.uncertainty_events("mJ")
    assert len(mJ) == 2 and set(e.time for e in mJ) == {10.0, 20.0}
    assert mJ == (J, m)
    # the jump is about 51-fold in J_xx (equations.md section 4)
    assert 51 < J_AFTER[0, 0] / MAMBO.inertia[0, 0] < 52


def test_uncertainty_events_unknown_kind_lists_valid_kinds():
    with pytest.raises(ValueError) as e:
        sc.uncertainty_events("Jm")
    assert "'Jm'" in str(e.value)
    assert "none, m, J, mJ" in str(e.value)


def test_with_uncertainty_returns_a_copy():
    base = sc.get("helix-nominal")
    s = base.with_uncertainty("J")
    assert s.uncertainty == "J" and s.events == sc.uncertainty_events("J")
    assert base.uncertainty == "none" and base.events == ()
    assert s.trajectory == base.trajectory and s.duration == base.duration
    assert s.with_uncertainty("none").events == ()
    with pytest.raises(ValueError):
        base.with_uncertainty("x")


# --------------------------------------------------------------------------------------------
# params_at
# --------------------------------------------------------------------------------------------
def test_params_at_no_events_is_base():
    p = sc.params_at(MAMBO, (), 100.0)
    assert set(p) == {"mass", "inertia", "k_f", "k_tau", "motor_time_constant"}
    assert p["mass"] == MAMBO.mass and p["k_f"] == MAMBO.k_f and p["k_tau"] == MAMBO.k_tau
    assert p["motor_time_constant"] == MAMBO.motor_time_constant
    assert np.array_equal(p["inertia"], MAMBO.inertia)
    p["inertia"][0, 0] = 1.0  # a copy: the airframe is not modified
    assert MAMBO.inertia[0, 0] != 1.0


def test_params_at_jump():
    ev = (sc.ParamEvent(time=5.0, mass=0.1, k_f=5e-8),)
    assert sc.params_at(MAMBO, ev, np.nextafter(5.0, 0.0))["mass"] == MAMBO.mass
    p = sc.params_at(MAMBO, ev, 5.0)
    assert p["mass"] == 0.1 and p["k_f"] == 5e-8 and p["k_tau"] == MAMBO.k_tau
    assert sc.params_at(MAMBO, ev, 1e6)["mass"] == 0.1


def test_params_at_ramp():
    ev = (sc.ParamEvent(time=2.0, ramp_duration=4.0, mass=0.163, inertia=J_AFTER,
                        motor_time_constant=0.04),)
    assert sc.params_at(MAMBO, ev, 1.0)["mass"] == MAMBO.mass
    assert sc.params_at(MAMBO, ev, 2.0)["mass"] == pytest.approx(MAMBO.mass, abs=1e-15)
    p = sc.params_at(MAMBO, ev, 3.0)  # a quarter of the way
    assert p["mass"] == pytest.approx(0.063 + 0.25 * 0.1, rel=1e-12)
    assert p["motor_time_constant"] == pytest.approx(0.01, rel=1e-12)
    np.testing.assert_allclose(p["inertia"], MAMBO.inertia + 0.25 * (J_AFTER - MAMBO.inertia),
                               rtol=1e-12)
    assert sc.params_at(MAMBO, ev, 4.0)["mass"] == pytest.approx(0.113, rel=1e-12)
    assert sc.params_at(MAMBO, ev, 6.0)["mass"] == 0.163
    assert sc.params_at(MAMBO, ev, 60.0)["mass"] == 0.163
    np.testing.assert_array_equal(sc.params_at(MAMBO, ev, 6.0)["inertia"], J_AFTER)


def test_params_at_later_event_takes_over_a_ramp_and_order_does_not_matter():
    ramp = sc.ParamEvent(time=0.0, ramp_duration=10.0, mass=0.163)
    jump_back = sc.ParamEvent(time=5.0, ramp_duration=5.0, mass=0.063)
    for evs in ((ramp, jump_back), (jump_back, ramp)):
        # at 5 s the first ramp is halfway (0.113); the second ramps from there to 0.063
        assert sc.params_at(MAMBO, evs, 5.0)["mass"] == pytest.approx(0.113, rel=1e-12)
        assert sc.params_at(MAMBO, evs, 7.5)["mass"] == pytest.approx(0.088, rel=1e-12)
        assert sc.params_at(MAMBO, evs, 10.0)["mass"] == 0.063
    # events on different fields are independent
    evs = (sc.ParamEvent(time=1.0, mass=0.07), sc.ParamEvent(time=2.0, k_tau=2e-10))
    p = sc.params_at(MAMBO, evs, 1.5)
    assert p["mass"] == 0.07 and p["k_tau"] == MAMBO.k_tau
    p = sc.params_at(MAMBO, evs, 2.0)
    assert p["mass"] == 0.07 and p["k_tau"] == 2e-10


def test_scenario_params_at_uses_motor_override():
    s = sc.get("figure8-uncertain")
    assert s.params_at(0.0)["motor_time_constant"] == 0.02
    assert sc.get("figure8-nominal").params_at(0.0)["motor_time_constant"] == 0.0


# --------------------------------------------------------------------------------------------
# validation
# --------------------------------------------------------------------------------------------
@pytest.mark.parametrize(
    "kw, field",
    [
        (dict(time=-1.0, mass=0.1), "time"),
        (dict(time=float("nan"), mass=0.1), "time"),
        (dict(time=1.0, ramp_duration=-0.5, mass=0.1), "ramp_duration"),
        (dict(time=1.0, mass=0.0), "mass"),
        (dict(time=1.0, mass=-0.1), "mass"),
        (dict(time=1.0, inertia=np.diag([1e-4, 1e-4, 1e-3])), "inertia"),  # J1 + J2 < J3
        (dict(time=1.0, inertia=-np.eye(3)), "inertia"),
        (dict(time=1.0, inertia=np.eye(2)), "inertia"),
        (dict(time=1.0, k_f=0.0), "k_f"),
        (dict(time=1.0, k_tau=-1e-10), "k_tau"),
        (dict(time=1.0, motor_time_constant=-0.01), "motor_time_constant"),
        (dict(time=1.0), "changes nothing"),
    ],
)
def test_param_event_validation_names_the_field(kw, field):
    with pytest.raises(ValueError, match=field):
        sc.ParamEvent(**kw)


def test_param_event_is_frozen_and_inertia_read_only():
    ev = sc.ParamEvent(time=1.0, inertia=J_AFTER)
    with pytest.raises(AttributeError):
        ev.time = 2.0  # type: ignore[misc]
    with pytest.raises(ValueError):
        ev.inertia[0, 0] = 1.0
    assert ev.changes.keys() == {"inertia"} and ev.end_time == 1.0
    assert ev == sc.ParamEvent(time=1.0, inertia=J_AFTER.copy())
    assert ev != sc.ParamEvent(time=1.0, inertia=2 * J_AFTER)


@pytest.mark.parametrize(
    "kw, field",
    [
        (dict(duration=0.0), "duration"),
        (dict(initial_position=(0, 0)), "initial_position"),
        (dict(initial_velocity=(0, np.nan, 0)), "initial_velocity"),
        (dict(initial_rotation=2 * np.eye(3)), "initial_rotation"),
        (dict(initial_rotation=np.diag([1.0, 1.0, -1.0])), "initial_rotation"),
        (dict(estimator="kalman"), "estimator"),
        (dict(uncertainty="big"), "uncertainty"),
        (dict(motor_time_constant=-1.0), "motor_time_constant"),
        (dict(events=("event",)), "events"),
        (dict(trajectory="helix"), "trajectory"),
        (dict(imu="yes"), "imu"),
    ],
)
def test_scenario_validation_names_the_field(kw, field):
    base = dict(name="x", description="", trajectory=tr.Hover(), duration=1.0)
    base.update(kw)
    with pytest.raises(ValueError, match=field):
        sc.Scenario(**base)


def test_scenario_is_frozen_and_arrays_read_only():
    s = sc.get("hover")
    with pytest.raises(AttributeError):
        s.duration = 3.0  # type: ignore[misc]
    with pytest.raises(ValueError):
        s.initial_position[0] = 1.0
    assert s == sc.get("hover").replace()
    assert s != s.replace(duration=11.0)
