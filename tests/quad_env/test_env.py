"""QuadrotorEnv: contract (spaces, layout, scaling), checkers, determinism, episode end, events."""

from __future__ import annotations

import subprocess
import sys
import warnings

import gymnasium as gym
import numpy as np
import pytest
from gymnasium.utils.env_checker import check_env, data_equivalence

import quad_env
from quad_env import scenarios
from quad_env.envs import ENV_IDS, OBS_LAYOUT, QuadrotorEnv, Randomization
from quad_env import records as rec
from quad_env.params import validate_inertia
from quad_env.sensors import ImuConfig

ACTION_TYPES = ("thrust_torque", "motor_speeds", "ctbr")

DESIGN_LAYOUT = [  # DESIGN.md, in order
    ("position_error", 3), ("velocity_error", 3), ("rotation", 9), ("body_rates", 3),
    ("ref_acceleration", 3), ("ref_jerk", 3), ("ref_snap", 3), ("ref_yaw", 3),
    ("att_ref_rotation", 9), ("att_ref_rates", 3), ("att_ref_acc", 3), ("attitude_mode", 1),
    ("previous_action", 4),
]


def hover_action(env) -> np.ndarray:
    u = env.unwrapped
    return u.wrench_to_action(u.nominal_params.weight, np.zeros(3))


def run(env, action, n, seed=0, options=None):
    """Step ``n`` times (or until the episode ends); returns the list of step results."""
    out = []
    env.reset(seed=seed, options=options)
    for _ in range(n):
        r = env.step(action)
        out.append(r)
        if r[2] or r[3]:
            break
    return out


# ---- registration and contract --------------------------------------------------------------
def test_registration_and_episode_lengths():
    for env_id, name in ENV_IDS.items():
        spec = gym.spec(env_id)
        assert spec.entry_point == "quad_env.envs.quadrotor_env:QuadrotorEnv"
        assert spec.vector_entry_point == "quad_env.envs.vector_env:QuadrotorVectorEnv"
        assert spec.max_episode_steps == round(scenarios.get(name).duration * 200)
        assert spec.kwargs == {"scenario": name}
    assert set(ENV_IDS) == {"quad_env/Hover-v0", "quad_env/Helix-v0", "quad_env/Figure8-v0",
                            "quad_env/Flip-v0", "quad_env/RandomTrack-v0"}


def test_import_needs_no_torch_or_sb3():
    code = ("import sys, quad_env, gymnasium as gym; gym.make('quad_env/Hover-v0');"
            "print('torch' in sys.modules, 'stable_baselines3' in sys.modules)")
    out = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True,
                         check=True).stdout.split()
    assert out == ["False", "False"]


def test_spaces_and_layout():
    env = gym.make("quad_env/Helix-v0")
    u = env.unwrapped
    assert u.metadata["render_modes"] == ["rgb_array"]
    assert env.action_space == gym.spaces.Box(-1.0, 1.0, (4,), np.float32)
    obs_space = env.observation_space
    assert obs_space.shape == (50,) and obs_space.dtype == np.float32
    assert np.all(np.isfinite(obs_space.low)) and np.all(np.isfinite(obs_space.high))
    start = 0
    for name, size in DESIGN_LAYOUT:
        assert u.obs_layout[name] == slice(start, start + size), name
        start += size
    assert start == 50 and list(u.obs_layout) == [n for n, _ in DESIGN_LAYOUT]
    assert OBS_LAYOUT == u.obs_layout
    L = u.obs_layout
    assert np.all(obs_space.high[L["position_error"]] == u.config.max_position_error)
    assert np.all(obs_space.high[L["velocity_error"]] == u.config.max_velocity_error)
    assert u.ctrl_dt == 0.005 and u.action_type == "thrust_torque"
    assert u.nominal_params == quad_env.QuadrotorParams.mambo()


