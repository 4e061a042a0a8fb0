"""Learning options of the environments (issue 14): optional observation blocks (body-frame
reference preview, action history, privileged truth), the decision hold ``action_repeat``,
the bounded tracking term, the track families of the training distribution and the runtime
curriculum hook. Everything is off by default: the shipped 50-entry layout is unchanged."""

from __future__ import annotations

import math

import gymnasium as gym
import numpy as np
import pytest

import quad_env  # noqa: F401 (registers the ids)
from quad_env.trajectories import CODE_FIGURE8, CODE_HELIX, CODE_RANDOM_SMOOTH
from quad_env import QuadrotorParams, so3, trajectories
from quad_env.envs import task as T
from quad_env import records as rec
from quad_env.envs.core import ObsOptions

ALL_ON = dict(preview_steps=3, preview_dt=0.2, action_history=4, rate_history=2,
              privileged=True)


def _actions(n, seed=0, lo=-0.3, hi=0.3):
    rng = np.random.default_rng(seed)
    a = rng.uniform(lo, hi, (n, 4)).astype(np.float32)
    a[:, 0] = rng.uniform(-0.3, 0.0, n)
    return a


def test_default_layout_is_the_shipped_one():
    env = gym.make("quad_env/Helix-v0")
    assert env.observation_space.shape == (50,)
    assert env.unwrapped.obs_layout == rec.OBS_LAYOUT
    assert rec.obs_layout() == rec.OBS_LAYOUT


def test_layout_names_every_entry_and_tiles_the_observation():
    env = gym.make("quad_env/RandomTrack-v0", obs_options=ALL_ON)
    L = env.unwrapped.obs_layout
    dim = 50 + 6 * 3 + 4 * 4 + 3 * 2 + rec.PRIVILEGED_DIM
    assert env.observation_space.shape == (dim,)
    assert L["preview_position"] == slice(50, 59) and L["preview_velocity"] == slice(59, 68)
    assert L["action_history"] == slice(68, 84)
    assert L["rate_history"] == slice(84, 90)
    assert L["privileged"] == slice(90, dim)
    # the fields (all but the umbrella "privileged") tile [0, dim) without gaps or overlaps
    cover = np.zeros(dim, int)
    for name, sl in L.items():
        if name != "privileged":
            cover[sl] += 1
    assert np.all(cover == 1)
    assert [n for n, _ in rec.PRIVILEGED_FIELDS] == [n for n in L if n.startswith("privileged_")]
    obs, _ = env.reset(seed=0)
    assert obs.shape == (dim,) and env.observation_space.contains(obs)


def test_base_entries_unchanged_by_the_options():
    """The first 50 entries are bit for bit those of the default env (same seed, actions)."""
    a = _actions(60)
    plain = gym.make("quad_env/RandomTrack-v0")
    rich = gym.make("quad_env/RandomTrack-v0", obs_options=ALL_ON)
    o1, _ = plain.reset(seed=3)
    o2, _ = rich.reset(seed=3)
    np.testing.assert_array_equal(o1, o2[:50])
    for k in range(60):
        o1, r1, *_ = plain.step(a[k])
        o2, r2, *_ = rich.step(a[k])
        np.testing.assert_array_equal(o1, o2[:50])
        assert r1 == r2


def test_preview_is_the_reference_ahead_in_the_body_frame():
    """Against an independent computation: the Python trajectory object evaluated at
    t + j dt, and R^T (p_ref - p), R^T (v_ref - v) from the true state in info."""
    K, dt = 4, 0.25
    env = gym.make("quad_env/Helix-v0", obs_options=dict(preview_steps=K, preview_dt=dt))
    L = env.unwrapped.obs_layout
    traj = env.unwrapped.scenario.trajectory
    from quad_env import so3

    R0 = so3.exp(np.array([0.3, -0.2, 1.0]))
    obs, info = env.reset(seed=0, options={"initial_state": {"rotation": R0,
                                                             "velocity": [0.5, -0.3, 0.1]}})
    a = _actions(40, seed=1, lo=-0.05, hi=0.05)
    checked = 0
    for k in range(40):
        if k % 10 == 0 or k == 39:
            t = info["time"]
            s = traj.evaluate(np.array([t + (j + 1) * dt for j in range(K)]))
            R = np.asarray(info["state"]["rotation"])
            p = np.asarray(info["state"]["position"])
            v = np.asarray(info["state"]["velocity"])
            want_p = (s.position - p) @ R  # rows: R^T (p_ref_j - p)
            want_v = (s.velocity - v) @ R
            np.testing.assert_allclose(obs[L["preview_position"]].reshape(K, 3), want_p,
                                       rtol=1e-6, atol=1e-6)
            np.testing.assert_allclose(obs[L["preview_velocity"]].reshape(K, 3), want_v,
                                       rtol=1e-6, atol=1e-6)
            checked += 1
        obs, _, term, _, info = env.step(a[k])
        assert not term
    assert checked == 5


def test_preview_uses_the_estimated_attitude_with_an_estimator():
    env = gym.make("quad_env/Helix-v0", imu=True, estimator="complementary",
                   obs_options=dict(preview_steps=1, preview_dt=0.5))
    L = env.unwrapped.obs_layout
    obs, info = env.reset(seed=0)
    for _ in range(30):
        obs, *_, info = env.step(np.array([-0.2, 0.02, 0.0, 0.0], np.float32))
    Rhat = obs[L["rotation"]].reshape(3, 3).astype(np.float64)
    s = env.unwrapped.scenario.trajectory.evaluate(np.array([info["time"] + 0.5]))
    want = (s.position[0] - info["state"]["position"]) @ Rhat
    np.testing.assert_allclose(obs[L["preview_position"]], want, rtol=1e-5, atol=1e-5)


