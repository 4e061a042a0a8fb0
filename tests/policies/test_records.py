"""The controller's records (policies.records) are declared once and agree with the
observation they are read from."""

from __future__ import annotations

import numpy as np
import pytest

from quad_env.records import OBS_LAYOUT, OBSERVATION

from policies import records
from policies.gains import GeometricGains
from policies.geometric import DEFAULT_OBS_LAYOUT


def test_the_inputs_are_the_observation_entries_by_name():
    names = records.CONTROLLER_INPUT.names
    assert names == OBSERVATION.names[:len(names)] and names[-1] == "attitude_mode"
    for name in names:
        assert records.CONTROLLER_INPUT.slice(name) == OBSERVATION.slice(name)
        assert records.IN_FIELDS[name] == (OBSERVATION.offset(name), OBSERVATION.field(name).size)
    assert records.IN_DIM == OBSERVATION.offset("attitude_mode") + 1
    assert DEFAULT_OBS_LAYOUT == OBS_LAYOUT


def test_the_packed_gains_are_filled_by_name():
    g = GeometricGains.mambo()
    G = g.pack("adaptive", 0.005)
    assert G.shape == (records.GAIN_DIM,)
    np.testing.assert_array_equal(G[records.GAINS.slice("K_p")], g.K_p.ravel())
    np.testing.assert_array_equal(G[records.GAINS.slice("velocity_gain")], (g.K_v + g.K_p).ravel())
    assert G[records.GAINS.offset("nominal_mass")] == g.nominal_mass
    assert G[records.GAINS.offset("xi_dt")] == 0.005
    phi, gam = g.augmented_error_filter(0.005)
    np.testing.assert_array_equal(G[records.GAINS.slice("xi_transition")], phi.ravel())
    np.testing.assert_array_equal(G[records.GAINS.slice("xi_input")], gam.ravel())


def test_the_state_offsets_follow_the_declaration():
    st = records.CONTROLLER_STATE
    assert records.ST_DIM == st.size
    assert (records.ST_MHAT, records.ST_JHAT, records.ST_XI, records.ST_SAT) == \
        st.offsets("m_hat", "J_hat", "xi", "bound_active_count")


def test_private_workspace_rows_are_disjoint_and_stable():
    a = records.allocate_vectors("test-unit-a", "x", "y")
    b = records.allocate_vectors("test-unit-b", "z")
    assert records.allocate_vectors("test-unit-a", "x", "y") == a
    assert not set(a) & set(b)
    lo, hi = records.V_PRIVATE, records.V_PRIVATE + records.PRIVATE_VECTOR_ROWS
    assert all(lo <= r < hi for r in a + b)
    with pytest.raises(ValueError, match="already holds"):
        records.allocate_vectors("test-unit-a", "x")
    with pytest.raises(ValueError, match="private rows"):
        too_many = [f"v{i}" for i in range(records.PRIVATE_VECTOR_ROWS)]
        records.allocate_vectors("test-unit-c", *too_many)
