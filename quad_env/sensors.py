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

Frames and units: inertial NED, body FRD, ``R`` body->inertial, SI units, float64 throughout.
"""

from __future__ import annotations

import dataclasses
import math
from dataclasses import dataclass

import numba as nb
import numpy as np

from quad_env import threads as _threads
from quad_env import rng
from quad_env.rng import STREAM_IMU, STREAM_POSE
from quad_env.so3 import exp_into, orthonormalize_into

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

_JIT = dict(cache=True, nogil=True, error_model="numpy")
_PJIT = dict(cache=True, nogil=True, error_model="numpy", parallel=True)
# Below this many vehicles the OpenMP thread pool costs more than it saves (and it degrades
# badly when another process holds a core): small batches run serial twins of the kernels.
PARALLEL_MIN_VEHICLES = _threads.PARALLEL_MIN_VEHICLES  # serial below (quad_env.threads)


def _parallel_or(parallel_kernel, serial_kernel, n: int):
    """The kernel to call for ``n`` vehicles (the parallel one on ``threads_for(n)`` threads)."""
    if n < PARALLEL_MIN_VEHICLES:
        return serial_kernel
    return lambda *args: _threads.run_parallel(n, parallel_kernel, *args)

STANDARD_GRAVITY = 9.80665  # m/s^2, the "g" of sensor data sheets (ranges quoted in g)

# ---- packed IMU parameters and state, float64 per vehicle (quad_env.records) ----------------------
from quad_env.records import (  # noqa: E402
    IMU_ACCEL_BIAS, IMU_ACCEL_RANGE, IMU_ACCEL_STD, IMU_ACCEL_WALK, IMU_GYRO_BIAS, IMU_GYRO_RANGE,
    IMU_GYRO_STD, IMU_GYRO_WALK, IMU_NPARAM, IMU_NSTATE,
    CF_ACCEL_GAIN, CF_ACCEL_GATE, CF_BIAS_GAIN, CF_BIAS_LIMIT, CF_DT, CF_GRAVITY, CF_HEADING_GAIN,
    CF_NPARAM, POSE_ATTITUDE_STD, POSE_NPARAM, POSE_POSITION_STD, POSE_VELOCITY_STD,
)

# ---- noise-stream offsets k (index = rng.STREAM_IMU + k + axis) ---------------------------------
IMU_K_ACCEL_NOISE = 0
IMU_K_GYRO_NOISE = 3
IMU_K_ACCEL_WALK = 6
IMU_K_GYRO_WALK = 9

POSE_K_POSITION = 0  # index = rng.STREAM_POSE + k + axis
POSE_K_VELOCITY = 3
POSE_K_ATTITUDE = 6



# ================================================================================================
# Compiled kernels
# ================================================================================================
@nb.njit(**_JIT)
def imu_measure_into(
    specific_force, body_rates, prm, walk, seed, episode, step, accel_out, gyro_out
):
    """One vehicle's IMU sample; advances its bias random walk by one period.

    Args:
        specific_force: float64 (3,), true specific force in body FRD, ``R^T (v_dot - g e3)``
            (m/s^2).
        body_rates: float64 (3,), true body rates (rad/s).
        prm: float64 (IMU_NPARAM,), from ``ImuConfig.pack(sample_time)`` (the ``IMU_*`` layout).
        walk: float64 (IMU_NSTATE,), in/out random-walk state ``[accel (m/s^2), gyro (rad/s)]``;
            zero after a reset. The sample uses the current state, then the state advances.
        seed, episode, step: uint64 counters of ``quad_env.rng``; call once per control step.
        accel_out: float64 (3,), written: measured specific force (m/s^2).
        gyro_out: float64 (3,), written: measured body rates (rad/s).

    Measurement: ``y = clip(x + bias + walk + std * n, -range, range)`` per axis, with
    ``n = rng.normal(seed, episode, step, STREAM_IMU + k + axis)``. NaN inputs stay NaN.
    """
    ra = prm[IMU_ACCEL_RANGE]
    rg = prm[IMU_GYRO_RANGE]
    for j in range(3):
        a = specific_force[j] + prm[IMU_ACCEL_BIAS + j] + walk[j]
        s = prm[IMU_ACCEL_STD + j]
        if s > 0.0:
            a += s * rng.normal(seed, episode, step, STREAM_IMU + IMU_K_ACCEL_NOISE + j)
        if a > ra:
            a = ra
        elif a < -ra:
            a = -ra
        accel_out[j] = a

        w = body_rates[j] + prm[IMU_GYRO_BIAS + j] + walk[3 + j]
        s = prm[IMU_GYRO_STD + j]
        if s > 0.0:
            w += s * rng.normal(seed, episode, step, STREAM_IMU + IMU_K_GYRO_NOISE + j)
        if w > rg:
            w = rg
        elif w < -rg:
            w = -rg
        gyro_out[j] = w
    for j in range(3):
        s = prm[IMU_ACCEL_WALK + j]
        if s > 0.0:
            walk[j] += s * rng.normal(seed, episode, step, STREAM_IMU + IMU_K_ACCEL_WALK + j)
        s = prm[IMU_GYRO_WALK + j]
        if s > 0.0:
            walk[3 + j] += s * rng.normal(seed, episode, step, STREAM_IMU + IMU_K_GYRO_WALK + j)


@nb.njit(**_PJIT)
def imu_measure_batch(
    specific_force, body_rates, prm, walk, seeds, episodes, steps, accel_out, gyro_out
):
    """Batched ``imu_measure_into``: arrays (N,3), prm (N,IMU_NPARAM), walk (N,IMU_NSTATE),
    seeds/episodes/steps uint64 (N,), outputs (N,3). Vehicles are independent (prange)."""
    for i in nb.prange(specific_force.shape[0]):
        imu_measure_into(
            specific_force[i], body_rates[i], prm[i], walk[i],
            seeds[i], episodes[i], steps[i], accel_out[i], gyro_out[i],
        )


@nb.njit(**_JIT)
def _imu_measure_serial(
    specific_force, body_rates, prm, walk, seeds, episodes, steps, accel_out, gyro_out
):
    for i in range(specific_force.shape[0]):
        imu_measure_into(
            specific_force[i], body_rates[i], prm[i], walk[i],
            seeds[i], episodes[i], steps[i], accel_out[i], gyro_out[i],
        )


@nb.njit(**_JIT)
def pose_measure_into(
    position, velocity, rotation, prm, seed, episode, step, p_out, v_out, R_out
):
    """One vehicle's pose-sensor sample.

    Args:
        position: float64 (3,), inertial NED (m). velocity: float64 (3,), inertial (m/s).
        rotation: float64 (3,3), body->inertial ``R``.
        prm: float64 (POSE_NPARAM,), from ``PoseSensorConfig.pack()``: std of position (m),
            velocity (m/s) and attitude (rad) per axis.
        seed, episode, step: uint64 counters of ``quad_env.rng``.
        p_out, v_out: float64 (3,), written. R_out: float64 (3,3), written; must not alias
            ``rotation``.

    ``p_out = p + std_p n``, ``v_out = v + std_v n``, ``R_out = exp(hat(std_R n)) R`` with
    ``n = rng.normal(seed, episode, step, STREAM_POSE + k + axis)``; with zero attitude std
    ``R_out`` is an exact copy of ``R``. No allocation.
    """
    for j in range(3):
        p = position[j]
        s = prm[POSE_POSITION_STD + j]
        if s > 0.0:
            p += s * rng.normal(seed, episode, step, STREAM_POSE + POSE_K_POSITION + j)
        p_out[j] = p
        v = velocity[j]
        s = prm[POSE_VELOCITY_STD + j]
        if s > 0.0:
            v += s * rng.normal(seed, episode, step, STREAM_POSE + POSE_K_VELOCITY + j)
        v_out[j] = v
    s0 = prm[POSE_ATTITUDE_STD]
    s1 = prm[POSE_ATTITUDE_STD + 1]
    s2 = prm[POSE_ATTITUDE_STD + 2]
    if s0 > 0.0 or s1 > 0.0 or s2 > 0.0:
        n0 = 0.0
        n1 = 0.0
        n2 = 0.0
        if s0 > 0.0:
            n0 = s0 * rng.normal(seed, episode, step, STREAM_POSE + POSE_K_ATTITUDE + 0)
        if s1 > 0.0:
            n1 = s1 * rng.normal(seed, episode, step, STREAM_POSE + POSE_K_ATTITUDE + 1)
        if s2 > 0.0:
            n2 = s2 * rng.normal(seed, episode, step, STREAM_POSE + POSE_K_ATTITUDE + 2)
        exp_into(n0, n1, n2, R_out)
        # R_out <- R_out @ rotation, row by row (row i of the product needs only row i of R_out)
        for i in range(3):
            e0 = R_out[i, 0]
            e1 = R_out[i, 1]
            e2 = R_out[i, 2]
            for j in range(3):
                R_out[i, j] = e0 * rotation[0, j] + e1 * rotation[1, j] + e2 * rotation[2, j]
    else:
        for i in range(3):
            for j in range(3):
                R_out[i, j] = rotation[i, j]


@nb.njit(**_PJIT)
def pose_measure_batch(
    position, velocity, rotation, prm, seeds, episodes, steps, p_out, v_out, R_out
):
    """Batched ``pose_measure_into``: (N,3), (N,3), (N,3,3), prm (N,POSE_NPARAM), uint64 (N,)."""
    for i in nb.prange(position.shape[0]):
        pose_measure_into(
            position[i], velocity[i], rotation[i], prm[i],
            seeds[i], episodes[i], steps[i], p_out[i], v_out[i], R_out[i],
        )


@nb.njit(**_JIT)
def _pose_measure_serial(
    position, velocity, rotation, prm, seeds, episodes, steps, p_out, v_out, R_out
):
    for i in range(position.shape[0]):
        pose_measure_into(
            position[i], velocity[i], rotation[i], prm[i],
            seeds[i], episodes[i], steps[i], p_out[i], v_out[i], R_out[i],
        )


@nb.njit(**_JIT)
def _rotate_right_inplace(R, p0, p1, p2, work):
    """``R <- R exp(hat(p))`` (``work``: 3x3 scratch)."""
    exp_into(p0, p1, p2, work)
    for i in range(3):
        r0 = R[i, 0]
        r1 = R[i, 1]
        r2 = R[i, 2]
        for j in range(3):
            R[i, j] = r0 * work[0, j] + r1 * work[1, j] + r2 * work[2, j]


@nb.njit(**_JIT)
def _bias_step(b_hat, ki, dt, e0, e1, e2, blim):
    """Integral gyro-bias update of both filters: ``b_hat -= k_i e dt``, clipped to
    ``[-blim, blim]`` per axis (no change when ``k_i`` is zero)."""
    if ki != 0.0:
        b_hat[0] -= ki * e0 * dt
        b_hat[1] -= ki * e1 * dt
        b_hat[2] -= ki * e2 * dt
        for j in range(3):
            if b_hat[j] > blim:
                b_hat[j] = blim
            elif b_hat[j] < -blim:
                b_hat[j] = -blim


@nb.njit(**_JIT)
def cf_update_into(R_hat, b_hat, gyro, accel, heading, use_heading, propagate, prm, work):
    """One complementary-filter step for one vehicle; returns the accelerometer weight in [0, 1].

    Timing: ``R_hat`` holds the estimate at the previous sample time ``t - dt``; the samples are
    taken at ``t``; on return ``R_hat`` is the estimate at ``t``. The gyro sample integrates the
    elapsed period (exact when the body rates are constant over it), then the accelerometer and
    heading at ``t`` correct the prediction. With ``propagate=False`` (the first sample after a
    reset, whose estimate already refers to ``t``) the gyro step is skipped.

    Args:
        R_hat: float64 (3,3), in/out attitude estimate (body->inertial).
        b_hat: float64 (3,), in/out gyro-bias estimate (rad/s).
        gyro: float64 (3,), measured body rates (rad/s).
        accel: float64 (3,), measured specific force in body FRD (m/s^2).
        heading: float64 (3,3), a measured attitude (e.g. the pose sensor's) whose heading is
            used; ignored unless ``use_heading``.
        use_heading: bool.
        propagate: bool, integrate the gyro (False only right after a reset).
        prm: float64 (CF_NPARAM,), ``[dt (s), k_a (rad/s), k_h (rad/s), k_i (1/s^2),
            accel_gate (m/s^2), g (m/s^2), bias_limit (rad/s)]`` (``CF_*`` indices).
        work: float64 (3,3) scratch.

    Steps (all vectors in body FRD). This is the Mahony update
    ``R_hat <- R_hat exp(hat((gyro - b_hat + k_a e_a + k_h e_h) dt))`` split into a gyro
    prediction and a correction evaluated at the predicted attitude (equal to first order in dt;
    the split makes the correction vanish exactly when the prediction agrees with the sensors):

    1. Predict: ``R_hat <- R_hat exp(hat((gyro - b_hat) dt))``.
    2. Accelerometer (roll/pitch). Measured down ``d_m = -accel/|accel|`` (at rest
       ``accel = -g R^T e3``, so ``d_m = R^T e3``); estimated down ``d_hat = R_hat^T e3``.
       Error ``e_a = w (d_m x d_hat)``: with ``R_hat_dot = R_hat hat(w_true + k_a e_a)`` the
       Lyapunov function ``1 - d_m . d_hat`` has derivative ``-k_a w |d_m x d_hat|^2 <= 0``
       (the opposite sign makes the tilt error grow to 180 deg).
       The weight ``w = max(0, 1 - | |accel| - g | / accel_gate)`` fades the correction out when
       the magnitude differs from g: during thrusted maneuvers the accelerometer sees thrust
       (and drag), not gravity. It cannot see a coordinated horizontal acceleration whose
       ``|accel|`` stays near g; the gate only limits the damage.
    3. Heading (yaw), if ``use_heading``: ``u = R_hat H^T e1`` (the measured north mapped to the
       inertial frame through the estimate) gives the heading error
       ``delta = atan2(-u_y, u_x)`` (= ``psi_meas - psi_hat`` when the tilts agree; defined at
       any vehicle attitude, no Euler singularity). Error ``e_h = delta d_hat``: a rotation about
       the inertial vertical, which leaves the tilt estimate untouched.
    4. Correct: ``R_hat <- R_hat exp(hat((k_a e_a + k_h e_h) dt))``, then one Newton step back
       onto SO(3).
    5. ``b_hat <- clip(b_hat - k_i (e_a + e_h) dt, -bias_limit, bias_limit)`` (Mahony's integral
       term; per axis the error obeys ``s^2 + k s + k_i``, critically damped at ``k_i = k^2/4``).
    """
    dt = prm[CF_DT]
    ka = prm[CF_ACCEL_GAIN]
    kh = prm[CF_HEADING_GAIN]
    ki = prm[CF_BIAS_GAIN]
    gate = prm[CF_ACCEL_GATE]
    g = prm[CF_GRAVITY]
    blim = prm[CF_BIAS_LIMIT]

    if propagate:
        _rotate_right_inplace(R_hat, (gyro[0] - b_hat[0]) * dt, (gyro[1] - b_hat[1]) * dt,
                              (gyro[2] - b_hat[2]) * dt, work)

    dh0 = R_hat[2, 0]
    dh1 = R_hat[2, 1]
    dh2 = R_hat[2, 2]
    e0 = 0.0
    e1 = 0.0
    e2 = 0.0
    c0 = 0.0
    c1 = 0.0
    c2 = 0.0
    weight = 0.0
    an = math.sqrt(accel[0] * accel[0] + accel[1] * accel[1] + accel[2] * accel[2])
    if an > 1e-9 and an < math.inf:
        dev = abs(an - g)
        if gate < math.inf:
            weight = 1.0 - dev / gate
            if weight < 0.0:
                weight = 0.0
        else:
            weight = 1.0
        if weight > 0.0:
            k = -weight / an
            m0 = k * accel[0]  # weight * d_m
            m1 = k * accel[1]
            m2 = k * accel[2]
            e0 = m1 * dh2 - m2 * dh1
            e1 = m2 * dh0 - m0 * dh2
            e2 = m0 * dh1 - m1 * dh0
            c0 = ka * e0
            c1 = ka * e1
            c2 = ka * e2
    if use_heading:
        # u = R_hat @ (H^T e1) = R_hat @ H[0, :]
        u0 = R_hat[0, 0] * heading[0, 0] + R_hat[0, 1] * heading[0, 1] + R_hat[0, 2] * heading[0, 2]
        u1 = R_hat[1, 0] * heading[0, 0] + R_hat[1, 1] * heading[0, 1] + R_hat[1, 2] * heading[0, 2]
        if u0 * u0 + u1 * u1 > 1e-12:
            delta = math.atan2(-u1, u0)
            h0 = delta * dh0
            h1 = delta * dh1
            h2 = delta * dh2
            e0 += h0
            e1 += h1
            e2 += h2
            c0 += kh * h0
            c1 += kh * h1
            c2 += kh * h2
    if c0 != 0.0 or c1 != 0.0 or c2 != 0.0:
        _rotate_right_inplace(R_hat, c0 * dt, c1 * dt, c2 * dt, work)
    orthonormalize_into(R_hat)
    _bias_step(b_hat, ki, dt, e0, e1, e2, blim)
    return weight


@nb.njit(**_JIT)
def pose_cf_update_into(R_hat, b_hat, gyro, R_meas, propagate, prm, work):
    """One step of the pose-corrected complementary filter on SO(3) for one vehicle (the
    ``estimator="pose"`` of the environments): gyro integration corrected by a full measured
    attitude (the pose sensor's), with an integral gyro-bias estimate.

    Args:
        R_hat: float64 (3,3) in/out estimate (body->inertial); b_hat: (3,) in/out bias (rad/s).
        gyro: (3,) measured body rates (rad/s). R_meas: (3,3) measured attitude.
        propagate: integrate the gyro (False right after a reset).
        prm: (CF_NPARAM,): ``CF_DT`` (s), ``CF_HEADING_GAIN`` = ``k_p`` (rad/s per rad),
            ``CF_BIAS_GAIN`` = ``k_i`` (1/s^2), ``CF_BIAS_LIMIT`` (rad/s).
        work: (3,3) scratch.

    ``R_hat <- R_hat exp(hat((gyro - b_hat) dt))``, then with the body-frame error
    ``e = vee(R_hat^T R_meas - R_meas^T R_hat) / 2`` (``= sin(theta) a`` for
    ``R_hat^T R_meas = exp(theta hat(a))``): ``R_hat <- R_hat exp(hat(k_p e dt))`` and
    ``b_hat <- b_hat - k_i e dt``. Per axis, near agreement, the attitude error ``d`` and the
    bias error obey ``d'' + k_p d' + k_i d = 0`` (critically damped at ``k_i = k_p^2/4``);
    ``V = (1 - cos theta) + |b - b_hat|^2 / (2 k_i)`` is non-increasing in continuous time.
    """
    dt = prm[CF_DT]
    kp = prm[CF_HEADING_GAIN]
    ki = prm[CF_BIAS_GAIN]
    blim = prm[CF_BIAS_LIMIT]
    if propagate:
        _rotate_right_inplace(R_hat, (gyro[0] - b_hat[0]) * dt, (gyro[1] - b_hat[1]) * dt,
                              (gyro[2] - b_hat[2]) * dt, work)
    # E = R_hat^T R_meas
    for i in range(3):
        for j in range(3):
            work[i, j] = (R_hat[0, i] * R_meas[0, j] + R_hat[1, i] * R_meas[1, j]
                          + R_hat[2, i] * R_meas[2, j])
    e0 = 0.5 * (work[2, 1] - work[1, 2])
    e1 = 0.5 * (work[0, 2] - work[2, 0])
    e2 = 0.5 * (work[1, 0] - work[0, 1])
    _rotate_right_inplace(R_hat, kp * e0 * dt, kp * e1 * dt, kp * e2 * dt, work)
    orthonormalize_into(R_hat)
    _bias_step(b_hat, ki, dt, e0, e1, e2, blim)


@nb.njit(**_PJIT)
def cf_update_batch(R_hat, b_hat, gyro, accel, heading, use_heading, fresh, prm, work,
                    weight_out):
    """Batched ``cf_update_into``: R_hat (N,3,3), b_hat (N,3), gyro (N,3), accel (N,3),
    heading (N,3,3) (contents ignored when ``use_heading`` is False), fresh (N,) bool in/out
    (True right after a reset: that vehicle skips the gyro step, then the flag clears),
    prm (CF_NPARAM,), work (N,3,3) scratch, weight_out (N,) written with the accelerometer
    weights."""
    for i in nb.prange(R_hat.shape[0]):
        weight_out[i] = cf_update_into(
            R_hat[i], b_hat[i], gyro[i], accel[i], heading[i], use_heading, not fresh[i], prm,
            work[i],
        )
        fresh[i] = False


@nb.njit(**_JIT)
def _cf_update_serial(R_hat, b_hat, gyro, accel, heading, use_heading, fresh, prm, work,
                      weight_out):
    for i in range(R_hat.shape[0]):
        weight_out[i] = cf_update_into(
            R_hat[i], b_hat[i], gyro[i], accel[i], heading[i], use_heading, not fresh[i], prm,
            work[i],
        )
        fresh[i] = False


# ================================================================================================
# Configuration
# ================================================================================================
def _vec3(name: str, value, *, nonnegative: bool = False, positive: bool = False,
          allow_inf: bool = False) -> np.ndarray:
    """``value`` (scalar or 3 values) as a read-only float64 (3,) array, or ``ValueError``."""
    try:
        a = np.array(value, dtype=np.float64, copy=True)
    except (TypeError, ValueError):
        raise ValueError(f"{name} must be a number or 3 numbers, got {value!r}") from None
    if a.ndim == 0:
        a = np.full(3, float(a))
    if a.shape != (3,):
        raise ValueError(f"{name} must be a number or 3 numbers, got shape {a.shape}")
    if np.any(np.isnan(a)) or (not allow_inf and not np.all(np.isfinite(a))):
        raise ValueError(f"{name} must be finite, got {value!r}")
    if nonnegative and np.any(a < 0):
        raise ValueError(f"{name} must be >= 0, got {value!r}")
    if positive and np.any(a <= 0):
        raise ValueError(f"{name} must be > 0, got {value!r}")
    a.setflags(write=False)
    return a


def _scalar(name: str, value, *, positive: bool = False, nonnegative: bool = False,
            allow_inf: bool = False) -> float:
    if isinstance(value, bool) or not isinstance(value, (int, float, np.integer, np.floating)):
        raise ValueError(f"{name} must be a number, got {value!r}")
    v = float(value)
    if math.isnan(v) or (not allow_inf and math.isinf(v)):
        raise ValueError(f"{name} must be finite, got {value!r}")
    if positive and v <= 0:
        raise ValueError(f"{name} must be > 0, got {value!r}")
    if nonnegative and v < 0:
        raise ValueError(f"{name} must be >= 0, got {value!r}")
    return v


class _ArrayDataclassEq:
    """``__eq__`` for frozen dataclasses holding numpy arrays."""

    def __eq__(self, other: object) -> bool:
        if type(other) is not type(self):
            return NotImplemented
        for f in dataclasses.fields(self):  # type: ignore[arg-type]
            a, b = getattr(self, f.name), getattr(other, f.name)
            if isinstance(a, np.ndarray) or isinstance(b, np.ndarray):
                if not np.array_equal(a, b):
                    return False
            elif a != b:
                return False
        return True

    __hash__ = None  # type: ignore[assignment]

    def replace(self, **changes):
        """A copy with some fields changed (validated again)."""
        return dataclasses.replace(self, **changes)  # type: ignore[type-var]


@dataclass(frozen=True, eq=False)
class ImuConfig(_ArrayDataclassEq):
    """3-axis IMU error model. Validated at construction (``ValueError`` naming the field).

    Vector fields take 3 values (body x, y, z) or one value for all axes; they are stored as
    read-only float64 (3,) arrays.

    Attributes:
        accel_bias: constant accelerometer bias (m/s^2).
        gyro_bias: constant gyro bias (rad/s).
        accel_noise_psd: accelerometer white-noise power, PSD height ((m/s^2)^2/Hz), >= 0;
            per-sample std ``sqrt(psd / Ts)``.
        gyro_noise_psd: gyro white-noise power ((rad/s)^2/Hz), >= 0.
        accel_bias_walk_psd: accelerometer bias random-walk power ((m/s^2)^2/s = (m/s^2)^2 Hz),
            >= 0; each sample the bias moves by ``sqrt(psd * Ts) n``.
        gyro_bias_walk_psd: gyro bias random-walk power ((rad/s)^2/s), >= 0.
        accel_range: accelerometer saturation (m/s^2), > 0 or inf; default 16 g.
        gyro_range: gyro saturation (rad/s), > 0 or inf; default 2000 deg/s.
    """

    accel_bias: np.ndarray = 0.0  # type: ignore[assignment]
    gyro_bias: np.ndarray = 0.0  # type: ignore[assignment]
    accel_noise_psd: np.ndarray = 0.0  # type: ignore[assignment]
    gyro_noise_psd: np.ndarray = 0.0  # type: ignore[assignment]
    accel_bias_walk_psd: np.ndarray = 0.0  # type: ignore[assignment]
    gyro_bias_walk_psd: np.ndarray = 0.0  # type: ignore[assignment]
    accel_range: float = 16.0 * STANDARD_GRAVITY
    gyro_range: float = math.radians(2000.0)

    def __post_init__(self) -> None:
        set_ = lambda k, v: object.__setattr__(self, k, v)  # noqa: E731 (frozen dataclass)
        set_("accel_bias", _vec3("accel_bias", self.accel_bias))
        set_("gyro_bias", _vec3("gyro_bias", self.gyro_bias))
        for name in ("accel_noise_psd", "gyro_noise_psd", "accel_bias_walk_psd",
                     "gyro_bias_walk_psd"):
            set_(name, _vec3(name, getattr(self, name), nonnegative=True))
        set_("accel_range", _scalar("accel_range", self.accel_range, positive=True, allow_inf=True))
        set_("gyro_range", _scalar("gyro_range", self.gyro_range, positive=True, allow_inf=True))

    @classmethod
    def paper(cls, **overrides) -> "ImuConfig":
        """The paper's IMU (footnote 7; ``equations.md`` section 9), default saturation."""
        values = dict(
            accel_bias=(0.0900, -0.0600, 0.3370),
            gyro_bias=(-0.0095, -0.0075, 0.0015),
            accel_noise_psd=(0.2183e-3, 0.1864e-3, 0.3725e-3),
            gyro_noise_psd=(0.0, 0.0, 0.0),
        )
        values.update(overrides)
        return cls(**values)

    @classmethod
    def ideal(cls) -> "ImuConfig":
        """A perfect IMU: no bias, no noise, no random walk, no saturation (ranges inf)."""
        return cls(accel_range=math.inf, gyro_range=math.inf)

    def accel_noise_std(self, sample_time: float) -> np.ndarray:
        """Per-sample accelerometer white-noise std ``sqrt(psd / Ts)`` (m/s^2), (3,)."""
        ts = _scalar("sample_time", sample_time, positive=True)
        return np.sqrt(self.accel_noise_psd / ts)

    def gyro_noise_std(self, sample_time: float) -> np.ndarray:
        """Per-sample gyro white-noise std ``sqrt(psd / Ts)`` (rad/s), (3,)."""
        ts = _scalar("sample_time", sample_time, positive=True)
        return np.sqrt(self.gyro_noise_psd / ts)

    def pack(self, sample_time: float) -> np.ndarray:
        """float64 (IMU_NPARAM,) parameter row for the kernels (the ``IMU_*`` layout)."""
        ts = _scalar("sample_time", sample_time, positive=True)
        p = np.empty(IMU_NPARAM)
        p[IMU_ACCEL_BIAS:IMU_ACCEL_BIAS + 3] = self.accel_bias
        p[IMU_GYRO_BIAS:IMU_GYRO_BIAS + 3] = self.gyro_bias
        p[IMU_ACCEL_STD:IMU_ACCEL_STD + 3] = np.sqrt(self.accel_noise_psd / ts)
        p[IMU_GYRO_STD:IMU_GYRO_STD + 3] = np.sqrt(self.gyro_noise_psd / ts)
        p[IMU_ACCEL_WALK:IMU_ACCEL_WALK + 3] = np.sqrt(self.accel_bias_walk_psd * ts)
        p[IMU_GYRO_WALK:IMU_GYRO_WALK + 3] = np.sqrt(self.gyro_bias_walk_psd * ts)
        p[IMU_ACCEL_RANGE] = self.accel_range
        p[IMU_GYRO_RANGE] = self.gyro_range
        return p


@dataclass(frozen=True, eq=False)
class PoseSensorConfig(_ArrayDataclassEq):
    """Pose-sensor (motion capture / GNSS+compass style) white-noise model. Validated
    (``ValueError`` naming the field); each field is one value or 3 values (per inertial axis),
    stored as read-only float64 (3,) arrays, all >= 0 (default 0 = exact).

    Attributes:
        position_noise_std: per-sample position noise std (m).
        velocity_noise_std: per-sample velocity noise std (m/s).
        attitude_noise_std: per-sample attitude noise std (rad), applied as
            ``exp(hat(n)) R`` (rotation about the inertial axes).
    """

    position_noise_std: np.ndarray = 0.0  # type: ignore[assignment]
    velocity_noise_std: np.ndarray = 0.0  # type: ignore[assignment]
    attitude_noise_std: np.ndarray = 0.0  # type: ignore[assignment]

    def __post_init__(self) -> None:
        for name in ("position_noise_std", "velocity_noise_std", "attitude_noise_std"):
            object.__setattr__(self, name, _vec3(name, getattr(self, name), nonnegative=True))

    def pack(self) -> np.ndarray:
        """float64 (POSE_NPARAM,) parameter row for the kernels (the ``POSE_*`` layout)."""
        return np.concatenate(
            [self.position_noise_std, self.velocity_noise_std, self.attitude_noise_std]
        )


# ================================================================================================
# Batched Python front ends
# ================================================================================================
def _num_vehicles(n) -> int:
    if isinstance(n, bool) or not isinstance(n, (int, np.integer)) or n < 1:
        raise ValueError(f"num_vehicles must be an integer >= 1, got {n!r}")
    return int(n)


def _configs(name: str, config, n: int, cls, default):
    if config is None:
        config = default
    if isinstance(config, cls):
        return [config] * n
    try:
        configs = list(config)
    except TypeError:
        raise ValueError(f"{name} must be a {cls.__name__} or a sequence of {n}") from None
    if len(configs) != n or not all(isinstance(c, cls) for c in configs):
        raise ValueError(f"{name} must be a {cls.__name__} or a sequence of {n} of them")
    return configs


def _f64(name: str, x, shape: tuple) -> np.ndarray:
    a = np.ascontiguousarray(x, dtype=np.float64)
    if a.shape != shape:
        raise ValueError(f"{name} must have shape {shape}, got {a.shape}")
    return a


def _u64(name: str, x, n: int) -> np.ndarray:
    a = np.asarray(x)
    if a.dtype != np.uint64:
        if a.dtype.kind not in "iu" or (a.size and a.min() < 0):
            raise ValueError(f"{name} must hold integers >= 0, got dtype {a.dtype}")
        a = a.astype(np.uint64)
    if a.ndim == 0:
        a = np.full(n, a, dtype=np.uint64)
    if a.shape != (n,):
        raise ValueError(f"{name} must have shape ({n},), got {a.shape}")
    return np.ascontiguousarray(a)


def _mask(mask, n: int) -> np.ndarray:
    if mask is None:
        return np.ones(n, dtype=bool)
    m = np.asarray(mask)
    if m.dtype != np.bool_ or m.shape != (n,):
        raise ValueError(f"mask must be a bool array of shape ({n},), got {m.dtype} {m.shape}")
    return m


class Imu:
    """Batched IMU for ``num_vehicles`` vehicles sampled every ``sample_time`` seconds.

    Args:
        num_vehicles: N >= 1.
        config: one ``ImuConfig`` for all vehicles, or a sequence of N (per-vehicle biases, for
            domain randomization). Default ``ImuConfig.ideal()``.
        sample_time: ``Ts`` (s), the control period; sets the per-sample noise std.

    Attributes:
        params: float64 (N, IMU_NPARAM) packed parameters (kernel input).
        walk_state: float64 (N, 6) bias random-walk offsets ``[accel (m/s^2), gyro (rad/s)]``,
            added to the constant biases; zeroed by ``reset``.
    """

    def __init__(self, num_vehicles: int, config=None, sample_time: float = 0.005):
        self.num_vehicles = _num_vehicles(num_vehicles)
        self.sample_time = _scalar("sample_time", sample_time, positive=True)
        self.params = np.empty((self.num_vehicles, IMU_NPARAM))
        self.walk_state = np.zeros((self.num_vehicles, IMU_NSTATE))
        self.configs: list[ImuConfig] = []
        self.set_config(config)

    def set_config(self, config, mask=None) -> None:
        """Replace the configuration of the vehicles in ``mask`` (bool (N,), default all) by
        ``config`` (one ``ImuConfig`` or a sequence of N, of which the masked ones are used).
        The random-walk state is kept."""
        n = self.num_vehicles
        configs = _configs("config", config, n, ImuConfig, ImuConfig.ideal())
        m = _mask(mask, n)
        if not self.configs:
            self.configs = list(configs)
        for i in np.flatnonzero(m):
            self.configs[i] = configs[i]
            self.params[i] = configs[i].pack(self.sample_time)

    def reset(self, mask=None) -> None:
        """Zero the bias random walk of the vehicles in ``mask`` (bool (N,), default all)."""
        self.walk_state[_mask(mask, self.num_vehicles)] = 0.0

    def measure(self, specific_force, body_rates, seeds, episodes, steps, out=None):
        """Sample the IMU of every vehicle and advance the random walks by one period.

        Args:
            specific_force: (N, 3) true specific force in body FRD, ``R^T (v_dot - g e3)``
                (m/s^2); the plant reports it as ``StepOutput.specific_force``.
            body_rates: (N, 3) true body rates (rad/s).
            seeds, episodes, steps: (N,) non-negative integers (uint64), the ``quad_env.rng``
                counters; a scalar is broadcast.
            out: optional ``(accel, gyro)`` float64 (N, 3) C-contiguous arrays to write into.

        Returns:
            ``(accel, gyro)``: float64 (N, 3) measured specific force (m/s^2) and body rates
            (rad/s).
        """
        n = self.num_vehicles
        sf = _f64("specific_force", specific_force, (n, 3))
        w = _f64("body_rates", body_rates, (n, 3))
        if out is None:
            accel = np.empty((n, 3))
            gyro = np.empty((n, 3))
        else:
            accel, gyro = out
            for name, a in (("out[0]", accel), ("out[1]", gyro)):
                if (not isinstance(a, np.ndarray) or a.dtype != np.float64 or a.shape != (n, 3)
                        or not a.flags.c_contiguous):
                    raise ValueError(f"{name} must be a C-contiguous float64 ({n}, 3) array")
        kernel = _parallel_or(imu_measure_batch, _imu_measure_serial, n)
        kernel(
            sf, w, self.params, self.walk_state,
            _u64("seeds", seeds, n), _u64("episodes", episodes, n), _u64("steps", steps, n),
            accel, gyro,
        )
        return accel, gyro


class PoseSensor:
    """Batched pose sensor (stateless).

    Args:
        num_vehicles: N >= 1.
        config: one ``PoseSensorConfig`` or a sequence of N; default exact (all std 0).
    """

    def __init__(self, num_vehicles: int, config=None):
        self.num_vehicles = _num_vehicles(num_vehicles)
        configs = _configs("config", config, self.num_vehicles, PoseSensorConfig,
                           PoseSensorConfig())
        self.configs = list(configs)
        self.params = np.ascontiguousarray(np.stack([c.pack() for c in configs]))

    def measure(self, position, velocity, rotation, seeds, episodes, steps):
        """Noisy ``(position (N,3) m, velocity (N,3) m/s, rotation (N,3,3))`` of the true ones
        (inertial NED; ``rotation`` body->inertial). ``seeds, episodes, steps``: (N,) uint64
        counters (a scalar is broadcast). Returns new float64 arrays."""
        n = self.num_vehicles
        p = _f64("position", position, (n, 3))
        v = _f64("velocity", velocity, (n, 3))
        R = _f64("rotation", rotation, (n, 3, 3))
        p_out = np.empty((n, 3))
        v_out = np.empty((n, 3))
        R_out = np.empty((n, 3, 3))
        kernel = _parallel_or(pose_measure_batch, _pose_measure_serial, n)
        kernel(
            p, v, R, self.params,
            _u64("seeds", seeds, n), _u64("episodes", episodes, n), _u64("steps", steps, n),
            p_out, v_out, R_out,
        )
        return p_out, v_out, R_out


class ComplementaryFilter:
    """Batched Mahony-style complementary attitude filter (see ``cf_update_into`` for the math).

    Args:
        num_vehicles: N >= 1.
        dt: update period (s), normally the control period.
        accel_gain: ``k_a`` (rad/s), >= 0: roll/pitch correction rate per rad of tilt error;
            the tilt error decays with time constant ``1/(k_a w)`` (w the accelerometer weight).
        heading_gain: ``k_h`` (rad/s), >= 0: yaw correction rate per rad of heading error
            (used only when ``update`` gets a heading).
        bias_gain: ``k_i`` (1/s^2), >= 0: integral gain of the gyro-bias estimate (rad/s of bias
            per s per rad of error); 0 disables it. Keep ``k_i <= k^2/4`` (``k`` = ``k_a`` or
            ``k_h``) for a non-oscillating bias loop. The yaw-axis bias is only observable with a
            heading.
        accel_gate: (m/s^2) > 0 or inf: the accelerometer weight is
            ``max(0, 1 - | |accel| - g | / accel_gate)``; inf never fades it.
        gravity: g (m/s^2) > 0, the value of ``|accel|`` at rest.
        bias_limit: (rad/s) > 0 or inf, per-axis clamp of the bias estimate (anti wind-up).

    Steady state at rest with constant IMU biases (small angles): the estimated down vector aligns
    with the biased accelerometer, a tilt error of about ``|b_a,xy| / g`` (0.63 deg for the
    paper's IMU), plus, without bias estimation, ``|b_g,perp| / (k_a w)`` from the gyro bias
    perpendicular to the vertical (0.8 deg for the paper's IMU with ``k_a = 1 rad/s``); with
    ``bias_gain > 0`` the latter goes to zero.

    Attributes:
        rotation: float64 (N, 3, 3) estimate ``R_hat`` (body->inertial), updated in place.
        gyro_bias: float64 (N, 3) bias estimate (rad/s), updated in place.
        accel_weight: float64 (N,) accelerometer weights of the last update.
        fresh: bool (N,), True from a reset until that vehicle's next update.
        params: float64 (CF_NPARAM,) packed gains (kernel input).

    Timing: call ``update`` once per period with that period's samples; the returned estimate
    refers to the samples' time. ``reset(rotation=R0)`` sets the estimate at the time of the next
    sample, so the first update after a reset only applies the corrections (no gyro step); from
    then on each update integrates the gyro over the elapsed ``dt`` and corrects.
    """

    def __init__(self, num_vehicles: int, dt: float, accel_gain: float = 1.0,
                 heading_gain: float = 0.5, bias_gain: float = 0.0, accel_gate: float = 2.0,
                 gravity: float = 9.8, bias_limit: float = math.inf):
        self.num_vehicles = n = _num_vehicles(num_vehicles)
        self.params = np.empty(CF_NPARAM)
        self.params[CF_DT] = _scalar("dt", dt, positive=True)
        self.params[CF_ACCEL_GAIN] = _scalar("accel_gain", accel_gain, nonnegative=True)
        self.params[CF_HEADING_GAIN] = _scalar("heading_gain", heading_gain, nonnegative=True)
        self.params[CF_BIAS_GAIN] = _scalar("bias_gain", bias_gain, nonnegative=True)
        self.params[CF_ACCEL_GATE] = _scalar("accel_gate", accel_gate, positive=True,
                                             allow_inf=True)
        self.params[CF_GRAVITY] = _scalar("gravity", gravity, positive=True)
        self.params[CF_BIAS_LIMIT] = _scalar("bias_limit", bias_limit, positive=True,
                                             allow_inf=True)
        self.rotation = np.zeros((n, 3, 3))
        self.rotation[:] = np.eye(3)
        self.gyro_bias = np.zeros((n, 3))
        self.accel_weight = np.zeros(n)
        self.fresh = np.ones(n, dtype=bool)
        self._work = np.zeros((n, 3, 3))
        self._no_heading = np.zeros((n, 3, 3))  # placeholder heading input, never read

    @property
    def dt(self) -> float:
        return float(self.params[CF_DT])

    def reset(self, mask=None, rotation=None, gyro_bias=None) -> None:
        """Re-initialize the vehicles in ``mask`` (bool (N,), default all).

        Args:
            rotation: (3,3) or (N,3,3) initial estimate (rotation matrices; the masked rows are
                used); default identity.
            gyro_bias: (3,) or (N,3) initial bias estimate (rad/s); default 0.
        """
        n = self.num_vehicles
        m = _mask(mask, n)
        if rotation is None:
            R = np.broadcast_to(np.eye(3), (n, 3, 3))
        else:
            R = np.broadcast_to(np.asarray(rotation, dtype=np.float64), (n, 3, 3)) \
                if np.ndim(rotation) in (2, 3) else None
            if R is None:
                raise ValueError(f"rotation must have shape (3, 3) or ({n}, 3, 3)")
            Rm = R[m]
            err = np.abs(np.einsum("nki,nkj->nij", Rm, Rm) - np.eye(3)).max(initial=0.0)
            if not np.all(np.isfinite(Rm)) or err > 1e-6 or np.any(np.linalg.det(Rm) <= 0):
                raise ValueError("rotation must hold rotation matrices (orthonormal, det +1)")
        b = np.zeros((n, 3)) if gyro_bias is None else \
            np.broadcast_to(np.asarray(gyro_bias, dtype=np.float64), (n, 3))
        self.rotation[m] = R[m]
        self.gyro_bias[m] = b[m]
        self.accel_weight[m] = 0.0
        self.fresh[m] = True

    def update(self, gyro, accel, heading_rotation=None) -> np.ndarray:
        """One filter step for every vehicle.

        Args:
            gyro: (N, 3) measured body rates (rad/s).
            accel: (N, 3) measured specific force, body FRD (m/s^2).
            heading_rotation: (N, 3, 3) measured attitudes whose heading corrects yaw (e.g. the
                pose sensor's rotation), or None for no heading correction.

        Returns:
            ``self.rotation``, the (N, 3, 3) estimate at the samples' time, updated in place
            (copy it to keep it).
        """
        n = self.num_vehicles
        g = _f64("gyro", gyro, (n, 3))
        a = _f64("accel", accel, (n, 3))
        if heading_rotation is None:
            h, use = self._no_heading, False
        else:
            h, use = _f64("heading_rotation", heading_rotation, (n, 3, 3)), True
        kernel = _parallel_or(cf_update_batch, _cf_update_serial, n)
        kernel(self.rotation, self.gyro_bias, g, a, h, use, self.fresh, self.params,
               self._work, self.accel_weight)
        return self.rotation