def test_action_history_is_the_last_actions_most_recent_first():
    H = 3
    env = gym.make("quad_env/Hover-v0", obs_options=dict(action_history=H))
    L = env.unwrapped.obs_layout
    obs, _ = env.reset(seed=0)
    np.testing.assert_array_equal(obs[L["action_history"]], 0.0)
    a = _actions(5, seed=2)
    for k in range(5):
        obs, *_ = env.step(a[k])
        hist = obs[L["action_history"]].reshape(H, 4)
        for j in range(H):
            want = a[k - j] if k - j >= 0 else np.zeros(4, np.float32)
            np.testing.assert_array_equal(hist[j], want)
        np.testing.assert_array_equal(hist[0], obs[L["previous_action"]])
    obs, _ = env.reset()
    np.testing.assert_array_equal(obs[L["action_history"]], 0.0)


@pytest.mark.parametrize("imu, repeat", [(False, 1), (True, 2)])
def test_rate_history_is_the_observed_rates_of_the_decisions_before(imu, repeat):
    """Entry j of the rate history is the ``body_rates`` observation of j + 1 decisions ago
    (the gyro's, bias estimate removed, when the IMU is on), bit for bit; zeros before the
    episode's start and after a reset."""
    H = 3
    env = gym.make("quad_env/Hover-v0", imu=imu, action_repeat=repeat,
                   obs_options=dict(rate_history=H, action_history=1))
    L = env.unwrapped.obs_layout
    obs, _ = env.reset(seed=0)
    np.testing.assert_array_equal(obs[L["rate_history"]], 0.0)
    seen = [obs[L["body_rates"]].copy()]
    a = _actions(6, seed=3)
    for k in range(6):
        obs, *_ = env.step(a[k])
        hist = obs[L["rate_history"]].reshape(H, 3)
        for j in range(H):
            want = seen[-1 - j] if j < len(seen) else np.zeros(3, np.float32)
            np.testing.assert_array_equal(hist[j], want)
        np.testing.assert_array_equal(obs[L["action_history"]], a[k])  # the rings do not mix
        seen.append(obs[L["body_rates"]].copy())
    assert np.abs(np.array(seen)).max() > 0.01  # the rates moved: the check above can fail
    obs, _ = env.reset()
    np.testing.assert_array_equal(obs[L["rate_history"]], 0.0)


def test_rate_history_shows_the_inertia():
    """What the option is for: the rate change over one decision under the same roll torque
    (from rest, true rates) is inversely proportional to the inertia, so a memoryless actor that
    sees it can tell the 51x airframe from the nominal one."""
    base = QuadrotorParams.mambo()
    change = []
    for scale in (1.0, 51.0):
        env = gym.make("quad_env/Hover-v0", params=base.replace(inertia=base.inertia * scale),
                       obs_options=dict(rate_history=1))
        L = env.unwrapped.obs_layout
        env.reset(seed=0)
        for _ in range(3):
            obs, *_ = env.step(np.array([0.0, 0.3, 0.0, 0.0], np.float32))
        change.append(obs[L["body_rates"]][0] - obs[L["rate_history"]][0])
    assert change[0] > 0.0
    assert change[0] / change[1] == pytest.approx(51.0, rel=0.02)


@pytest.mark.parametrize("randomize", [False, True])
def test_privileged_block_is_the_true_parameters_in_force(randomize):
    env = gym.make("quad_env/Helix-v0", uncertainty="mJ", randomize=randomize,
                   obs_options=dict(privileged=True))
    L = env.unwrapped.obs_layout
    nom = env.unwrapped.nominal_params
    import policies

    ctrl = policies.make("adaptive", env)
    obs, info = env.reset(seed=5)
    state = None
    seen_jump = False
    for k in range(4400):  # past the 10 s inertia jump and the 20 s mass jump
        if k % 400 == 0 or 1999 <= k <= 2001 or 3999 <= k <= 4001:
            m, J = info["true_mass"], np.diag(info["true_inertia"])
            assert obs[L["privileged_mass"]][0] == pytest.approx(math.log(m / nom.mass), abs=1e-6)
            np.testing.assert_allclose(obs[L["privileged_inertia"]],
                                       np.log(J / np.diag(nom.inertia)), atol=1e-5)
            if not randomize:
                assert obs[L["privileged_motor_lag"]][0] == pytest.approx(
                    nom.motor_time_constant, rel=1e-6)
            t = info["time"]
            ahead = [e for e in (10.0, 20.0) if e > t + 1e-9]
            want = min(ahead) - t if ahead else rec.PRIVILEGED_TIME_CAP
            if not randomize:  # randomized episodes may add a mid-flight event
                assert obs[L["privileged_time_to_event"]][0] == pytest.approx(want, abs=1e-5)
            np.testing.assert_array_equal(obs[L["privileged_wind"]], 0.0)
            seen_jump |= J[0] > 10 * nom.inertia[0, 0]
        a, state = ctrl.predict(obs, state)
        obs, _, term, trunc, info = env.step(a)
        assert not term
    if not randomize:
        assert seen_jump
    lagged = gym.make("quad_env/Hover-v0", motor_lag=0.02, obs_options=dict(privileged=True))
    obs, _ = lagged.reset(seed=0)
    assert obs[lagged.unwrapped.obs_layout["privileged_motor_lag"]][0] == pytest.approx(0.02)


