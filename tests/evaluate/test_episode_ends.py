"""``evaluate.episode_ends``: where training episodes end after the reference's velocity step,
checked with a vehicle that hovers where the reference starts (so its error is the distance the
reference has gone)."""

from __future__ import annotations

import numpy as np
import pytest

from evaluate.episode_ends import episode_ends, format_markdown, main, table

FIGURE8S = dict(family_weights=(0.0, 0.0, 1.0), family_speed=(1.0, 8.0),
                family_start_time=(0.5, 3.0))


class _Hover:
    """The hover thrust, no torque: the vehicle stays where it starts."""

    def __init__(self, env):
        u = env.unwrapped
        self.action = u.wrench_to_action(np.full(u.num_envs, u.nominal_params.weight),
                                         np.zeros((u.num_envs, 3)))

    def predict(self, obs, state=None):
        return self.action, state


def _ends(**kw):
    env_kwargs = {**dict(track_options=FIGURE8S, randomize=False, max_position_error=1.0), **kw}
    return episode_ends(env_kwargs, _Hover, episodes=24, seed=3, max_time=10.0)


def test_a_vehicle_left_behind_by_the_step_ends_when_the_reference_is_that_far_away():
    r = _ends()
    assert np.isfinite(r["start_time"]).all() and (r["step_speed"] > 0.5).all()
    assert r["ended"].all() and set(r["reason"]) == {"out_of_bounds"}
    after = r["end_time"] - r["start_time"]
    # 1 m at about the step speed (the reference curves and accelerates: within a factor 2)
    assert np.all(after > 0.0)
    np.testing.assert_allclose(after * r["step_speed"], 1.0, rtol=0.5)
    assert not r["heavy_jump"].any()
    # with the catch-up end (5 m for 3 s after the start) the same episodes last longer
    wide = _ends(catch_up_error=5.0, catch_up_time=3.0)
    np.testing.assert_array_equal(wide["start_time"], r["start_time"])
    assert np.all(wide["end_time"] > r["end_time"])
    # ... at the latest in the first control period (5 ms) after the window closes
    assert np.all(wide["end_time"] - wide["start_time"] <= 3.0 + 0.005 + 1e-9)


def test_the_table_splits_by_step_speed_and_light_to_heavy_jumps():
    r = _ends()
    rows = table(r)
    assert sum(row["episodes"] for row in rows) == 24
    assert all(row["ended_share"] == 1.0 for row in rows)
    slow = [row for row in rows if row["speed"][0] == 0.0]
    fast = [row for row in rows if row["speed"][0] >= 4.0]
    assert slow and fast and slow[0]["median_after_start"] > fast[-1]["median_after_start"]
    assert "| step speed (m/s) |" in format_markdown(rows, 24)
    jumps = _ends(randomize={"mass": (1.0, 1.0), "inertia": (1.0, 1.0), "event_probability": 1.0,
                             "event_jump_probability": 1.0, "event_at_start": 1.0,
                             "event_inertia": (20.0, 30.0)})
    assert jumps["heavy_jump"].all()


def test_a_folder_that_is_not_a_run_is_a_one_line_error(tmp_path, capsys):
    with pytest.raises(SystemExit) as e:
        main([str(tmp_path)])
    assert e.value.code == 2 and "not a training run folder" in capsys.readouterr().err
