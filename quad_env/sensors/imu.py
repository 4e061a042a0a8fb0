"""The IMU: a 3-axis accelerometer and gyro with constant bias, band-limited white noise, bias
random walk and saturation (``equations.md`` section 9). ``ImuConfig`` (the error model),
``imu_measure_into`` (one vehicle, compiled; the environments' kernel calls it),
``imu_measure_batch`` (N vehicles) and ``Imu`` (the batched Python front end).

The accelerometer measures specific force in the body frame, ``R^T (v_dot - g e3)`` (m/s^2): at
rest it reads ``-g R^T e3``. Noise draws: ``rng.normal(seed, episode, step, STREAM_IMU + k +
axis)`` with the ``IMU_K_*`` offsets below."""

from __future__ import annotations

import math
from dataclasses import dataclass

import numba as nb
import numpy as np

from quad_env import rng, threads, validate
from quad_env.validate import counters as _counters
from quad_env.validate import shaped as _shaped
from quad_env.records import (IMU_ACCEL_BIAS, IMU_ACCEL_RANGE, IMU_ACCEL_STD, IMU_ACCEL_WALK,
                              IMU_GYRO_BIAS, IMU_GYRO_RANGE, IMU_GYRO_STD, IMU_GYRO_WALK,
                              IMU_NPARAM, IMU_NSTATE)
from quad_env.rng import STREAM_IMU
from quad_env.sensors.common import (_JIT, STANDARD_GRAVITY, _ArrayDataclassEq, _configs,
                                     _scalar, _vec3)

__all__ = ["ImuConfig", "Imu", "imu_measure_into", "imu_measure_batch"]

# ---- noise-stream offsets k (index = rng.STREAM_IMU + k + axis) ---------------------------------
IMU_K_ACCEL_NOISE = 0
IMU_K_GYRO_NOISE = 3
IMU_K_ACCEL_WALK = 6
IMU_K_GYRO_WALK = 9


@nb.njit(inline="always", **_JIT)
def _axis(x, bias, walk, std, limit, seed, episode, step, stream):
    """One axis: ``clip(x + bias + walk + std n, -limit, limit)``, ``n`` drawn only when std > 0."""
    y = x + bias + walk
    if std > 0.0:
        y += std * rng.normal(seed, episode, step, stream)
    if y > limit:
        y = limit
    elif y < -limit:
        y = -limit
    return y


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
        accel_out[j] = _axis(specific_force[j], prm[IMU_ACCEL_BIAS + j], walk[j], prm[IMU_ACCEL_STD + j],
                             ra, seed, episode, step, STREAM_IMU + IMU_K_ACCEL_NOISE + j)
        gyro_out[j] = _axis(body_rates[j], prm[IMU_GYRO_BIAS + j], walk[3 + j], prm[IMU_GYRO_STD + j],
                            rg, seed, episode, step, STREAM_IMU + IMU_K_GYRO_NOISE + j)
    for j in range(3):
        s = prm[IMU_ACCEL_WALK + j]
        if s > 0.0:
            walk[j] += s * rng.normal(seed, episode, step, STREAM_IMU + IMU_K_ACCEL_WALK + j)
        s = prm[IMU_GYRO_WALK + j]
        if s > 0.0:
            walk[3 + j] += s * rng.normal(seed, episode, step, STREAM_IMU + IMU_K_GYRO_WALK + j)


#: batched ``imu_measure_into``: arrays (N,3), prm (N,IMU_NPARAM), walk (N,IMU_NSTATE),
#: seeds/episodes/steps uint64 (N,), outputs (N,3); vehicles independent (serial / prange)
_imu_measure_serial, imu_measure_batch = threads.row_kernels(
    "imu_measure",
    "specific_force, body_rates, prm, walk, seeds, episodes, steps, accel_out, gyro_out",
    "imu_measure_into(specific_force[i], body_rates[i], prm[i], walk[i], seeds[i], episodes[i], "
    "steps[i], accel_out[i], gyro_out[i])", globals())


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
        self.num_vehicles = validate.count("num_vehicles", num_vehicles)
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
        m = validate.mask(mask, n)
        if not self.configs:
            self.configs = list(configs)
        for i in np.flatnonzero(m):
            self.configs[i] = configs[i]
            self.params[i] = configs[i].pack(self.sample_time)

    def reset(self, mask=None) -> None:
        """Zero the bias random walk of the vehicles in ``mask`` (bool (N,), default all)."""
        self.walk_state[validate.mask(mask, self.num_vehicles)] = 0.0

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
        sf = _shaped("specific_force", specific_force, (n, 3))
        w = _shaped("body_rates", body_rates, (n, 3))
        if out is None:
            accel = np.empty((n, 3))
            gyro = np.empty((n, 3))
        else:
            accel, gyro = out
            for name, a in (("out[0]", accel), ("out[1]", gyro)):
                if (not isinstance(a, np.ndarray) or a.dtype != np.float64 or a.shape != (n, 3)
                        or not a.flags.c_contiguous):
                    raise ValueError(f"{name} must be a C-contiguous float64 ({n}, 3) array")
        threads.kernel_for(n, _imu_measure_serial, imu_measure_batch)(
            sf, w, self.params, self.walk_state,
            _counters("seeds", seeds, n), _counters("episodes", episodes, n),
            _counters("steps", steps, n), accel, gyro,
        )
        return accel, gyro