def test_observation_content_matches_info():
    env = gym.make("quad_env/Flip-v0")
    L = env.unwrapped.obs_layout
    a = hover_action(env)
    obs, info = env.reset(seed=3)
    for k in range(3020):  # into the flip at 15 s
        a_k = a + np.float32(0.01 * np.sin(k)) * np.array([1, 0, 0, 0], np.float32)
        obs, _, term, _, info = env.step(a_k)
        assert not term
    s, ref = info["state"], info["reference"]
    f32 = lambda x: np.asarray(x, dtype=np.float32).ravel()  # noqa: E731
    assert np.array_equal(obs[L["position_error"]], f32(s["position"] - ref["position"]))
    assert np.array_equal(obs[L["velocity_error"]], f32(s["velocity"] - ref["velocity"]))
    assert np.array_equal(obs[L["rotation"]], f32(s["rotation"]))
    assert np.array_equal(obs[L["body_rates"]], f32(s["body_rates"]))  # IMU off
    assert np.array_equal(obs[L["ref_acceleration"]], f32(ref["acceleration"]))
    assert np.array_equal(obs[L["ref_snap"]], f32(ref["snap"]))
    assert np.array_equal(obs[L["ref_yaw"]], f32([ref["yaw"], ref["yaw_rate"], ref["yaw_acc"]]))
    assert np.array_equal(obs[L["att_ref_rotation"]], f32(ref["R_d"]))
    assert np.array_equal(obs[L["att_ref_rates"]], f32(ref["w_d"]))
    assert obs[L["attitude_mode"]][0] == 1.0 and ref["attitude_mode"] == 1.0  # in the flip
    assert np.allclose(ref["w_d"], [0.0, 4.0 * np.pi, 0.0])
    assert np.array_equal(obs[L["previous_action"]], np.clip(a_k, -1, 1))
    assert np.array_equal(info["position_error"], s["position"] - ref["position"])
    assert info["time"] == pytest.approx(3020 * 0.005, abs=1e-12)
    # attitude term active in the segment
    assert info["reward_terms"]["attitude"] < 0.0


def test_info_keys_and_reward_terms_sum():
    env = gym.make("quad_env/RandomTrack-v0")
    obs, info = env.reset(seed=1)
    assert set(info) == {"reward_terms", "termination", "time", "true_mass", "true_inertia",
                         "applied_wrench", "saturated", "position_error", "state", "reference",
                         "wind", "aero_force", "aero_torque"}
    assert set(info["state"]) == {"position", "velocity", "rotation", "body_rates", "rotor_speeds"}
    assert set(info["reference"]) == {"position", "velocity", "acceleration", "jerk", "snap",
                                      "yaw", "yaw_rate", "yaw_acc", "attitude_mode", "R_d", "w_d",
                                      "w_d_dot"}
    assert info["true_inertia"].shape == (3, 3) and info["state"]["rotation"].shape == (3, 3)
    assert info["time"] == 0.0 and info["termination"] is None
    rng = np.random.default_rng(0)
    a = hover_action(env)
    for _ in range(200):
        _, r, term, _, info = env.step(a + 0.05 * rng.standard_normal(4).astype(np.float32))
        assert set(info["reward_terms"]) == set(rec.REWARD_TERMS)
        assert r == pytest.approx(sum(info["reward_terms"].values()), abs=1e-12)
        assert isinstance(r, float) and isinstance(info["saturated"], bool)
        if term:
            break


def test_squared_position_term_is_the_squared_error():
    env = QuadrotorEnv("helix-nominal", reward_weights={"position_squared": 2.5})
    off = QuadrotorEnv("helix-nominal")
    env.reset(seed=0)
    off.reset(seed=0)
    a = hover_action(env) + np.array([0.0, 0.01, 0.0, 0.0], np.float32)  # a slow roll away
    for _ in range(300):
        _, r, _, _, info = env.step(a)
        _, r0, _, _, info0 = off.step(a)
        e = np.asarray(info["position_error"], dtype=np.float64)
        assert info["reward_terms"]["position_squared"] == pytest.approx(-2.5 * e @ e, rel=1e-12)
        assert info0["reward_terms"]["position_squared"] == 0.0
        assert r == pytest.approx(r0 - 2.5 * e @ e, abs=1e-12)
    assert e @ e > 0.01  # the open-loop vehicle has drifted off the track