def test_vector_env_matches_single_env_with_options():
    kw = dict(obs_options=ALL_ON, action_repeat=2,
              track_options=dict(family_weights=(1.0, 1.0, 1.0)))
    venv = gym.make_vec("quad_env/RandomTrack-v0", num_envs=40, **kw)  # parallel kernel
    single = gym.make("quad_env/RandomTrack-v0", **kw)
    vo, _ = venv.reset(seed=7)
    so, _ = single.reset(seed=7 + 33)
    np.testing.assert_array_equal(vo[33], so)
    a = _actions(30, seed=4)
    for k in range(30):
        vo, vr, *_ = venv.step(np.tile(a[k], (40, 1)))
        so, sr, *_ = single.step(a[k])
        np.testing.assert_array_equal(vo[33], so)
        assert vr[33] == sr


@pytest.mark.parametrize("action_type", ["thrust_torque", "ctbr"])
def test_action_repeat_equals_holding_the_action(action_type):
    """One env step with action_repeat 4 is four 200 Hz steps with the same action (the ctbr
    rate loop runs every period); its reward terms are their means."""
    # every term on (tilt from 0 rad: non-zero whenever the vehicle is not level)
    kw = dict(scenario="helix-mJ", action_type=action_type, imu=True, tilt_cost_angle=0.0,
              reward_weights={"tilt": 1.0, "position_exp": 1.0, "position_squared": 1.0})
    held = gym.make("quad_env/Helix-v0", action_repeat=4, **kw)
    fast = gym.make("quad_env/Helix-v0", **kw)
    held.reset(seed=1)
    fast.reset(seed=1)
    a = _actions(10, seed=3, lo=-0.1, hi=0.1)
    for k in range(10):
        ho, hr, _, _, hinfo = held.step(a[k])
        rs, terms = [], []
        for _ in range(4):
            fo, fr, _, _, finfo = fast.step(a[k])
            rs.append(fr)
            terms.append(finfo["reward_terms"])
        np.testing.assert_array_equal(ho, fo)
        np.testing.assert_array_equal(hinfo["state"]["position"], finfo["state"]["position"])
        assert hinfo["time"] == pytest.approx(finfo["time"]) == pytest.approx(0.02 * (k + 1))
        for name in rec.REWARD_TERMS:
            got = hinfo["reward_terms"][name]
            fast_terms = [t[name] for t in terms]
            if name == "smoothness":
                # |a - a_prev|^2 per decision: the fast env pays it in the first period only
                assert got == pytest.approx(np.sum(fast_terms), rel=1e-12, abs=1e-15)
            elif name != "termination":
                assert got == pytest.approx(np.mean(fast_terms), rel=1e-12, abs=1e-15)
        want = np.mean(rs) + (1 - 1 / 4) * terms[0]["smoothness"]
        assert hr == pytest.approx(want, rel=1e-12)
    assert hinfo["reward_terms"]["tilt"] < 0.0 and hinfo["reward_terms"]["position_exp"] > 0.0


def test_action_repeat_truncates_at_env_steps_and_stops_at_termination():
    venv = gym.make_vec("quad_env/Hover-v0", num_envs=2, action_repeat=5, max_episode_steps=10)
    venv.reset(seed=0)
    for k in range(10):
        _, _, term, trunc, info = venv.step(np.zeros((2, 4), np.float32))
    assert trunc.all() and not term.any()
    assert info["time"][0] == pytest.approx(10 * 5 * 0.005)
    # a crash inside a held period ends the step there (no steps past the ground)
    env = gym.make("quad_env/Hover-v0", action_repeat=50, ground_altitude=3.9)
    env.reset(seed=0)
    for _ in range(20):
        _, r, term, _, info = env.step(np.array([-1.0, 0, 0, 0], np.float32))
        if term:
            break
    assert term and info["termination"] == "crash"
    assert info["reward_terms"]["termination"] == -100.0


def test_bounded_tracking_term():
    s = 0.3
    env = gym.make("quad_env/RandomTrack-v0", reward_weights={"position_exp": 2.0},
                   position_exp_scale=s)
    env.reset(seed=0)
    vals = []
    for k in range(300):
        _, _, term, _, info = env.step(np.array([-0.1, 0.05, 0.0, 0.0], np.float32))
        e = np.linalg.norm(info["position_error"])
        v = info["reward_terms"]["position_exp"]
        assert 0.0 < v <= 2.0
        assert v == pytest.approx(2.0 * math.exp(-e / s), rel=1e-9)
        vals.append(v)
        if term:
            break
    assert min(vals) < 1.0 < max(vals)  # the error grew: the term is not constant
    # off by default, present in info
    env = gym.make("quad_env/Hover-v0")
    env.reset(seed=0)
    assert env.step(np.zeros(4, np.float32))[4]["reward_terms"]["position_exp"] == 0.0


def _tilted(angle: float, yaw: float = 0.7) -> np.ndarray:
    """``Rz(yaw) Rx(angle)``: tilted by ``angle`` (R[2, 2] = cos angle) with a yaw, so that
    no other diagonal entry equals R[2, 2]."""
    return so3.euler321_to_rotation(np.array([angle, 0.0, yaw]))


