"""A shipped model records the observation layout it was trained on; an env that produces that
layout among more entries still flies it (the entries are picked by name)."""

import numpy as np
import pytest

import quad_env  # noqa: F401
from quad_env import records
from quad_env.envs.quadrotor_env import QuadrotorEnv
from policies import load_pretrained
from policies.pretrained import _obs_index, trained_layout


def test_a_model_without_a_layout_record_read_the_base_record():
    assert trained_layout({"env_obs_dim": records.OBS_DIM}) == records.layout_fields(records.OBS_LAYOUT)
    assert trained_layout({"env_obs_dim": 68}) is None


def test_the_shipped_model_flies_an_env_with_more_entries():
    base = QuadrotorEnv("helix-nominal")
    wide = QuadrotorEnv("helix-nominal", obs_options={"preview_steps": 3, "privileged": True})
    pol_base = load_pretrained("ppo", base)
    pol_wide = load_pretrained("ppo", wide)
    o_base, _ = base.reset(seed=3)
    o_wide, _ = wide.reset(seed=3)
    np.testing.assert_array_equal(o_wide[:records.OBS_DIM], o_base)
    a_base, _ = pol_base.predict(o_base)
    a_wide, _ = pol_wide.predict(o_wide)
    np.testing.assert_array_equal(a_base, a_wide)


def test_a_missing_entry_is_named():
    meta = {"obs_layout": [["position_error", 3], ["preview_position", 9]]}
    with pytest.raises(ValueError, match="preview_position"):
        _obs_index(meta, QuadrotorEnv("hover"), "m")