# ---- action scaling ---------------------------------------------------------------------------
@pytest.mark.parametrize("action_type", ACTION_TYPES)
def test_action_scaling_round_trip(action_type):
    env = QuadrotorEnv("hover", action_type=action_type)
    env.reset(seed=0)
    p = env.nominal_params
    rng = np.random.default_rng(1)
    for _ in range(20):
        a = rng.uniform(-0.9, 0.9, 4).astype(np.float32)
        f, tau = env.action_to_wrench(a)
        assert np.allclose(env.wrench_to_action(f, tau), a, atol=1e-5)
    # fixed points of the nominal scaling
    if action_type in ("thrust_torque", "ctbr"):
        assert env.action_to_wrench(np.array([1.0, 0, 0, 0]))[0] == pytest.approx(p.max_thrust)
        assert env.action_to_wrench(np.array([-1.0, 0, 0, 0]))[0] == 0.0
    if action_type == "thrust_torque":
        _, tau = env.action_to_wrench(np.array([0.0, 1.0, -1.0, 0.5]))
        assert np.allclose(tau, [p.max_torque[0], -p.max_torque[1], 0.5 * p.max_torque[2]])
    if action_type == "motor_speeds":
        f, tau = env.action_to_wrench(np.ones(4))
        assert f == pytest.approx(p.max_thrust) and np.allclose(tau, 0.0, atol=1e-12)
    # hovering with the inverse mapping keeps the vehicle in place
    a = env.wrench_to_action(p.weight, np.zeros(3))
    for _ in range(200):
        obs, _, term, _, info = env.step(a)
    assert not term and np.abs(info["position_error"]).max() < 1e-3


def test_action_scale_ignores_true_parameters():
    a = np.array([0.2, 0.1, -0.3, 0.05], np.float32)
    env1 = QuadrotorEnv("random-track")
    env2 = QuadrotorEnv("random-track")
    env1.reset(seed=0)
    env2.reset(seed=99)
    _, i1 = env1.reset(seed=0)
    _, i2 = env2.reset(seed=99)
    assert i1["true_mass"] != i2["true_mass"]
    assert np.allclose(env1.action_to_wrench(a)[1], env2.action_to_wrench(a)[1])
    assert env1.action_to_wrench(a)[0] == env2.action_to_wrench(a)[0]


# ---- checkers -------------------------------------------------------------------------------
@pytest.mark.parametrize("env_id", list(ENV_IDS))
@pytest.mark.parametrize("action_type", ACTION_TYPES)
def test_gymnasium_check_env(env_id, action_type):
    with warnings.catch_warnings(record=True) as caught:
        warnings.simplefilter("always")
        env = gym.make(env_id, action_type=action_type)
        check_env(env.unwrapped)
        env.close()
    assert not caught, [str(w.message) for w in caught]


def test_check_env_with_rendering():
    with warnings.catch_warnings(record=True) as caught:
        warnings.simplefilter("always")
        env = gym.make("quad_env/Flip-v0", render_mode="rgb_array")
        check_env(env.unwrapped)
        env.reset(seed=0)
        frame = env.render()
        env.close()
    assert not caught, [str(w.message) for w in caught]
    assert frame.dtype == np.uint8 and frame.ndim == 3 and frame.shape[2] == 3
    assert frame.std() > 0  # something was drawn


# ---- determinism --------------------------------------------------------------------------------
def _trace(env_id, seed, n, **kw):
    env = gym.make(env_id, **kw)
    rng = np.random.default_rng(7)
    obs, info = env.reset(seed=seed)
    out = [(obs, info)]
    a0 = hover_action(env)
    for _ in range(n):
        a = np.clip(a0 + 0.05 * rng.standard_normal(4), -1, 1).astype(np.float32)
        r = env.step(a)
        out.append(r)
        if r[2] or r[3]:
            out.append(env.reset())
    return out


def test_determinism_500_steps():
    a = _trace("quad_env/RandomTrack-v0", 11, 500)
    b = _trace("quad_env/RandomTrack-v0", 11, 500)
    assert len(a) == len(b)
    for x, y in zip(a, b):
        assert data_equivalence(x, y, exact=True)


def test_seeds_differ_with_randomization_or_noise():
    a = _trace("quad_env/RandomTrack-v0", 1, 20)
    b = _trace("quad_env/RandomTrack-v0", 2, 20)
    assert a[0][1]["true_mass"] != b[0][1]["true_mass"]
    assert not np.array_equal(a[-1][0], b[-1][0])
    # noise only (no randomization): the accelerometer noise moves the attitude estimate
    kw = dict(imu=True, estimator="complementary", randomize=False)
    c = _trace("quad_env/Hover-v0", 1, 50, **kw)
    d = _trace("quad_env/Hover-v0", 2, 50, **kw)
    assert c[0][1]["true_mass"] == d[0][1]["true_mass"]
    assert not np.array_equal(c[-1][0], d[-1][0])
    e = _trace("quad_env/Hover-v0", 1, 50, **kw)
    assert data_equivalence(c, e, exact=True)


