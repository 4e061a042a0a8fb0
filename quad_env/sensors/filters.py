"""The attitude filters on SO(3): the Mahony-style complementary filter (``cf_update_into``,
batched ``cf_update_batch``, front end ``ComplementaryFilter``): gyro integration corrected by
the accelerometer's gravity direction (roll/pitch) and a heading measurement (yaw), with an
optional integral gyro-bias estimate; and the pose-corrected filter (``pose_cf_update_into``,
the environments' ``estimator="pose"``), corrected by a full measured attitude."""

from __future__ import annotations

import math

import numba as nb
import numpy as np

from quad_env import threads, validate
from quad_env.validate import shaped as _shaped
from quad_env.records import (CF_ACCEL_GAIN, CF_ACCEL_GATE, CF_BIAS_GAIN, CF_BIAS_LIMIT, CF_DT,
                              CF_GRAVITY, CF_HEADING_GAIN, CF_NPARAM)
from quad_env.sensors.common import _JIT, _scalar
from quad_env.so3 import exp_into, mul_right_inplace, orthonormalize_into

__all__ = ["ComplementaryFilter", "cf_update_into", "cf_update_batch", "pose_cf_update_into"]


@nb.njit(**_JIT)
def _rotate_right_inplace(R, p0, p1, p2, work):
    """``R <- R exp(hat(p))`` (``work``: 3x3 scratch)."""
    exp_into(p0, p1, p2, work)
    mul_right_inplace(R, work)


@nb.njit(**_JIT)
def _gyro_predict(R_hat, b_hat, gyro, dt, work):
    """The gyro step of both filters: ``R_hat <- R_hat exp(hat((gyro - b_hat) dt))``."""
    _rotate_right_inplace(R_hat, (gyro[0] - b_hat[0]) * dt, (gyro[1] - b_hat[1]) * dt,
                          (gyro[2] - b_hat[2]) * dt, work)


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
    dt, ka, kh, ki = prm[CF_DT], prm[CF_ACCEL_GAIN], prm[CF_HEADING_GAIN], prm[CF_BIAS_GAIN]
    gate, g, blim = prm[CF_ACCEL_GATE], prm[CF_GRAVITY], prm[CF_BIAS_LIMIT]

    if propagate:
        _gyro_predict(R_hat, b_hat, gyro, dt, work)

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
    dt, kp, ki, blim = prm[CF_DT], prm[CF_HEADING_GAIN], prm[CF_BIAS_GAIN], prm[CF_BIAS_LIMIT]
    if propagate:
        _gyro_predict(R_hat, b_hat, gyro, dt, work)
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


#: batched ``cf_update_into``: R_hat (N,3,3), b_hat (N,3), gyro (N,3), accel (N,3), heading
#: (N,3,3) (contents ignored when ``use_heading`` is False), fresh (N,) bool in/out (True right
#: after a reset: that vehicle skips the gyro step, then the flag clears), prm (CF_NPARAM,),
#: work (N,3,3) scratch, weight_out (N,) written with the accelerometer weights
_cf_update_serial, cf_update_batch = threads.row_kernels(
    "cf_update",
    "R_hat, b_hat, gyro, accel, heading, use_heading, fresh, prm, work, weight_out", """
    weight_out[i] = cf_update_into(R_hat[i], b_hat[i], gyro[i], accel[i], heading[i], use_heading,
                                   not fresh[i], prm, work[i])
    fresh[i] = False""", globals())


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
        self.num_vehicles = n = validate.count("num_vehicles", num_vehicles)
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
        m = validate.mask(mask, n)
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
        g = _shaped("gyro", gyro, (n, 3))
        a = _shaped("accel", accel, (n, 3))
        if heading_rotation is None:
            h, use = self._no_heading, False
        else:
            h, use = _shaped("heading_rotation", heading_rotation, (n, 3, 3)), True
        threads.kernel_for(n, _cf_update_serial, cf_update_batch)(
            self.rotation, self.gyro_bias, g, a, h, use, self.fresh, self.params, self._work,
            self.accel_weight)
        return self.rotation
