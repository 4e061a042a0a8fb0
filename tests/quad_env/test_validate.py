"""quad_env.validate: the one family of argument checks (a bad value is a ValueError naming the
argument, never a silent NaN)."""

from __future__ import annotations

import math

import numpy as np
import pytest

from quad_env import validate


def test_number_accepts_real_numbers_and_checks_bounds_and_signs():
    assert validate.number("x", 3) == 3.0 and isinstance(validate.number("x", 3), float)
    assert validate.number("x", np.float32(0.5)) == 0.5
    assert validate.number("x", 0.0, nonnegative=True) == 0.0
    assert validate.number("x", math.inf, allow_inf=True) == math.inf
    assert validate.number("x", 2.0, lo=2.0, hi=2.0) == 2.0
    for value, kw in [(True, {}), ("1.0", {}), (None, {}), (np.zeros(1), {}), (math.nan, {}),
                      (math.inf, {}), (math.nan, {"allow_inf": True}), (0.0, {"positive": True}),
                      (-1e-300, {"nonnegative": True}), (1.0, {"lo": 2.0}), (3.0, {"hi": 2.0})]:
        with pytest.raises(ValueError, match="^my_arg "):
            validate.number("my_arg", value, **kw)


def test_array_and_vector_copy_broadcast_and_check():
    src = [1.0, 2.0, 3.0]
    a = validate.vector("v", src)
    assert a.dtype == np.float64 and a.shape == (3,) and list(a) == src
    assert np.array_equal(validate.vector("v", 0.5, broadcast=True), [0.5, 0.5, 0.5])
    m = np.eye(3)
    b = validate.array("m", m, (3, 3))
    b[0, 0] = 7.0
    assert m[0, 0] == 1.0  # a copy
    assert np.array_equal(validate.vector("v", [1.0, math.inf, 0.0], allow_inf=True),
                          [1.0, math.inf, 0.0])
    for value, kw in [(0.5, {}), ([1.0, 2.0], {}), ([1.0, math.nan, 0.0], {}),
                      ([1.0, math.inf, 0.0], {}), ([1.0, -1.0, 0.0], {"nonnegative": True}),
                      ([1.0, 0.0, 1.0], {"positive": True}), ("abc", {}), (object(), {})]:
        with pytest.raises(ValueError, match="^my_vec "):
            validate.vector("my_vec", value, **kw)
    with pytest.raises(ValueError, match="^my_mat "):
        validate.array("my_mat", np.zeros((2, 3)), (3, 3))


def test_shaped_counters_count_and_mask():
    x = np.zeros((4, 3))
    assert validate.shaped("x", x, (4, 3)) is x  # no copy of a conforming array
    assert validate.shaped("x", [[1, 2, 3]], (1, 3)).dtype == np.float64
    with pytest.raises(ValueError, match="^x must have shape"):
        validate.shaped("x", x, (3, 4))
    c = validate.counters("seeds", 5, 3)
    assert c.dtype == np.uint64 and list(c) == [5, 5, 5]
    assert list(validate.counters("seeds", np.arange(3), 3)) == [0, 1, 2]
    for bad in (-1, [0, 1], np.array([0.5, 1.0, 2.0])):
        with pytest.raises(ValueError, match="^seeds "):
            validate.counters("seeds", bad, 3)
    assert validate.count("n", 2) == 2
    for bad in (0, True, 1.0, "2"):
        with pytest.raises(ValueError, match="^n must be an integer >= 1"):
            validate.count("n", bad)
    assert validate.mask(None, 2).tolist() == [True, True]
    with pytest.raises(ValueError, match="^mask "):
        validate.mask(np.array([1, 0]), 2)


def test_interval_is_an_ordered_finite_pair():
    assert validate.interval("r", (1, 2)) == (1.0, 2.0)
    assert validate.interval("r", [0.5, 0.5], positive=True) == (0.5, 0.5)
    for value, kw in [((2.0, 1.0), {}), ((0.0, 1.0), {"positive": True}), ((-1.0, 1.0), {}),
                      ((1.0, math.inf), {}), (3.0, {}), ((1.0, 2.0, 3.0), {}),
                      ((0.5, 1.0), {"lo_bound": 1.0})]:
        with pytest.raises(ValueError, match="^my_range"):
            validate.interval("my_range", value, **kw)