def test_reset_without_seed_starts_next_episode():
    env = QuadrotorEnv("random-track")
    _, i0 = env.reset(seed=5)
    _, i1 = env.reset()
    env2 = QuadrotorEnv("random-track")
    _, j0 = env2.reset(seed=5)
    _, j1 = env2.reset()
    assert i0["true_mass"] != i1["true_mass"]
    assert data_equivalence(i1, j1, exact=True)
    # the random track is the counter-based sampler's track for (seed, episode)
    track = env.config.track.sample(5, 1)
    ref = track.evaluate(0.0)
    assert np.array_equal(i1["reference"]["position"], ref.position[0])
    for _ in range(300):
        _, _, term, _, info = env.step(hover_action(env))
    ref = track.evaluate(info["time"])
    assert np.allclose(info["reference"]["position"], ref.position[0], rtol=0, atol=1e-12)


def test_random_track_distribution_bounds():
    venv = gym.make_vec("quad_env/RandomTrack-v0", num_envs=512)
    nominal = venv.unwrapped.nominal_params
    r = venv.unwrapped.config.randomization
    core = venv.unwrapped._core
    masses, ratios, events = [], [], 0
    for seed in (0, 1):
        _, info = venv.reset(seed=seed)
        masses.append(info["true_mass"])
        J = info["true_inertia"]
        ratios.append(np.diagonal(J, axis1=1, axis2=2) / np.diag(nominal.inertia))
        for Ji in J[:64]:
            validate_inertia(Ji)
        X = core.X
        nev = X[:, rec.X_NEV].astype(int)
        events += int(nev.sum())
        for i in np.flatnonzero(nev):
            row = X[i, rec.X_EV:rec.X_EV + rec.EVD]
            assert r.event_time[0] <= row[rec.EV_TIME] <= r.event_time[1]
            assert row[rec.EV_MASS] <= 1.5 * nominal.mass + 1e-15
            Jt = row[rec.EV_J:rec.EV_J + 9].reshape(3, 3)
            validate_inertia(Jt)
            assert np.all(np.diag(Jt) <= 60 * np.diag(nominal.inertia) * (1 + 1e-12))
        tau = X[:, rec.X_PRM + rec.P_TAU]
        assert np.all((tau >= r.motor_time_constant[0]) & (tau <= r.motor_time_constant[1]))
        kf = X[:, rec.X_PRM + rec.P_KF]
        tw = 4 * kf * nominal.rotor_speed_max**2 / (X[:, rec.X_PRM + rec.P_MASS] * nominal.gravity)
        assert tw.min() >= 1.4 - 1e-12
    m = np.concatenate(masses)
    q = np.concatenate(ratios)
    assert m.max() <= 1.5 * nominal.mass + 1e-15 and m.min() >= 0.8 * nominal.mass - 1e-15
    assert q.max() <= 60.0 + 1e-9 and q.min() >= 0.7 - 1e-9
    assert q.max() > 40.0  # the paper's 51x inertia lies inside the distribution
    assert 0.35 < events / 1024 < 0.65  # a share of episodes has a mid-flight change
    assert venv.unwrapped.config.imu is not None


# ---- episode end --------------------------------------------------------------------------------
def _end(env, action, options=None, n=3000):
    obs, info = env.reset(seed=0, options=options)
    for k in range(n):
        obs, r, term, trunc, info = env.step(action)
        assert np.all(np.isfinite(obs)) and env.observation_space.contains(obs)
        assert np.isfinite(r)
        if term or trunc:
            return term, trunc, info, k + 1
    return False, False, info, n