@pytest.mark.parametrize("tilt_deg, free_deg", [(0.0, 30.0), (20.0, 30.0), (45.0, 30.0),
                                                (80.0, 30.0), (45.0, 10.0)])
def test_tilt_term_costs_the_tilt_beyond_the_free_angle(tilt_deg, free_deg):
    """``-w max(0, tilt - free)`` with the tilt the body z axis's angle from the vertical, on
    the state the step ends in (one 5 ms period from a tilted rest barely moves it)."""
    w = 1.5
    env = gym.make("quad_env/Hover-v0", reward_weights={"tilt": w},
                   tilt_cost_angle=math.radians(free_deg))
    env.reset(seed=0, options={"initial_state": {
        "rotation": _tilted(math.radians(tilt_deg))}})
    _, r, _, _, info = env.step(np.zeros(4, np.float32))
    tilt = math.acos(np.clip(info["state"]["rotation"][2, 2], -1.0, 1.0))
    assert tilt == pytest.approx(math.radians(tilt_deg), abs=1e-3)
    expected = -w * max(0.0, tilt - math.radians(free_deg))
    assert info["reward_terms"]["tilt"] == pytest.approx(expected, abs=1e-12)
    assert r == pytest.approx(sum(info["reward_terms"].values()), abs=1e-12)
    if tilt_deg > free_deg:
        assert expected < 0.0
    # off by default (weight 0), at any tilt
    env = gym.make("quad_env/Hover-v0")
    env.reset(seed=0, options={"initial_state": {"rotation": _tilted(1.0)}})
    assert env.step(np.zeros(4, np.float32))[4]["reward_terms"]["tilt"] == 0.0


def _stopping_tilt(rotation: np.ndarray, rates: np.ndarray, params: QuadrotorParams) -> float:
    """The tilt plus the angle it grows by before the rotors' full differential torque
    (``params.max_torque``) stops it, written from the geometry: the tilt grows about the
    horizontal axis ``u = e3 x e3_body / |.|`` (rotating ``e3_body`` about it moves it away from
    ``e3``), expressed in the body, at ``w . u``."""
    tilt = math.acos(np.clip(rotation[2, 2], -1.0, 1.0))
    axis_inertial = np.cross([0.0, 0.0, 1.0], rotation[:, 2])
    u = rotation.T @ (axis_inertial / np.linalg.norm(axis_inertial))
    w_t = float(rates @ u)
    if w_t <= 0.0:
        return tilt
    J = np.diag(params.inertia)
    alpha = min(params.max_torque[k] / (J[k] * abs(u[k])) for k in (0, 1) if abs(u[k]) > 1e-12)
    return tilt + w_t ** 2 / (2.0 * alpha)


def _tilt_terms(rates, inertia_scale: float, w: float = 2.0, free: float = math.radians(10.0)):
    """The ``tilt`` term after one step from a 20-degree roll at ``rates`` (rad/s, body), with
    and without ``tilt_cost_stopping``, and the state and airframe it was taken at."""
    base = QuadrotorParams.mambo()
    params = base.replace(inertia=base.inertia * inertia_scale)
    start = {"rotation": _tilted(math.radians(20.0)), "body_rates": np.array(rates)}
    terms = []
    for stopping in (True, False):
        env = gym.make("quad_env/Hover-v0", params=params, reward_weights={"tilt": w},
                       tilt_cost_angle=free, tilt_cost_stopping=stopping)
        env.reset(seed=0, options={"initial_state": start})
        info = env.step(np.zeros(4, np.float32))[4]
        terms.append(info["reward_terms"]["tilt"])
    return terms, info["state"], params


@pytest.mark.parametrize("rates, inertia_scale", [
    ((2.0, 1.0, 0.3), 1.0),     # the tilt grows (about body x at 20 deg roll): it counts
    ((-2.0, 1.0, 0.3), 1.0),    # the tilt shrinks: the plain tilt
    ((2.0, 1.0, 0.3), 51.0),    # the paper's 51x inertia
    ((0.5, -3.0, 0.0), 51.0),   # mostly a pitch rate, across the axis the tilt grows about
])
def test_stopping_tilt_counts_the_tilt_the_rates_will_reach(rates, inertia_scale):
    """With ``tilt_cost_stopping`` the ``tilt`` term costs ``max(0, tilt + w_t^2 / (2 alpha) -
    free)``, ``alpha`` the largest angular acceleration about the axis the tilt grows about
    (true inertia), checked against the same quantity built from the rotation's geometry."""
    w, free = 2.0, math.radians(10.0)
    (with_stop, plain), state, params = _tilt_terms(rates, inertia_scale, w, free)
    R = state["rotation"]
    expected = -w * max(0.0, _stopping_tilt(R, state["body_rates"], params) - free)
    assert with_stop == pytest.approx(expected, rel=1e-9, abs=1e-12)
    assert plain == pytest.approx(-w * max(0.0, math.acos(R[2, 2]) - free), rel=1e-9)
    if rates[0] > 0.0:
        assert with_stop < plain
    else:
        assert with_stop == plain


