"""Wind and aerodynamics in the environments: the ``wind=`` argument, per-episode wind
randomization, ``info`` fields, the registered scenarios, batch-size independence."""

from __future__ import annotations

import gymnasium as gym
import numpy as np
import pytest

import quad_env  # noqa: F401  (registers the ids)
from quad_env import QuadrotorParams, scenarios
from quad_env.envs.core import Randomization
from quad_env.wind import PRESETS

AERO = QuadrotorParams.mambo(aero=True)


def _hover_action(env):
    p = env.unwrapped.config.nominal_params
    return env.unwrapped.wrench_to_action(p.weight, np.zeros(3))


def test_paper_scenarios_have_no_wind_and_no_aerodynamics():
    for name in ("hover", "flip", "helix-nominal", "helix-m", "helix-J", "helix-mJ",
                 "figure8-nominal", "figure8-uncertain"):
        sc = scenarios.get(name)
        assert sc.wind.is_calm and not sc.params.has_aero, name


def test_wind_scenarios_are_registered():
    for name in ("hover-wind", "helix-wind", "figure8-wind"):
        sc = scenarios.get(name)
        assert sc.params.has_aero and sc.wind == PRESETS["gusty"]
    ge = scenarios.get("hover-ground-effect")
    assert ge.params.ground_effect and ge.wind.is_calm and ge.initial_position[2] == -0.05


def test_info_reports_wind_and_aerodynamic_wrench():
    env = gym.make("quad_env/Helix-v0", scenario="helix-wind")
    _, info = env.reset(seed=0)
    assert info["wind"].shape == (3,) and info["aero_force"].shape == (3,)
    a = _hover_action(env)
    for _ in range(20):
        _, _, _, _, info = env.step(a)
    assert 2.0 < info["wind"][0] < 6.0  # mean 4 m/s north plus turbulence
    assert info["aero_force"][0] > 0.0  # pushed downwind (level, body x ~ north)
    assert info["aero_torque"].shape == (3,)
    env.close()


def test_wind_argument_and_its_errors():
    with pytest.raises(ValueError, match="unknown wind preset"):
        gym.make("quad_env/Hover-v0", wind="hurricane")
    env = gym.make("quad_env/Hover-v0", wind="storm", params=AERO)
    env.reset(seed=0)
    _, _, _, _, info = env.step(_hover_action(env))
    assert info["wind"][0] > 3.0
    env.close()
    # no aerodynamic coefficients: the wind is reported but does not act
    env = gym.make("quad_env/Hover-v0", wind="storm")
    env.reset(seed=0)
    _, _, _, _, info = env.step(_hover_action(env))
    assert info["wind"][0] > 3.0 and np.all(info["aero_force"] == 0.0)
    env.close()


def test_wind_randomization_is_validated():
    with pytest.raises(ValueError, match="wind"):
        Randomization(wind=(5.0, 1.0))
    with pytest.raises(ValueError, match="wind_altitude"):
        Randomization(wind=(1.0, 2.0), wind_altitude=0.0)


def test_randomized_wind_per_episode_is_the_same_in_any_batch():
    """RandomTrack-v0 with randomize={"wind": (1, 6)}: sub-env i of a vector env seeded s + i
    sees exactly the wind of a single env seeded s + i, and episodes differ."""
    kw = dict(params=AERO, randomize={"wind": (1.0, 6.0), "event_probability": 0.0})
    venv = gym.make_vec("quad_env/RandomTrack-v0", num_envs=3,
                        vectorization_mode="vector_entry_point", **kw)
    venv.reset(seed=40)
    acts = np.zeros((3, 4), dtype=np.float32)
    winds = []
    for _ in range(50):
        _, _, _, _, info = venv.step(acts)
        winds.append(info["wind"].copy())
    winds = np.array(winds)
    for i in (0, 2):
        env = gym.make("quad_env/RandomTrack-v0", **kw)
        env.reset(seed=40 + i)
        for k in range(50):
            _, _, term, trunc, info = env.step(acts[0])
            if term or trunc:
                break
            np.testing.assert_array_equal(info["wind"], winds[k, i])
        env.close()
    venv.close()
    assert not np.allclose(winds[:, 0], winds[:, 1])
    speeds = np.linalg.norm(winds[:, :, :2].mean(axis=0), axis=1)
    assert np.all((speeds > 0.3) & (speeds < 8.0))


