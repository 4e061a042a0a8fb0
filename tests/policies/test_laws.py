"""The registry of control laws (policies.laws): lookup by name or code, clear errors for an
unknown law, and every registered law reached by the kernel's dispatch."""

from __future__ import annotations

import math

import numpy as np
import pytest

import policies
from policies import core, laws, records
from policies.gains import GeometricGains
from policies.geometric import GeometricPolicy, policy_class


def test_registered_laws_are_found_by_name_and_by_code():
    assert laws.names() == policies.names() == ["adaptive", "lee", "lee-adaptive", "logmap"]
    for law in laws.LAWS:
        assert laws.get(law.name) is law
        assert laws.get(law.code) is law
        assert laws.get(law) is law
        cls = policy_class(law.name)
        assert policies.REGISTRY[law.name] is cls and issubclass(cls, GeometricPolicy)
        assert cls.law == law.code and cls.name == law.name
        pol = policies.make(law.name)
        assert pol.packed_gains[records.GAIN_LAW] == law.code
    assert sorted(law.code for law in laws.LAWS) == list(range(len(laws.LAWS)))


@pytest.mark.parametrize("bad", ["pid", "Adaptive", "", 7, -1, 1.5, True, None])
def test_an_unknown_law_gives_a_clear_error(bad):
    msg = r"unknown control law .*registered laws .*'adaptive' \(0\)"
    with pytest.raises(ValueError, match=msg):
        laws.get(bad)
    with pytest.raises(ValueError, match="unknown control law"):
        GeometricGains.mambo().pack(bad)


def test_an_unknown_controller_name_in_make_lists_the_registered_ones():
    with pytest.raises(ValueError, match="unknown controller 'pid'; known: adaptive, lee"):
        policies.make("pid")


def test_packing_by_name_and_by_code_agree_and_carry_the_entry_flags():
    g = GeometricGains.mambo()
    for law in laws.LAWS:
        G = g.pack(law.name)
        np.testing.assert_array_equal(G, g.pack(law.code))
        assert G[records.GAIN_PROJ_THRUST] == float(law.projected_thrust)
        assert G[records.GAIN_MASS_LAW] == float(law.adapts_mass)
        assert G[records.GAIN_GM] == (g.gamma_m if law.adapts_mass else 0.0)
        assert G[records.GAIN_GJ] == (g.gamma_J if law.adapts_inertia else 0.0)
        np.testing.assert_array_equal(G[records.GAINS.slice("K_r")],
                                      (law.attitude_gain_scale * g.K_r).ravel())


def _tilted_inputs(n=1):
    inp = np.zeros((n, core.IN_DIM))
    c, s = math.cos(0.3), math.sin(0.3)
    R = np.array([[1.0, 0, 0], [0, c, -s], [0, s, c]])
    inp[:, records.CONTROLLER_INPUT.slice("rotation")] = R.ravel()
    inp[:, records.CONTROLLER_INPUT.slice("att_ref_rotation")] = np.eye(3).ravel()
    inp[:, records.CONTROLLER_INPUT.slice("body_rates")] = [0.1, -0.2, 0.05]
    return inp


def test_every_registered_law_is_reached_by_the_kernel_dispatch():
    g = GeometricGains.mambo()
    torques = {}
    for law in laws.LAWS:
        G = g.pack(law.name)
        f, tau, _ = core.controller_step(_tilted_inputs(), core.initial_state(1, G), G, 0.005)
        assert np.isfinite(f).all() and np.isfinite(tau).all(), law.name
        assert np.linalg.norm(tau) > 0, law.name
        torques[law.name] = tau[0]
    # the Lee laws have another attitude error than the log-map ones: the dispatch differs
    assert not np.allclose(torques["lee"], torques["logmap"], rtol=1e-6, atol=0)
    # a code that no law has gives a NaN torque (never a silent fallback to another law)
    G = g.pack("adaptive")
    G[records.GAIN_LAW] = len(laws.LAWS) + 5
    _, tau, _ = core.controller_step(_tilted_inputs(), core.initial_state(1, G), G, 0.005)
    assert np.isnan(tau).all()