def test_stopping_angle_scales_with_the_inertia():
    """The same start with 51x the inertia: 51x the stopping angle (to the 5 ms step's change
    of the rate), the cause the option exists for: at 2 rad/s the nominal Mambo stops within
    0.01 rad, the paper's heavy airframe (9.5 rad/s^2) needs 0.21 rad."""
    stops = []
    for scale in (1.0, 51.0):
        (with_stop, plain), _, _ = _tilt_terms((2.0, 0.0, 0.0), scale, w=1.0)
        stops.append(plain - with_stop)
    assert 0.0 < stops[0] < 0.01 and stops[1] > 0.2
    assert stops[1] / stops[0] == pytest.approx(51.0, rel=0.02)


def _drawn_tracks(venv, episodes: int):
    """(code, coeffs) of the tracks the sub-envs fly over ``episodes`` resets."""
    out = []
    X = venv.unwrapped._core.X
    for e in range(episodes):
        venv.reset(seed=None if e else 0)
        for i in range(venv.num_envs):
            out.append((int(X[i, rec.X_CODE]), X[i, rec.X_COEF:rec.X_COEF + rec.TRAJ_PARAMS].copy()))
    return out


def test_track_families_cover_fast_figure8s_and_helices_and_hold_out_the_paper_tracks():
    opts = dict(family_weights=(1.0, 1.0, 2.0), family_speed=(1.0, 8.0),
                family_acceleration=8.0, family_start_time=(0.5, 3.0), family_size=(1.0, 10.0))
    venv = gym.make_vec("quad_env/RandomTrack-v0", num_envs=64, track_options=opts)
    tracks = _drawn_tracks(venv, 8)
    codes = np.array([c for c, _ in tracks])
    n = len(codes)
    assert 0.15 < np.mean(codes == CODE_RANDOM_SMOOTH) < 0.35
    assert 0.15 < np.mean(codes == CODE_HELIX) < 0.35
    assert 0.4 < np.mean(codes == CODE_FIGURE8) < 0.6
    paper = {trajectories.EllipticalHelix().encode()[0]: trajectories.EllipticalHelix().encode()[1],
             trajectories.Figure8().encode()[0]: trajectories.Figure8().encode()[1]}
    t = np.linspace(0.0, 40.0, 4001)
    peak = []
    start = np.array([0.0, 0.0, -4.0])
    for code, coef in tracks:
        if code in paper:
            assert not np.allclose(coef, paper[code], rtol=1e-6, atol=0.0)
        if code == CODE_RANDOM_SMOOTH:
            continue
        s = trajectories.decode(code, coef).evaluate(t)
        np.testing.assert_allclose(s.position[0], start, atol=1e-9)  # starts where the vehicle is
        speed = np.linalg.norm(s.velocity, axis=1)
        acc = np.linalg.norm(s.acceleration, axis=1)
        assert speed.max() <= 8.0 * (1 + 1e-6)
        assert acc.max() <= 8.0 * (1 + 1e-6)
        assert 0.5 <= coef[3] <= 3.0  # the velocity step comes within the episode's start
        peak.append(speed.max())
    peak = np.array(peak)
    assert np.mean(peak > 6.3) > 0.1  # beyond the figure-8's 6.3 m/s peak
    assert n == 512


def _lowest_altitudes(tracks, code):
    t = np.linspace(0.0, 40.0, 2001)
    return np.array([-trajectories.decode(c, coef).evaluate(t).position[:, 2].max()
                     for c, coef in tracks if c == code])


def test_family_min_altitude_keeps_the_helices_above_it_and_changes_nothing_else():
    """The helices of the 1-10 m size range, drawn from 4 m up, go below the ground a third of
    the time without the cap; with ``family_min_altitude=1`` every one stays at least 1 m
    high, the other draws (figure-8s, random tracks, start times) are the same, and a helix
    that was high enough anyway is the same bit for bit."""
    opts = dict(family_weights=(1.0, 1.0, 2.0), family_speed=(1.0, 8.0),
                family_acceleration=8.0, family_start_time=(0.5, 3.0), family_size=(1.0, 10.0))

    def draw(**extra):
        venv = gym.make_vec("quad_env/RandomTrack-v0", num_envs=64,
                            track_options={**opts, **extra})
        return _drawn_tracks(venv, 4)

    free, capped = draw(), draw(family_min_altitude=1.0)
    low_free = _lowest_altitudes(free, CODE_HELIX)
    low_capped = _lowest_altitudes(capped, CODE_HELIX)
    assert np.mean(low_free < 0.0) > 0.2
    assert low_capped.min() >= 1.0 - 1e-9 and np.mean(np.isclose(low_capped, 1.0)) > 0.2
    for (c0, k0), (c1, k1) in zip(free, capped):
        assert c0 == c1
        if c0 != CODE_HELIX:
            np.testing.assert_array_equal(k0, k1)
        else:
            assert k0[3] == k1[3]  # the same start time
            if -(k0[2] + k0[6]) >= 1.0:  # lowest point z0 + 2 az = c2 + az above 1 m
                np.testing.assert_array_equal(k0, k1)
    with pytest.raises(ValueError, match="family_min_altitude"):
        gym.make("quad_env/RandomTrack-v0", track_options={**opts, "family_min_altitude": 4.0})
    with pytest.raises(ValueError, match="family_min_altitude"):
        gym.make("quad_env/RandomTrack-v0", track_options={**opts, "family_min_altitude": -1.0})


def test_default_training_tracks_are_unchanged_random_smooth():
    venv = gym.make_vec("quad_env/RandomTrack-v0", num_envs=16)
    assert all(c == CODE_RANDOM_SMOOTH for c, _ in _drawn_tracks(venv, 2))