def test_every_termination_reason_is_reachable():
    env = gym.make("quad_env/Hover-v0")
    h = hover_action(env)
    zero_thrust = np.array([-1.0, 0.0, 0.0, 0.0], np.float32)
    term, _, info, k = _end(env, zero_thrust)
    assert term and info["termination"] == "crash" and info["state"]["position"][2] > 0.0
    assert info["reward_terms"]["termination"] == -100.0
    env2 = gym.make("quad_env/Hover-v0", max_position_error=0.5)
    term, _, info, _ = _end(env2, zero_thrust)
    assert term and info["termination"] == "out_of_bounds"
    term, _, info, _ = _end(env, h + np.array([0, 1, 0, 0], np.float32))
    assert term and info["termination"] == "body_rate_limit"
    assert np.abs(info["state"]["body_rates"]).max() > 35.0
    # a non-finite state cannot be set through reset (states beyond the physical bounds are
    # refused); the kernel's guard still ends such an episode by name
    env.reset(seed=0)
    env.unwrapped._core.X[0, rec.X_STATE + 15] = 1e200
    _, r, term, _, info = env.step(h)
    assert term and np.isfinite(r) and info["termination"] == "non_finite"
    env3 = gym.make("quad_env/Hover-v0", ground_altitude=None, max_position_error=1e9,
                    max_velocity_error=1e9)
    term, _, info, _ = _end(env3, zero_thrust, n=600)
    assert not term  # no ground, no region: it just falls
    # the vector env reports invalid actions (see test_vector_env)
    assert set(rec.TERMINATION_REASONS[1:]) == {"non_finite", "crash", "body_rate_limit",
                                               "out_of_bounds", "invalid_action"}


def test_truncation_at_registered_length():
    env = gym.make("quad_env/Hover-v0")
    h = hover_action(env)
    env.reset(seed=0)
    for k in range(1, 2001):
        _, _, term, trunc, info = env.step(h)
        assert not term
        assert trunc == (k == 2000)
    assert info["time"] == pytest.approx(10.0)
    env = gym.make("quad_env/Hover-v0", max_episode_steps=7)
    out = run(env, h, 100)
    assert len(out) == 7 and out[-1][3]


def test_initial_state_option():
    env = gym.make("quad_env/Hover-v0")
    R = np.array([[0.0, -1.0, 0.0], [1.0, 0.0, 0.0], [0.0, 0.0, 1.0]])
    obs, info = env.reset(seed=0, options={"initial_state": {
        "position": [1.0, 2.0, -3.0], "velocity": [0.5, 0, 0], "rotation": R,
        "body_rates": [0.1, 0.2, 0.3]}})
    L = env.unwrapped.obs_layout
    assert np.allclose(info["state"]["position"], [1, 2, -3])
    assert np.allclose(obs[L["position_error"]], [1.0, 2.0, 1.0])
    assert np.allclose(obs[L["velocity_error"]], [0.5, 0, 0])
    assert np.allclose(obs[L["rotation"]], R.ravel())
    assert np.allclose(obs[L["body_rates"]], [0.1, 0.2, 0.3])
    obs, info = env.reset(seed=0, options={"initial_state": {"position": [0.0, 0.0, -4.5]}})
    assert np.allclose(obs[L["position_error"]], [0, 0, -0.5]) and np.allclose(
        obs[L["rotation"]], np.eye(3).ravel())
    with pytest.raises(ValueError):
        env.reset(options={"initial_state": {"rotation": 2 * np.eye(3)}})
    with pytest.raises(ValueError):
        env.reset(options={"initial_state": {"spin": [0, 0, 0]}})
    with pytest.raises(ValueError):
        env.reset(options={"initial_state": {"position": [np.nan, 0, 0]}})


# ---- events -------------------------------------------------------------------------------------
def test_helix_mJ_events_at_10_and_20_s():
    env = gym.make("quad_env/Helix-v0", uncertainty="mJ", max_position_error=1e6,
                   max_velocity_error=1e6, max_body_rate=1e6, ground_altitude=None)
    sc = env.unwrapped.scenario
    assert sc.events == scenarios.get("helix-mJ").events
    h = hover_action(env)
    _, info = env.reset(seed=0)
    nominal = env.unwrapped.nominal_params
    mass_change = inertia_change = None
    prev = (info["true_mass"], info["true_inertia"].copy())
    for _ in range(4100):
        _, _, term, _, info = env.step(h)
        assert not term
        t = info["time"]
        expect = sc.params_at(t)
        assert info["true_mass"] == expect["mass"]
        assert np.array_equal(info["true_inertia"], expect["inertia"])
        if info["true_mass"] != prev[0] and mass_change is None:
            mass_change = t
        if not np.array_equal(info["true_inertia"], prev[1]) and inertia_change is None:
            inertia_change = t
        prev = (info["true_mass"], info["true_inertia"].copy())
    assert inertia_change == pytest.approx(10.0, abs=1e-9)
    assert mass_change == pytest.approx(20.0, abs=1e-9)
    assert info["true_mass"] == 0.093
    assert np.array_equal(info["true_inertia"], np.diag([0.0030, 0.0037, 0.0051]))
    # the controller is never told: the action scale stays nominal
    assert env.unwrapped.action_to_wrench(h)[0] == pytest.approx(nominal.weight, rel=1e-6)


