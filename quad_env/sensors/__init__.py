"""Sensors and attitude estimation, batched over N vehicles and compiled (``equations.md`` s. 9).

Three pieces, each a Python class over compiled kernels plus a per-vehicle njit kernel that an
environment's own fused kernel can call:

``Imu`` / ``imu_measure_into``
    3-axis accelerometer and gyro: constant bias, band-limited white noise, bias random walk and
    saturation. The accelerometer measures specific force in the body frame,
    ``R^T (v_dot - g e3)`` (m/s^2): at rest it reads ``-g R^T e3``.
``PoseSensor`` / ``pose_measure_into``
    Position, velocity and attitude with white noise; attitude noise is applied on the left,
    ``R_meas = exp(hat(n)) R`` (a small rotation about inertial axes).
``ComplementaryFilter`` / ``cf_update_into``
    Mahony-style attitude filter on SO(3): gyro integration corrected by the accelerometer's
    gravity direction (roll/pitch) and by a heading measurement (yaw), with an optional integral
    gyro-bias estimate.

Noise model (paper footnote 7, MathWorks' Band-Limited White Noise convention): a white noise of
power ``P`` (PSD height) sampled every ``Ts`` has per-sample standard deviation
``sqrt(P / Ts)``. A bias random walk of power ``P_w`` advances once per sample,
``b_{k+1} = b_k + sqrt(P_w Ts) n_k``, so ``Var(b_k - b_0) = P_w Ts k``.

Every random draw is ``quad_env.rng.normal(seed, episode, step, STREAM_* + k)`` with a fixed
``k`` per quantity and axis (the ``IMU_K_*`` / ``POSE_K_*`` constants below), so vehicle ``i`` of
a batch of any size draws exactly what a single vehicle with the same ``(seed, episode, step)``
draws, and threads share no generator state. Draws whose standard deviation is zero are skipped
(the result is then exactly the noiseless value).

The package: ``imu`` (``ImuConfig``, ``Imu``), ``pose`` (``PoseSensorConfig``, ``PoseSensor``),
``filters`` (``ComplementaryFilter`` and the pose-corrected filter's kernel) and ``common``; every
name is importable from ``quad_env.sensors``. The batched kernels (``*_batch`` and their serial
twins) are built from one per-vehicle row function each by ``quad_env.threads.row_kernels``.

Frames and units: inertial NED, body FRD, ``R`` body->inertial, SI units, float64 throughout.
"""

from __future__ import annotations

# the public names, and the underscore names other modules import, from their new modules
# ruff: noqa: F401
from quad_env.records import (CF_ACCEL_GAIN, CF_ACCEL_GATE, CF_BIAS_GAIN, CF_BIAS_LIMIT, CF_DT,
                              CF_GRAVITY, CF_HEADING_GAIN, CF_NPARAM, IMU_ACCEL_BIAS,
                              IMU_ACCEL_RANGE, IMU_ACCEL_STD, IMU_ACCEL_WALK, IMU_GYRO_BIAS,
                              IMU_GYRO_RANGE, IMU_GYRO_STD, IMU_GYRO_WALK, IMU_NPARAM, IMU_NSTATE,
                              POSE_ATTITUDE_STD, POSE_NPARAM, POSE_POSITION_STD,
                              POSE_VELOCITY_STD)
from quad_env.sensors.common import STANDARD_GRAVITY, _ArrayDataclassEq, _scalar, _vec3
from quad_env.sensors.filters import (ComplementaryFilter, _bias_step, _cf_update_serial,
                                      _rotate_right_inplace, cf_update_batch, cf_update_into,
                                      pose_cf_update_into)
from quad_env.sensors.imu import (IMU_K_ACCEL_NOISE, IMU_K_ACCEL_WALK, IMU_K_GYRO_NOISE,
                                  IMU_K_GYRO_WALK, Imu, ImuConfig, _imu_measure_serial,
                                  imu_measure_batch, imu_measure_into)
from quad_env.sensors.pose import (POSE_K_ATTITUDE, POSE_K_POSITION, POSE_K_VELOCITY, PoseSensor,
                                   PoseSensorConfig, _pose_measure_serial, pose_measure_batch,
                                   pose_measure_into)

__all__ = [
    "STANDARD_GRAVITY",
    "ImuConfig",
    "Imu",
    "PoseSensorConfig",
    "PoseSensor",
    "ComplementaryFilter",
    "imu_measure_into",
    "imu_measure_batch",
    "pose_measure_into",
    "pose_measure_batch",
    "cf_update_into",
    "cf_update_batch",
    "pose_cf_update_into",
    "IMU_NPARAM",
    "POSE_NPARAM",
    "CF_NPARAM",
]