def test_ground_effect_lifts_a_vehicle_hovering_near_the_ground():
    """Hover thrust 5 cm above the ground: the ground effect adds about 2.8 % of thrust
    (1 / (1 - (R / 4z)^2) = 1.028), the vehicle climbs."""
    env = gym.make("quad_env/Hover-v0", scenario="hover-ground-effect")
    env.reset(seed=0)
    a = _hover_action(env)
    _, _, _, _, info = env.step(a)
    extra = -info["aero_force"][2] / AERO.weight
    assert extra == pytest.approx(1.0 / (1.0 - (AERO.rotor_radius / 0.2) ** 2) - 1.0, rel=0.02)
    for _ in range(40):
        _, _, _, _, info = env.step(a)
    assert info["state"]["velocity"][2] < -0.01  # climbing (NED)
    env.close()


def test_airframes_by_name():
    """``params`` takes a name of ``quad_env.params.AIRFRAMES`` (a training YAML cannot build a
    ``QuadrotorParams``); an unknown name is refused by name."""
    from quad_env.params import airframe, fields_equal

    assert fields_equal(airframe("mambo-aero"), AERO)
    assert fields_equal(airframe("crazyflie"), QuadrotorParams.crazyflie())
    env = gym.make("quad_env/Hover-v0", params="mambo-aero")
    assert fields_equal(env.unwrapped.config.nominal_params, AERO)
    env.close()
    with pytest.raises(ValueError, match="params='mambo-jet'"):
        gym.make("quad_env/Hover-v0", params="mambo-jet")
    with pytest.raises(ValueError, match="params"):
        gym.make("quad_env/Hover-v0", params=3.0)


def _aero_rows(venv):
    from quad_env import records as rec

    X = venv.unwrapped._core.X if hasattr(venv.unwrapped, "_core") else venv._core.X
    return X[:, rec.X_PRM + rec.P_CD:rec.X_PRM + rec.P_KFLAP + 1].copy()


def test_aero_scale_draws_one_factor_per_episode():
    """``randomize={"aero_scale": (lo, hi)}``: each episode multiplies all seven aerodynamic
    coefficients of the airframe by one factor in [lo, hi]; (1, 1) is the airframe itself, bit for
    bit, and (0, 0) removes the aerodynamic force (the ground effect is not scaled)."""
    from quad_env import records as rec
    from quad_env.dynamics import pack_params

    nominal = np.zeros(rec.PARAM_DIM)
    pack_params(AERO, nominal)
    nominal = nominal[rec.P_CD:rec.P_KFLAP + 1]
    on = nominal > 0  # the Mambo's estimate has no translational lift or flapping (k_h = k_flap = 0)
    assert on.sum() == 5

    def vec(scale, n=16):
        kw = dict(params="mambo-aero", randomize={"event_probability": 0.0, "wind": (3.0, 3.0),
                                                   **({} if scale is None else {"aero_scale": scale})})
        return gym.make_vec("quad_env/RandomTrack-v0", num_envs=n,
                            vectorization_mode="vector_entry_point", **kw)

    v = vec((0.0, 2.0))
    v.reset(seed=3)
    rows = _aero_rows(v)
    np.testing.assert_array_equal(rows[:, ~on], 0.0)
    factors = rows[:, on] / nominal[on]
    np.testing.assert_allclose(factors, factors[:, :1] * np.ones(5), rtol=1e-12)  # one factor
    f = factors[:, 0]
    assert np.all((f >= 0.0) & (f <= 2.0)) and f.std() > 0.3  # spread over the range
    v.reset()  # the next episodes draw again
    assert not np.allclose(_aero_rows(v)[:, 0] / nominal[0], f)
    v.close()

    a = np.zeros((4, 4), np.float32)
    one, ref, zero = vec((1.0, 1.0), 4), vec(None, 4), vec((0.0, 0.0), 4)
    for e in (one, ref, zero):
        e.reset(seed=5)
    for _ in range(30):
        o1, *_, i1 = one.step(a)
        o2, *_, i2 = ref.step(a)
        *_, i3 = zero.step(a)
        np.testing.assert_array_equal(o1, o2)
        assert np.abs(i2["aero_force"]).max() > 0.0
        # what is left is the (unscaled) ground effect, 4 m up: (R / 4z)^2 ~ 4e-6 of the thrust
        np.testing.assert_array_equal(i3["aero_force"][:, :2], 0.0)
        assert np.abs(i3["aero_force"][:, 2]).max() < 1e-5 * AERO.weight * 4


def test_aero_scale_is_validated():
    with pytest.raises(ValueError, match="aero_scale"):
        Randomization(aero_scale=(1.0, 0.5))
    with pytest.raises(ValueError, match="aero_scale"):
        Randomization(aero_scale=(-0.5, 1.0))