def test_ramp_event_follows_params_at():
    ev = (scenarios.ParamEvent(time=0.5, ramp_duration=0.5, mass=0.08, inertia=np.diag(
        [1e-4, 1.2e-4, 1.5e-4])), scenarios.ParamEvent(time=0.75, ramp_duration=0.0,
                                                       k_f=5e-8, motor_time_constant=0.01))
    sc = scenarios.get("hover").replace(events=ev)
    env = QuadrotorEnv(sc)
    h = env.wrench_to_action(env.nominal_params.weight, np.zeros(3))
    env.reset(seed=0)
    core = env._core
    for _ in range(260):
        _, _, term, _, info = env.step(h)
        expect = sc.params_at(info["time"])
        assert info["true_mass"] == expect["mass"]
        assert np.array_equal(info["true_inertia"], expect["inertia"])
        x = core.X[0]
        assert x[rec.X_PRM + rec.P_KF] == expect["k_f"]
        assert x[rec.X_PRM + rec.P_TAU] == expect["motor_time_constant"]
    # k_tau / k_f changed: the allocation matrix follows
    p = env.nominal_params.replace(k_f=5e-8)
    assert np.allclose(core.X[0, rec.X_PRM + rec.P_A:rec.X_PRM + rec.P_A + 16],
                       p.allocation_matrix.ravel(), rtol=1e-12)
    assert np.allclose(core.X[0, rec.X_PRM + rec.P_AINV:rec.X_PRM + rec.P_AINV + 16],
                       p.allocation_inverse.ravel(), rtol=1e-9)


# ---- bad input ------------------------------------------------------------------------------------
def test_bad_actions_raise_and_env_stays_usable():
    env = gym.make("quad_env/Hover-v0")
    obs0, _ = env.reset(seed=0)
    h = hover_action(env)
    for bad in (np.zeros(3), np.zeros((1, 4)), np.zeros(5), [0.0, 0.0]):
        with pytest.raises(ValueError):
            env.step(bad)
    for bad in ([np.nan, 0, 0, 0], [0, np.inf, 0, 0], [0, 0, -np.inf, 0]):
        with pytest.raises(ValueError):
            env.step(np.array(bad, np.float32))
    obs, _, term, _, info = env.step(h)
    assert not term and info["time"] == pytest.approx(0.005)
    # out of range is clipped, not an error
    obs, _, _, _, _ = env.step(np.array([5.0, -7.0, 0.0, 0.0], np.float32))
    assert np.array_equal(obs[env.unwrapped.obs_layout["previous_action"]], [1, -1, 0, 0])