def test_curriculum_hook_changes_weights_and_aggressiveness():
    opts = dict(family_weights=(0.0, 0.0, 1.0), family_speed=(1.0, 8.0), family_size=(2.0, 8.0))
    venv = gym.make_vec("quad_env/RandomTrack-v0", num_envs=64, track_options=opts)
    fast = [trajectories.decode(c, k).evaluate(np.linspace(0, 40, 2001)).velocity
            for c, k in _drawn_tracks(venv, 2)]
    venv.unwrapped.set_curriculum(aggressiveness=0.2)
    slow = [trajectories.decode(c, k).evaluate(np.linspace(0, 40, 2001)).velocity
            for c, k in _drawn_tracks(venv, 2)]
    vmax = lambda vs: max(np.linalg.norm(v, axis=1).max() for v in vs)  # noqa: E731
    assert vmax(slow) <= (1.0 + 0.2 * 7.0) * (1 + 1e-6) < vmax(fast)
    venv.reset(seed=0)
    _, r0, *_ = venv.step(np.zeros((64, 4), np.float32))
    venv.unwrapped.set_curriculum(reward_weights={"alive": 3.0})
    _, r1, _, _, info = venv.step(np.zeros((64, 4), np.float32))
    np.testing.assert_array_equal(info["reward_terms"]["alive"], 3.0)
    with pytest.raises(ValueError, match="unknown reward weight"):
        venv.unwrapped.set_curriculum(reward_weights={"speed": 1.0})
    with pytest.raises(ValueError, match="aggressiveness"):
        venv.unwrapped.set_curriculum(aggressiveness=2.0)


def test_aggressiveness_also_scales_the_randomized_wind_and_aerodynamics():
    """The curriculum's aggressiveness ``a`` puts the upper ends of the wind speed and aero
    scale ranges at ``lo + a (hi - lo)`` (from the next episode on)."""
    venv = gym.make_vec("quad_env/RandomTrack-v0", num_envs=64, params="mambo-aero",
                        track_options={"family_weights": (1.0, 1.0, 1.0)},
                        randomize={"wind": (1.0, 9.0), "aero_scale": (0.0, 2.0),
                                   "event_probability": 0.0})
    core = venv.unwrapped._core
    venv.unwrapped.set_curriculum(aggressiveness=0.25)
    g = core.cfg
    assert g[rec.CFG_R_WIND_SPEED:rec.CFG_R_WIND_SPEED + 2].tolist() == [1.0, 3.0]
    assert g[rec.CFG_R_AERO + 1:rec.CFG_R_AERO + 3].tolist() == [0.0, 0.5]
    venv.reset(seed=0)
    mambo = np.zeros(rec.PARAM_DIM)
    from quad_env.dynamics import pack_params
    from quad_env.params import airframe

    pack_params(airframe("mambo-aero"), mambo)
    scale = core.X[:, rec.X_PRM + rec.P_CD] / mambo[rec.P_CD]
    assert scale.max() <= 0.5 and scale.max() > 0.3
    venv.unwrapped.set_curriculum(aggressiveness=1.0)
    assert g[rec.CFG_R_WIND_SPEED + 1] == 9.0 and g[rec.CFG_R_AERO + 2] == 2.0


@pytest.mark.parametrize("kwargs, match", [
    (dict(obs_options={"preview": 3}), "unknown obs option"),
    (dict(obs_options={"preview_steps": -1}), "preview_steps"),
    (dict(obs_options={"preview_steps": 2.5}), "preview_steps"),
    (dict(obs_options={"preview_dt": 0.0}), "preview_dt"),
    (dict(obs_options={"action_history": 100}), "action_history"),
    (dict(obs_options={"rate_history": -1}), "rate_history"),
    (dict(obs_options={"rate_history": 1.5}), "rate_history"),
    (dict(obs_options={"privileged": "yes"}), "privileged"),
    (dict(action_repeat=0), "action_repeat"),
    (dict(action_repeat=2.0), "action_repeat"),
    (dict(position_exp_scale=0.0), "position_exp_scale"),
    (dict(tilt_cost_angle=-0.1), "tilt_cost_angle"),
    (dict(tilt_cost_angle=math.pi), "tilt_cost_angle"),
    (dict(tilt_cost_angle=3.2), "tilt_cost_angle"),
    (dict(tilt_cost_angle=float("nan")), "tilt_cost_angle"),
    (dict(tilt_cost_stopping=1), "tilt_cost_stopping"),
    (dict(tilt_cost_stopping="yes"), "tilt_cost_stopping"),
    (dict(track_options={"family_weights": (0, 0, 0)}), "family_weights"),
    (dict(track_options={"family_speed": (3, 1)}), "family_speed"),
])
def test_bad_learning_options_raise_naming_the_argument(kwargs, match):
    with pytest.raises(ValueError, match=match):
        gym.make("quad_env/RandomTrack-v0", **kwargs)


def test_obs_options_dataclass():
    o = ObsOptions(preview_steps=2, action_history=1, privileged=True)
    assert o.extra_dim == 12 + 4 + rec.PRIVILEGED_DIM
    assert o.layout()["privileged"].stop == 50 + o.extra_dim
    rings = ObsOptions(action_history=2, rate_history=3)
    assert rings.history_dim == rings.extra_dim == 4 * 2 + 3 * 3


