"""train.tracks.EpisodeMetrics: the smoothness metrics (action change, torque sign flips)."""

import numpy as np

from train.tracks import EpisodeMetrics


def _info(n, torque, t=0.0):
    w = np.zeros((n, 4))
    w[:, 0] = 0.5
    w[:, 1:] = torque
    return {"position_error": np.zeros((n, 3)), "time": np.full(n, t), "applied_wrench": w}


def _fly(actions, torques):
    n = actions.shape[1]
    m = EpisodeMetrics(n)
    for k, (a, tq) in enumerate(zip(actions, torques)):
        last = k == len(actions) - 1
        m.add_batch(_info(n, tq, 0.005 * k), np.zeros(n, bool), np.full(n, last), action=a)
    return m.result()


def test_a_bang_bang_limit_cycle_flips_every_period_and_a_smooth_one_never():
    steps = 40
    sign = np.where(np.arange(steps) % 2 == 0, 1.0, -1.0)
    # vehicle 0 alternates its roll and pitch torque (and its action between -1 and +1); vehicle 1
    # holds a constant action and torque; vehicle 2 ramps both slowly through zero once
    actions = np.zeros((steps, 3, 4))
    actions[:, 0, 1] = sign
    actions[:, 1, :] = 0.3
    actions[:, 2, 1] = np.linspace(-0.2, 0.2, steps)
    torques = np.zeros((steps, 3, 3))
    torques[:, 0, :2] = 1e-3 * sign[:, None]
    torques[:, 1, :2] = 2e-3
    torques[:, 2, :2] = np.linspace(-1e-3, 1e-3, steps)[:, None] + 1e-7
    r = _fly(actions, torques)
    # one of 4 action components jumps by 2 each step: mean |da| = 2/4
    np.testing.assert_allclose(r["action_change"], [0.5, 0.0, 0.4 / (steps - 1) / 4], rtol=1e-12)
    assert r["torque_flip_rate"][0] == 1.0
    assert r["torque_flip_rate"][1] == 0.0
    assert 0 < r["torque_flip_rate"][2] <= 1.0 / (steps - 1) + 1e-12


def test_the_metrics_stop_with_the_episode():
    steps = 10
    actions = np.zeros((steps, 1, 4))
    actions[5:, 0, 0] = 1.0  # changes only after the episode ended at step 3
    torques = np.full((steps, 1, 3), 1e-3)
    m = EpisodeMetrics(1)
    for k in range(steps):
        m.add_batch(_info(1, torques[k], 0.005 * k), [False], [k == 3], action=actions[k])
    r = m.result()
    assert r["action_change"][0] == 0.0 and r["torque_flip_rate"][0] == 0.0


def test_a_torque_at_round_off_level_that_changes_sign_is_not_a_flip():
    steps = 20
    sign = np.where(np.arange(steps) % 2 == 0, 1.0, -1.0)
    actions = np.zeros((steps, 2, 4))
    torques = np.zeros((steps, 2, 3))
    # vehicle 0: round-off torques of alternating sign (a controller at rest); vehicle 1: the
    # same alternation just above the floor
    torques[:, 0, :2] = 1e-12 * sign[:, None]
    torques[:, 1, :2] = 1.01 * EpisodeMetrics.FLIP_TORQUE_FLOOR * sign[:, None]
    r = _fly(actions, torques)
    assert r["torque_flip_rate"][0] == 0.0
    assert r["torque_flip_rate"][1] == 1.0


def test_a_reversal_through_a_sub_floor_torque_is_one_flip():
    big = 1e-3
    torques = np.zeros((5, 1, 3))
    torques[:, 0, :2] = np.array([big, 1e-12, -big, -big, -1e-12])[:, None]
    r = _fly(np.zeros((5, 1, 4)), torques)
    assert r["torque_flip_rate"][0] == 1.0 / 4  # one flip (+ -> -) in four steps
