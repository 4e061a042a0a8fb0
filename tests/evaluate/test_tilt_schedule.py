"""``evaluate.tilt_schedule``: the shipped controller flown with a tilt limit picked per step."""

from __future__ import annotations

import math

import pytest

from evaluate.acceptance import fly_vec
import numpy as np

from evaluate.tilt_schedule import ErrorGated, Fixed, fly_schedule

SEEDS = 2


def test_the_shipped_tilt_flies_exactly_the_shipped_controller():
    # (the 30 deg schedule builds its own controller from the airframe: the same configuration)
    got = fly_schedule(Fixed(30), seeds=SEEDS)
    ref = fly_vec("quad_env/Figure8-v0", SEEDS, 0, scenario="figure8-uncertain", imu=False)
    assert got["crashes"] == ref["crashes"] == 0
    assert got["mse_total_mean"] == ref["mse_total_mean"]


def test_an_error_gate_that_never_or_always_opens_is_its_low_or_high_tilt():
    low = fly_schedule(Fixed(30), seeds=SEEDS)["mse_total_mean"]
    high = fly_schedule(Fixed(35), seeds=SEEDS)["mse_total_mean"]
    assert low != high  # the tilt limit is active on this track
    assert fly_schedule(ErrorGated(35, 30, math.inf), seeds=SEEDS)["mse_total_mean"] == low
    assert fly_schedule(ErrorGated(35, 30, -1.0), seeds=SEEDS)["mse_total_mean"] == high


class _PerRow:
    """Vehicle 0 at 30 deg, vehicle 1 at 35 deg, throughout."""

    def tilts(self):
        return (30.0, 35.0)

    def __call__(self, position_error):
        return np.array([30.0, 35.0])


def test_each_vehicle_flies_the_tilt_the_schedule_gives_it():
    # the state rows of each vehicle go to its own tilt's controller and come back
    mixed = fly_schedule(_PerRow(), seeds=SEEDS)["mse_total"]
    assert mixed[0] == fly_schedule(Fixed(30), seeds=SEEDS)["mse_total"][0]
    assert mixed[1] == fly_schedule(Fixed(35), seeds=SEEDS)["mse_total"][1]


def test_a_schedule_outside_its_declared_tilts_is_refused():
    class Liar(_PerRow):
        def tilts(self):
            return (30.0,)

    with pytest.raises(ValueError, match="tilts"):
        fly_schedule(Liar(), seeds=SEEDS)


@pytest.mark.parametrize("deg", [0.0, -5.0, 95.0])
def test_impossible_tilts_are_refused(deg):
    with pytest.raises(ValueError, match="tilts"):
        fly_schedule(Fixed(deg), seeds=1)
    with pytest.raises(ValueError, match="seeds"):
        fly_schedule(Fixed(30), seeds=0)