def test_privileged_wind_is_the_wind_info_reports():
    env = gym.make("quad_env/Hover-v0", params=QuadrotorParams.mambo(aero=True), wind="gusty",
                   obs_options=dict(privileged=True))
    L = env.unwrapped.obs_layout
    obs, info = env.reset(seed=3)
    seen = []
    for _ in range(50):
        obs, _, term, _, info = env.step(np.zeros(4, np.float32))
        np.testing.assert_allclose(obs[L["privileged_wind"]], info["wind"], rtol=1e-6, atol=1e-6)
        seen.append(np.linalg.norm(info["wind"]))
        assert not term
    assert min(seen) > 0.5  # gusty: several m/s, so the block is not trivially zero


def test_events_at_the_track_start_coincide_with_its_velocity_step():
    """``randomize={"event_at_start": p}``: a share p of the mid-flight changes happens when the
    random track leaves its start point (a family track's velocity step, coefficient 3 of its
    encoding; a random smooth track's ``start_time``), the others in ``event_time``; p = 0 is
    the previous distribution, bit for bit."""
    opts = dict(family_weights=(1.0, 1.0, 2.0), family_start_time=(0.5, 3.0), start_time=1.5)

    def events(p):
        venv = gym.make_vec("quad_env/RandomTrack-v0", num_envs=64, track_options=opts,
                            randomize={"event_probability": 1.0, "event_at_start": p,
                                       "event_time": (5.0, 16.0)})
        venv.reset(seed=7)
        X = venv.unwrapped._core.X
        nev = X[:, rec.X_NEV].astype(int)
        assert np.all(nev == 1)  # the random track scenario has no events of its own
        te = X[:, rec.X_EV + rec.EV_TIME].copy()
        code = X[:, rec.X_CODE].astype(int)
        start = np.where(code == CODE_RANDOM_SMOOTH, 1.5, X[:, rec.X_COEF + 3])
        rows = X.copy()
        venv.close()
        return te, start, code, rows

    te, start, code, _ = events(0.5)
    at_start = te == start
    assert 0.3 < at_start.mean() < 0.7
    assert np.all((te[~at_start] >= 5.0) & (te[~at_start] <= 16.0))
    assert (code[at_start] != CODE_RANDOM_SMOOTH).any() and (code[at_start] == CODE_RANDOM_SMOOTH).any()
    te1, start1, *_ = events(1.0)
    np.testing.assert_array_equal(te1, start1)
    *_, rows0 = events(0.0)
    venv = gym.make_vec("quad_env/RandomTrack-v0", num_envs=64, track_options=opts,
                        randomize={"event_probability": 1.0, "event_time": (5.0, 16.0)})
    venv.reset(seed=7)
    np.testing.assert_array_equal(venv.unwrapped._core.X, rows0)
    with pytest.raises(ValueError, match="event_at_start"):
        gym.make("quad_env/RandomTrack-v0", randomize={"event_at_start": 1.5})


def test_event_inertia_sets_the_range_of_the_inertia_that_a_mid_flight_change_draws():
    """``randomize={"event_inertia": (lo, hi)}``: a mid-flight change draws its inertia scale
    from that range (relative to the t = 0 airframe) while the initial inertia keeps ``inertia``;
    None (the default) is the ``inertia`` range, bit for bit."""
    J0 = np.diag(QuadrotorParams.mambo().inertia)

    def rows(**extra):
        venv = gym.make_vec("quad_env/RandomTrack-v0", num_envs=64,
                            randomize={"event_probability": 1.0, "inertia": (0.7, 2.0), **extra})
        venv.reset(seed=3)
        X = venv.unwrapped._core.X.copy()
        venv.close()
        return X

    X = rows(event_inertia=(40.0, 60.0))
    ev_J = X[:, rec.X_EV + rec.EV_J:rec.X_EV + rec.EV_J + 9][:, [0, 4, 8]] / J0
    init_J = X[:, rec.X_BASE + rec.B_J:rec.X_BASE + rec.B_J + 9][:, [0, 4, 8]] / J0
    # each axis in the range, up to the rigid-body cap (a principal moment at most the sum of
    # the other two), which only lowers an axis
    assert np.all(ev_J <= 60.0 * (1 + 1e-12)) and np.all(ev_J.max(axis=1) >= 40.0 * (1 - 1e-12))
    assert np.all(init_J <= 2.0 * (1 + 1e-12))
    np.testing.assert_array_equal(rows(), rows(event_inertia=(0.7, 2.0)))
    with pytest.raises(ValueError, match="event_inertia"):
        gym.make("quad_env/RandomTrack-v0", randomize={"event_inertia": (5.0, -1.0)})