def test_bad_configuration_raises():
    with pytest.raises(ValueError, match="unknown scenario"):
        QuadrotorEnv("no-such-scenario")
    with pytest.raises(ValueError, match="action_type"):
        QuadrotorEnv(action_type="velocity")
    with pytest.raises(ValueError, match="uncertainty"):
        QuadrotorEnv("helix-nominal", uncertainty="Jm")
    with pytest.raises(ValueError, match="estimator"):
        QuadrotorEnv(estimator="kalman")
    with pytest.raises(ValueError):
        QuadrotorEnv(imu="yes")
    with pytest.raises(ValueError, match="multiple"):
        QuadrotorEnv(sim_freq=1100.0)
    with pytest.raises(ValueError, match="reward weights"):
        QuadrotorEnv(reward_weights={"speed": 1.0})
    with pytest.raises(ValueError):
        QuadrotorEnv(render_mode="human")
    with pytest.raises(ValueError):
        QuadrotorEnv(trajectory="spiral")
    with pytest.raises(gym.error.ResetNeeded):
        QuadrotorEnv().step(np.zeros(4, np.float32))
    # impossible randomization ranges
    with pytest.raises(ValueError, match="exceeds"):
        QuadrotorEnv(randomize={"mass": (1.5, 0.8)})
    with pytest.raises(ValueError, match="impossible"):
        QuadrotorEnv(randomize={"mass": (3.0, 4.0)})
    with pytest.raises(ValueError, match="hover"):
        QuadrotorEnv(randomize={"min_thrust_to_weight": 0.9})
    with pytest.raises(ValueError):
        QuadrotorEnv(randomize={"inertia": (0.0, 2.0)})
    with pytest.raises(ValueError):
        QuadrotorEnv(randomize={"motor_time_constant": (-0.01, 0.02)})
    with pytest.raises(ValueError):
        QuadrotorEnv(randomize={"event_probability": 1.5})
    with pytest.raises(ValueError, match="unknown randomization"):
        QuadrotorEnv(randomize={"gravity": 1.0})
    with pytest.raises(ValueError, match="wind"):
        QuadrotorEnv(randomize={"wind": 1.0})
    with pytest.raises(ValueError):
        Randomization(mass=(0.5,))


def test_kwargs_override_scenario():
    env = QuadrotorEnv("figure8-uncertain", imu=False, motor_lag=0.0, uncertainty="none")
    assert env.config.imu is None and env.scenario.events == ()
    assert env.nominal_params.motor_time_constant == 0.0
    env = QuadrotorEnv("hover", imu=ImuConfig.paper(), estimator="complementary",
                       randomize=True, trajectory="figure8")
    assert env.config.imu == ImuConfig.paper() and env.config.randomization == Randomization()
    _, info = env.reset(seed=0)
    # with a trajectory given, the vehicle starts at (near) the reference's first point
    assert np.abs(info["position_error"]).max() <= Randomization().position_offset + 1e-12


def test_rates_and_trajectory_objects():
    from quad_env.trajectories import Figure8

    env = QuadrotorEnv("hover", ctrl_freq=100.0, sim_freq=500.0,
                       trajectory=Figure8(start_time=0.5), reward_weights={"alive": 0.0})
    assert env.ctrl_dt == 0.01 and env.config.substeps == 5
    assert env.metadata["render_fps"] == 100
    obs, info = env.reset(seed=0)
    assert np.allclose(info["state"]["position"], [8.0, 0.0, -4.0])  # the reference's start
    h = env.wrench_to_action(env.nominal_params.weight, np.zeros(3))
    _, r, _, _, info = env.step(h)
    assert info["time"] == pytest.approx(0.01) and info["reward_terms"]["alive"] == 0.0


def test_motor_lag_shorter_than_the_physics_step_is_accepted_and_stable():
    # the plant integrates the first-order lag exactly: no lower bound on the time constant
    only_lag = {"motor_time_constant": (0.0, 1e-4), "mass": (1.0, 1.0), "inertia": (1.0, 1.0),
                "inertia_spread": 0.0, "motor_constant": (1.0, 1.0), "event_probability": 0.0,
                "position_offset": 0.0, "velocity_offset": 0.0, "attitude_offset": 0.0,
                "body_rate_offset": 0.0}
    for kw in ({"motor_lag": 1e-5}, {"randomize": only_lag}):
        env = QuadrotorEnv("hover", **kw)
        env.reset(seed=1)
        h = env.wrench_to_action(env.nominal_params.weight, np.zeros(3))
        for _ in range(400):
            obs, _, term, _, info = env.step(h)
        assert not term and np.all(np.isfinite(obs))
        assert np.linalg.norm(info["state"]["velocity"]) < 1.0


# ---- bad reset input: rejected by name, before anything changes (issue 16, item 5) ------------
def test_initial_state_beyond_physical_bounds_is_rejected():
    """A huge but finite state (velocity 1e200) used to give a NaN reward (0 x inf in the
    squared-error term); states beyond the documented bounds are refused by name."""
    from quad_env.envs.core import INITIAL_STATE_BOUNDS

    env = gym.make("quad_env/Hover-v0")
    env.reset(seed=0)  # (Gymnasium's passive checker cannot take a failed first reset)
    for name in ("position", "velocity", "body_rates"):
        with pytest.raises(ValueError, match=rf"initial_state\['{name}'\] beyond the physical"):
            env.reset(seed=0, options={"initial_state": {name: [1e200, 0.0, 0.0]}})
    # at the bounds everything stays finite (the episode simply ends out of bounds)
    at = {k: [INITIAL_STATE_BOUNDS[k], 0.0, 0.0] for k in INITIAL_STATE_BOUNDS}
    obs, info = env.reset(seed=0, options={"initial_state": at})
    assert np.all(np.isfinite(obs))
    _, r, term, _, info = env.step(hover_action(env))
    assert term and np.isfinite(r) and all(np.isfinite(v) for v in info["reward_terms"].values())


