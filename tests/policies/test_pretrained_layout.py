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


class _Recorder:
    """A network that records what it is given."""

    def __init__(self):
        self.seen = []

    def predict(self, x, deterministic=True):
        self.seen.append(np.array(x))
        return np.tanh(x[:, :4]), None


def test_a_model_flies_an_env_with_more_entries():
    """A model trained on the base record, in an env with preview and privileged blocks too,
    is given exactly the base record's columns (picked by name)."""
    from policies.pretrained import _compose

    base = QuadrotorEnv("helix-nominal")
    wide = QuadrotorEnv("helix-nominal", obs_options={"preview_steps": 3, "privileged": True})
    meta = {"obs_layout": records.layout_fields(records.OBS_LAYOUT), "env_obs_dim": records.OBS_DIM}
    net_base, net_wide = _Recorder(), _Recorder()
    pol_base, pol_wide = _compose(meta, net_base, base, None), _compose(meta, net_wide, wide, None)
    o_base, _ = base.reset(seed=3)
    o_wide, _ = wide.reset(seed=3)
    assert o_wide.shape[0] > o_base.shape[0]
    np.testing.assert_array_equal(o_wide[:records.OBS_DIM], o_base)
    a_base, _ = pol_base.predict(o_base)
    a_wide, _ = pol_wide.predict(o_wide)
    np.testing.assert_array_equal(net_wide.seen[0], net_base.seen[0])
    np.testing.assert_array_equal(a_base, a_wide)


@pytest.mark.parametrize("name", ["ppo", "residual-ppo"])
def test_the_shipped_models_record_their_layout_and_load_in_their_env(name):
    from policies.pretrained import metadata

    meta = metadata(name)
    want = trained_layout(meta)
    assert want is not None
    env = QuadrotorEnv("helix-nominal", **(meta.get("eval_env_kwargs") or {}))
    assert records.layout_fields(env.obs_layout) == want
    pol = load_pretrained(name, env)
    obs, _ = env.reset(seed=0)
    assert pol.predict(obs)[0].shape == (4,)


def test_a_missing_entry_is_named():
    meta = {"obs_layout": [["position_error", 3], ["preview_position", 9]]}
    with pytest.raises(ValueError, match="preview_position"):
        _obs_index(meta, QuadrotorEnv("hover"), "m")
