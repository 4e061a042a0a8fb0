"""The pose sensor: position, velocity and attitude with white noise; attitude noise is applied
on the left, ``R_meas = exp(hat(n)) R`` (a small rotation about inertial axes).
``PoseSensorConfig``, ``pose_measure_into`` (one vehicle, compiled), ``pose_measure_batch``
(N vehicles) and ``PoseSensor`` (the batched front end). Noise draws:
``rng.normal(seed, episode, step, STREAM_POSE + k + axis)`` with the ``POSE_K_*`` offsets."""

from __future__ import annotations

from dataclasses import dataclass

import numba as nb
import numpy as np

from quad_env import rng, threads, validate
from quad_env.validate import counters as _counters
from quad_env.validate import shaped as _shaped
from quad_env.records import POSE_ATTITUDE_STD, POSE_POSITION_STD, POSE_VELOCITY_STD
from quad_env.rng import STREAM_POSE
from quad_env.sensors.common import _JIT, _ArrayDataclassEq, _configs, _vec3
from quad_env.so3 import exp_into, mul_right_inplace

__all__ = ["PoseSensorConfig", "PoseSensor", "pose_measure_into", "pose_measure_batch"]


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


POSE_K_POSITION = 0  # index = rng.STREAM_POSE + k + axis
POSE_K_VELOCITY = 3
POSE_K_ATTITUDE = 6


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
        mul_right_inplace(R_out, rotation)  # R_out <- exp(hat(n)) R
    else:
        for i in range(3):
            for j in range(3):
                R_out[i, j] = rotation[i, j]


#: batched ``pose_measure_into``: (N,3), (N,3), (N,3,3), prm (N,POSE_NPARAM), uint64 (N,)
_pose_measure_serial, pose_measure_batch = threads.row_kernels(
    "pose_measure",
    "position, velocity, rotation, prm, seeds, episodes, steps, p_out, v_out, R_out",
    "pose_measure_into(position[i], velocity[i], rotation[i], prm[i], seeds[i], episodes[i], "
    "steps[i], p_out[i], v_out[i], R_out[i])", globals())


class PoseSensor:
    """Batched pose sensor (stateless).

    Args:
        num_vehicles: N >= 1.
        config: one ``PoseSensorConfig`` or a sequence of N; default exact (all std 0).
    """

    def __init__(self, num_vehicles: int, config=None):
        self.num_vehicles = validate.count("num_vehicles", num_vehicles)
        configs = _configs("config", config, self.num_vehicles, PoseSensorConfig,
                           PoseSensorConfig())
        self.configs = list(configs)
        self.params = np.ascontiguousarray(np.stack([c.pack() for c in configs]))

    def measure(self, position, velocity, rotation, seeds, episodes, steps):
        """Noisy ``(position (N,3) m, velocity (N,3) m/s, rotation (N,3,3))`` of the true ones
        (inertial NED; ``rotation`` body->inertial). ``seeds, episodes, steps``: (N,) uint64
        counters (a scalar is broadcast). Returns new float64 arrays."""
        n = self.num_vehicles
        p = _shaped("position", position, (n, 3))
        v = _shaped("velocity", velocity, (n, 3))
        R = _shaped("rotation", rotation, (n, 3, 3))
        p_out = np.empty((n, 3))
        v_out = np.empty((n, 3))
        R_out = np.empty((n, 3, 3))
        threads.kernel_for(n, _pose_measure_serial, pose_measure_batch)(
            p, v, R, self.params,
            _counters("seeds", seeds, n), _counters("episodes", episodes, n),
            _counters("steps", steps, n), p_out, v_out, R_out,
        )
        return p_out, v_out, R_out