@pytest.mark.parametrize("seed", [2**64, 2**64 + 1, -1, True, 1.5, "0"])
def test_bad_seeds_are_rejected_by_name(seed):
    """Seeds >= 2**64 used to wrap onto seed - 2**64 (2**64 flew exactly as seed 0)."""
    env = gym.make("quad_env/Hover-v0")
    env.reset(seed=0)
    with pytest.raises(ValueError, match="seed"):
        env.reset(seed=seed)
    env.reset(seed=2**64 - 1)  # the largest seed is fine


@pytest.mark.parametrize("bad_options", [
    {"initial_state": {"velocity": [1e200, 0.0, 0.0]}},
    {"initial_state": {"rotation": 2 * np.eye(3)}},
    {"initial_state": {"spin": [0, 0, 0]}},
    {"initial_state": {"position": [0.0, 0.0]}},
    {"initial_state": {"position": [0.0, 0.0, -4.0]}, "other": 1},
])
@pytest.mark.parametrize("bad_seed", [None, 2**64])
def test_failed_reset_changes_nothing(bad_options, bad_seed):
    """A reset that raises leaves the env as it was: the next reset() starts the episode that
    would have followed anyway (the episode counter did not advance)."""
    env = gym.make("quad_env/RandomTrack-v0")
    ref = gym.make("quad_env/RandomTrack-v0")
    env.reset(seed=3)
    ref.reset(seed=3)
    with pytest.raises(ValueError):
        env.reset(seed=bad_seed, options=bad_options)
    assert data_equivalence(env.reset(), ref.reset(), exact=True)


# ---- uncertainty on a scenario too short for it (issue 16, item 9) ---------------------------
def test_uncertainty_beyond_the_episode_warns():
    """Hover-v0's episodes end at 10 s: the paper's jumps (10 s, 20 s) would never be flown."""
    with pytest.warns(UserWarning, match=r"t = 10, 20 s .* never flown.*max_episode_steps >= "):
        gym.make("quad_env/Hover-v0", uncertainty="mJ")
    with pytest.warns(UserWarning, match=r"t = 20 s"):
        gym.make_vec("quad_env/Hover-v0", num_envs=2, uncertainty="m")
    with warnings.catch_warnings():
        warnings.simplefilter("error")
        gym.make("quad_env/Helix-v0", uncertainty="mJ")  # 60 s: both jumps are flown
        gym.make_vec("quad_env/Hover-v0", num_envs=2, uncertainty="mJ", max_episode_steps=5000)


def test_render_draws_the_reference_path():
    """The frame's dashed line is the reference over t +- 5 s (checked against the positions
    the env reports in info["reference"]), and the frame changes when the path does."""
    env = gym.make("quad_env/Helix-v0", render_mode="rgb_array")
    env.reset(seed=0)
    h = hover_action(env)
    refs = {}
    for _ in range(2200):  # the helix starts moving at 10 s
        _, _, _, _, info = env.step(h)
        refs[round(info["time"], 3)] = info["reference"]["position"].copy()
    frame = env.render()
    assert frame.shape == (480, 480, 3)
    times, path = env.unwrapped._renderer.last_reference_path
    assert times[0] == pytest.approx(info["time"] - 5.0) and times[-1] == pytest.approx(
        info["time"] + 5.0)
    for t, p in zip(times, path):
        if round(t, 3) in refs:
            np.testing.assert_allclose(p, refs[round(t, 3)], atol=1e-12)
    assert np.ptp(path, axis=0).max() > 1.0  # a visible stretch of the helix, not a point
    ax = env.unwrapped._renderer.ax
    assert any(ln.get_label().startswith("reference") and ln.get_linestyle() == "--"
               for ln in ax.lines)