@pytest.mark.parametrize("mode", ["nominal", "true"])
def test_ctbr_rate_loop_uses_the_nominal_or_the_true_inertia(mode):
    """``ctbr_inertia``: the ``ctbr`` rate loop ``tau = J K (w_c - w) + w x J w`` (``w`` the
    gyro) with the airframe's nominal inertia, or with the true one in force (after the paper's
    51x jump at 10 s here); the plant applies what ``action_to_wrench`` says (unsaturated)."""
    env = gym.make("quad_env/Hover-v0", action_type="ctbr", ctbr_inertia=mode, uncertainty="J",
                   max_episode_steps=3000)
    env.reset(seed=0)
    u = env.unwrapped
    cfg = u._core.config
    hover = u.wrench_to_action(u.nominal_params.weight, np.zeros(3))
    for _ in range(2002):  # past the jump
        _, _, term, _, info = env.step(hover)
        assert not term
    J_true = np.asarray(info["true_inertia"]).reshape(3, 3)
    assert J_true[0, 0] > 50 * u.nominal_params.inertia[0, 0]
    a = hover.copy()
    a[1] += 0.005  # a small roll-rate command: no rotor saturates
    w = u._core.X[0, rec.X_GYRO:rec.X_GYRO + 3].copy()
    f, tau = u.action_to_wrench(a)
    np.testing.assert_allclose(u.wrench_to_action(f, tau), a, atol=1e-6)  # at the same gyro
    _, _, _, _, info = env.step(a)
    assert not info["saturated"]
    np.testing.assert_allclose(info["applied_wrench"][1:], tau, rtol=1e-9, atol=1e-15)
    J = J_true if mode == "true" else u.nominal_params.inertia
    w_c = a[1:].astype(np.float64) * np.asarray(cfg.ctbr_max_rates)
    expected = J @ (np.asarray(cfg.ctbr_gains) * (w_c - w)) + np.cross(w, J @ w)
    np.testing.assert_allclose(tau, expected, rtol=1e-6, atol=1e-12)
    with pytest.raises(ValueError, match="ctbr_inertia"):
        gym.make("quad_env/Hover-v0", action_type="ctbr", ctbr_inertia="measured")


def _end_time(env, action, t_max=20.0):
    """Hold ``action`` from a seeded reset until the episode ends; (end time, info)."""
    env.reset(seed=0)
    info = {}
    for _ in range(int(round(t_max / env.unwrapped.ctrl_dt))):
        _, _, term, _, info = env.step(action)
        if term:
            return info["time"], info
    return None, info


def _reference_leaves(bound, t0=10.0, dt=0.005):
    """The first control time at which the figure-8 reference is farther than ``bound`` (m)
    from its start point (where a hovering vehicle stays)."""
    traj = trajectories.Figure8()
    t = t0 + dt * np.arange(1, 400)
    d = np.linalg.norm(traj.evaluate(t).position - traj.evaluate(0.0).position, axis=-1)
    return t[np.argmax(d > bound)]


def test_catch_up_widens_the_position_end_for_a_while_after_the_reference_start():
    """``catch_up_error`` / ``catch_up_time``: for ``catch_up_time`` after the reference leaves
    its start (the figure-8's 5.6 m/s step at 10 s) the episode ends at ``catch_up_error``
    instead of ``max_position_error``; then the plain bound is back. A hovering vehicle is left
    behind by the reference, so its episode ends when the reference is that far away."""
    def env(**kw):
        return gym.make("quad_env/Figure8-v0", max_position_error=1.0, **kw)

    plain = env()
    hover = plain.unwrapped.wrench_to_action(plain.unwrapped.nominal_params.weight, np.zeros(3))
    t_end, info = _end_time(plain, hover)
    assert info["termination"] == "out_of_bounds"
    assert t_end == pytest.approx(_reference_leaves(1.0), abs=0.006)
    wide = env(catch_up_error=5.0, catch_up_time=3.0)
    t_end, info = _end_time(wide, hover)
    assert info["termination"] == "out_of_bounds" and t_end > 10.5
    assert t_end == pytest.approx(_reference_leaves(5.0), abs=0.006)
    assert np.linalg.norm(info["position_error"]) > 5.0
    # a short window: the vehicle is still > 1 m behind when it closes, and the episode ends
    # there
    short = env(catch_up_error=20.0, catch_up_time=0.5)
    t_end, info = _end_time(short, hover)
    assert t_end == pytest.approx(10.5, abs=1e-9)
    assert 1.0 < np.linalg.norm(info["position_error"]) < 20.0
    # the observation's bound is the wider one
    L = wide.unwrapped.obs_layout
    assert np.all(wide.observation_space.high[L["position_error"]] == 5.0)
    assert np.all(plain.observation_space.high[L["position_error"]] == 1.0)


def test_catch_up_does_not_apply_to_a_reference_without_a_start():
    """Hover has no start: the same episode end as without the option."""
    fall = np.array([-1.0, 0.0, 0.0, 0.0], np.float32)
    ends = [_end_time(gym.make("quad_env/Hover-v0", max_position_error=0.5, **kw), fall)
            for kw in ({}, dict(catch_up_error=5.0, catch_up_time=30.0))]
    assert ends[0][0] is not None and ends[0][0] == ends[1][0]
    assert ends[0][1]["termination"] == ends[1][1]["termination"] == "out_of_bounds"


@pytest.mark.parametrize("kwargs, match", [
    (dict(catch_up_time=1.0), "catch_up_error"),
    (dict(catch_up_error=3.0), "catch_up_time"),
    (dict(catch_up_error=0.5, catch_up_time=1.0, max_position_error=1.0), "catch_up_error"),
    (dict(catch_up_error=3.0, catch_up_time=-1.0), "catch_up_time"),
    (dict(catch_up_error=float("nan"), catch_up_time=1.0), "catch_up_error"),
])
def test_bad_catch_up_options_raise_naming_the_argument(kwargs, match):
    with pytest.raises(ValueError, match=match):
        gym.make("quad_env/RandomTrack-v0", **kwargs)
