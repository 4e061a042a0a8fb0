"""The per-vehicle sensor kernels inside a user's fused njit kernel; results independent of the
thread count."""

from __future__ import annotations

import numba as nb
import numpy as np

from quad_env import sensors as S
from quad_env.sensors import ComplementaryFilter, Imu, PoseSensor, PoseSensorConfig
from tests.quad_env.sensors.helpers import (TS, _perturb, _random_rotations, _rest_specific_force,
                                          _walk_config)


# =================================================================================================
# The per-vehicle kernels inside a user's fused njit kernel
# =================================================================================================
@nb.njit
def _fused(sf, w, p, v, R, R_hat0, imu_prm, pose_prm, cf_prm, seed, episode, steps):
    walk = np.zeros(S.IMU_NSTATE)
    acc = np.empty(3)
    gyr = np.empty(3)
    po = np.empty(3)
    vo = np.empty(3)
    Ro = np.empty((3, 3))
    R_hat = R_hat0.copy()
    b_hat = np.zeros(3)
    work = np.empty((3, 3))
    for k in range(steps):
        S.imu_measure_into(sf, w, imu_prm, walk, seed, episode, np.uint64(k), acc, gyr)
        S.pose_measure_into(p, v, R, pose_prm, seed, episode, np.uint64(k), po, vo, Ro)
        S.cf_update_into(R_hat, b_hat, gyr, acc, Ro, True, k > 0, cf_prm, work)
    return acc, gyr, po, vo, Ro, R_hat, b_hat, walk


def test_kernels_callable_from_user_njit_code():
    R = _random_rotations(1, 30, 24)
    R_hat0 = _perturb(R, 10.0, 25)
    sf = _rest_specific_force(R)
    w = np.zeros((1, 3))
    p = np.array([[1.0, 2.0, -3.0]])
    icfg = _walk_config()
    pcfg = PoseSensorConfig(0.01, 0.02, 0.003)
    seed, ep, steps = np.uint64(99), np.uint64(4), 50
    imu = Imu(1, icfg, TS)
    pose = PoseSensor(1, pcfg)
    cf = ComplementaryFilter(1, TS, bias_gain=0.1)
    cf.reset(rotation=R_hat0)
    for k in range(steps):
        a, g = imu.measure(sf, w, seed, ep, k)
        po, vo, Ro = pose.measure(p, p, R, seed, ep, k)
        cf.update(g, a, Ro)
    out = _fused(sf[0], w[0], p[0], p[0], R[0], R_hat0[0], imu.params[0], pose.params[0],
                 cf.params, seed, ep, steps)
    for x, y in zip(out, (a[0], g[0], po[0], vo[0], Ro[0], cf.rotation[0], cf.gyro_bias[0],
                          imu.walk_state[0])):
        np.testing.assert_array_equal(x, y)


def test_results_do_not_depend_on_thread_count():
    n = 33
    R = _random_rotations(n, 30, 26)
    cfg = _walk_config()
    seeds = np.arange(n, dtype=np.uint64)

    def run():
        imu = Imu(n, cfg, TS)
        pose = PoseSensor(n, PoseSensorConfig(0.1, 0.1, 0.01))
        cf = ComplementaryFilter(n, TS, bias_gain=0.1)
        cf.reset(rotation=_perturb(R, 20.0, 27))
        z = np.zeros((n, 3))
        for k in range(20):
            a, g = imu.measure(_rest_specific_force(R), z, seeds, 1, k)
            p, v, Rm = pose.measure(z, z, R, seeds, 1, k)
            cf.update(g, a, Rm)
        return a, g, p, v, Rm, cf.rotation.copy(), cf.gyro_bias.copy()

    default = run()
    old = nb.get_num_threads()
    try:
        nb.set_num_threads(1)
        single = run()
    finally:
        nb.set_num_threads(old)
    for x, y in zip(default, single):
        np.testing.assert_array_equal(x, y)
