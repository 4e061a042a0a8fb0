"""Validated option records of the environments: domain randomization, random tracks, optional
observation entries, the default reward weights, seed and initial-state limits."""

from __future__ import annotations

import dataclasses
import math
from dataclasses import dataclass
from typing import Mapping

import numpy as np

from quad_env import trajectories
from quad_env import records as rec
from quad_env.envs.registration import ensure_random_track_scenario
from quad_env.params import QuadrotorParams
from quad_env.validate import interval as _interval
from quad_env.validate import number as _num

__all__ = ["Randomization", "TrackOptions", "ObsOptions", "DEFAULT_REWARD_WEIGHTS", "SEED_LIMIT",
           "INITIAL_STATE_BOUNDS", "POSE_FILTER_GAIN", "check_seed"]

DEFAULT_REWARD_WEIGHTS = {
    "alive": 1.0,
    "position": 1.0,
    "velocity": 0.1,
    "attitude": 0.5,
    "smoothness": 0.05,
    "termination": 100.0,
    "position_squared": 0.0,
    "position_exp": 0.0,
    "tilt": 0.0,
}


def _from_mapping(cls, value: Mapping, what: str):
    """``cls(**value)`` for an options dataclass, with unknown keys named in the error."""
    names = {f.name for f in dataclasses.fields(cls)}
    bad = sorted(set(value) - names)
    if bad:
        raise ValueError(f"unknown {what} keys {bad}; known: {sorted(names)}")
    return cls(**value)


def _options(cls, value, arg: str, what: str):
    """An options dataclass from ``value``: None -> the defaults, an instance -> itself, a
    mapping -> ``_from_mapping``; anything else is a ``ValueError`` naming ``arg``."""
    if value is None:
        return cls()
    if isinstance(value, cls):
        return value
    if isinstance(value, Mapping):
        return _from_mapping(cls, value, what)
    raise ValueError(f"{arg} must be a dict or {cls.__name__}, got {value!r}")


#: seeds are ints in [0, SEED_LIMIT): each maps to its own 64-bit stream key (a larger int
#: would wrap onto a smaller seed's stream, so it is rejected)
SEED_LIMIT = 2**64

#: physical bounds of ``reset(options={"initial_state": ...})``, per component (SI units): far
#: beyond any quadrotor flight (10 km, about Mach 3, 160 rev/s), small enough that every
#: derived quantity (squared errors, the RK4 stages) stays finite
INITIAL_STATE_BOUNDS = {"position": 1e4, "velocity": 1e3, "body_rates": 1e3}


def check_seed(seed, name: str = "seed", span: int = 1) -> int | None:
    """``seed`` as a Python int (or None), or ``ValueError`` naming ``name`` unless it is an
    integer (not a bool) with ``0 <= seed`` and ``seed + span - 1 < 2**64`` (``span``: the
    vector env seeds sub-env i with ``seed + i``). The same rule for both environments."""
    if seed is None:
        return None
    if isinstance(seed, (bool, np.bool_)) or not isinstance(seed, (int, np.integer)):
        raise ValueError(f"{name} must be an int or None, got {seed!r}")
    s = int(seed)
    if s < 0 or s + span - 1 >= SEED_LIMIT:
        top = SEED_LIMIT - span
        extra = f" (sub-envs get {name} + i for i < {span})" if span > 1 else ""
        raise ValueError(f"{name} must lie in [0, {top}]{extra}, got {s}")
    return s


@dataclass(frozen=True)
class Randomization:
    """Per-episode domain randomization (all draws counter-based, see ``quad_env.rng``).

    Scales are relative to the scenario's airframe at t = 0 (the nominal one, which also
    scales the actions). Defaults are the training distribution of ``RandomTrack-v0``.

    Attributes:
        mass: range of the mass scale (uniform). The drawn mass is capped so that the
            thrust-to-weight ratio stays at least ``min_thrust_to_weight``.
        inertia: range of the inertia scale: a log-uniform common factor times a per-axis
            factor ``1 +- inertia_spread``, each axis clipped to the range; the result is
            diagonal (scales of the airframe's diagonal) and physically valid (each principal
            moment at most the sum of the other two).
        inertia_spread: per-axis relative jitter, in [0, 1).
        motor_constant: range of the scale of the rotor constants ``k_f`` and ``k_tau``
            (scaled together, so the allocation matrix is unchanged).
        motor_time_constant: range of the motor lag (s), uniform, >= 0 (the plant integrates
            the lag exactly, so any lag is stable, however short next to the physics step).
        min_thrust_to_weight: lower bound kept by the mass cap, > 1.
        event_probability: share of episodes with a mid-flight parameter change.
        event_time: range of its time (s).
        event_jump_probability: share of those changes that are jumps (the rest are ramps).
        ramp_duration: range of a ramp's duration (s).
        event_at_start: share of those changes placed at the start of the random track (the
            velocity step of a helix or figure-8 of the track families, the end of the hold of
            a random smooth track) instead of at a time in ``event_time``, as the paper's
            uncertain scenarios do (the 51x inertia jump at the figure-8's 5.6 m/s step); in
            [0, 1], random tracks (``track_options``) only.
        event_inertia: None (a change draws its inertia from ``inertia``) or the range of the
            inertia scale that a mid-flight change draws (log-uniform common factor with the
            same per-axis jitter, relative to the t = 0 airframe), so that training can see the
            paper's 51x jump more often than the initial range would give it.
        position_offset, velocity_offset, attitude_offset, body_rate_offset: half-widths of
            uniform perturbations of the initial state per axis (m, m/s, rad of a rotation
            vector applied on the left, rad/s).
        wind: None (the configured wind every episode) or a ``(low, high)`` range of mean wind
            speeds (m/s, >= 0): per episode a uniform speed ``W`` towards a uniform heading,
            a constant wind of ``W`` plus Dryden turbulence with ``W20 = W`` (airspeed ``W``)
            at ``wind_altitude``, replacing the configured constant and Dryden components
            (its sinusoid and gusts stay). Wind acts only on airframes with aerodynamic
            coefficients.
        wind_altitude: altitude of that turbulence (m), > 0.
        aero_scale: None (the airframe's aerodynamic coefficients every episode) or a
            ``(low, high)`` range (>= 0): per episode one uniform factor on all of them
            (``c_D``, ``k_d``, ``k_z``, ``k_h``, ``k_flap``; not the ground effect), so that
            training sees airframes from drag-free (0) to the configured set (1) and beyond.
            Acts only on airframes with aerodynamic coefficients (``params="mambo-aero"``).

    A mid-flight change draws a new mass from the same range and a new inertia from
    ``event_inertia`` (by default the same range as ``inertia``).
    """

    mass: tuple = (0.8, 1.5)
    inertia: tuple = (0.7, 60.0)
    inertia_spread: float = 0.15
    motor_constant: tuple = (0.95, 1.05)
    motor_time_constant: tuple = (0.005, 0.04)
    min_thrust_to_weight: float = 1.4
    event_probability: float = 0.5
    event_time: tuple = (2.0, 16.0)
    event_jump_probability: float = 0.5
    ramp_duration: tuple = (0.5, 3.0)
    event_at_start: float = 0.0
    event_inertia: tuple | None = None
    position_offset: float = 0.2
    velocity_offset: float = 0.2
    attitude_offset: float = 0.1
    body_rate_offset: float = 0.2
    wind: tuple | None = None
    wind_altitude: float = 5.0
    aero_scale: tuple | None = None

    def __post_init__(self) -> None:
        s = lambda k, v: object.__setattr__(self, k, v)  # noqa: E731 (frozen dataclass)
        s("mass", _interval("mass", self.mass, positive=True))
        s("inertia", _interval("inertia", self.inertia, positive=True))
        s("inertia_spread", _num("inertia_spread", self.inertia_spread, lo=0.0, hi=0.999))
        s("motor_constant", _interval("motor_constant", self.motor_constant, positive=True))
        s("motor_time_constant", _interval("motor_time_constant", self.motor_time_constant))
        s("min_thrust_to_weight", _num("min_thrust_to_weight", self.min_thrust_to_weight))
        if self.min_thrust_to_weight <= 1.0:
            raise ValueError(f"min_thrust_to_weight must be > 1 (the vehicle must be able to "
                             f"hover), got {self.min_thrust_to_weight}")
        s("event_probability", _num("event_probability", self.event_probability, lo=0.0, hi=1.0))
        s("event_time", _interval("event_time", self.event_time))
        s("event_jump_probability",
          _num("event_jump_probability", self.event_jump_probability, lo=0.0, hi=1.0))
        s("ramp_duration", _interval("ramp_duration", self.ramp_duration))
        s("event_at_start", _num("event_at_start", self.event_at_start, lo=0.0, hi=1.0))
        if self.event_inertia is not None:
            s("event_inertia", _interval("event_inertia", self.event_inertia, positive=True))
        for name in ("position_offset", "velocity_offset", "attitude_offset", "body_rate_offset"):
            s(name, _num(name, getattr(self, name), lo=0.0))
        if self.wind is not None:
            s("wind", _interval("wind", self.wind))
        s("wind_altitude", _num("wind_altitude", self.wind_altitude, positive=True))
        if self.aero_scale is not None:
            s("aero_scale", _interval("aero_scale", self.aero_scale))

    def check_airframe(self, p: QuadrotorParams) -> None:
        """ValueError when the ranges are impossible for airframe ``p``: no drawable mass keeps
        the thrust-to-weight ratio at ``min_thrust_to_weight``."""
        tw = p.max_thrust * self.motor_constant[0] / (p.mass * self.mass[0] * p.gravity)
        if tw < self.min_thrust_to_weight:
            raise ValueError(
                f"impossible randomization: at the lowest mass scale {self.mass[0]} and motor "
                f"constant scale {self.motor_constant[0]} the thrust-to-weight ratio is "
                f"{tw:.3f} < min_thrust_to_weight {self.min_thrust_to_weight}")

    @classmethod
    def from_any(cls, value) -> "Randomization | None":
        """``None``/``False`` -> None, ``True`` -> defaults, a mapping -> overrides of the
        defaults, a ``Randomization`` -> itself."""
        if value is None or value is False:
            return None
        if value is True:
            return cls()
        if isinstance(value, cls):
            return value
        if isinstance(value, Mapping):
            return _from_mapping(cls, value, "randomization")
        raise ValueError(f"randomize must be a bool, a dict or a Randomization, got {value!r}")


@dataclass(frozen=True)
class TrackOptions:
    """Random smooth tracks (``quad_env.trajectories.RandomSmooth.sample``), one per episode.

    Attributes: ``v_max`` (m/s), ``a_max`` (m/s^2), ``start_position`` (m, NED), ``yaw0`` (rad),
    ``start_time`` (s, the track holds its start point until then), ``extent`` (m per axis),
    ``omega_min``/``omega_max`` (rad/s), ``yaw_max`` (rad), ``yaw_rate_max`` (rad/s),
    ``intensity_min`` in [0, 1]. See ``RandomSmooth.sample``.

    Track families (the training distribution that covers the paper's maneuvers):
    ``family_weights`` (random smooth, helix, figure-8; default random smooth only) picks each
    episode's family. A helix or figure-8 starts at ``start_position`` at a time uniform in
    ``family_start_time`` (s) with the velocity step of its kind, has a size uniform in
    ``family_size`` (m: the helix's cross-section semi-axis, the figure-8's half-width), a
    random direction and a peak speed uniform in ``family_speed`` (m/s) unless the peak
    acceleration would exceed ``family_acceleration`` (m/s^2). The figure-8 has the paper's
    1:2 frequency ratio; the paper's exact tracks (start at 10 s, fixed coefficients) are
    never drawn. A helix descends from its start by twice its vertical semi-axis (as the paper's
    does, by 2 m): ``family_min_altitude`` (m) caps that semi-axis so that the helix stays at
    least that high; None keeps the draw as before session 13 (from 4 m up, a third of the
    helices of the 1-10 m size range then went below the ground).
    """

    v_max: float = 2.0
    a_max: float = 3.0
    start_position: tuple = (0.0, 0.0, -4.0)
    yaw0: float = 0.0
    start_time: float = 1.0
    extent: tuple = trajectories.DEFAULT_EXTENT
    omega_min: float = trajectories.DEFAULT_OMEGA_MIN
    omega_max: float = trajectories.DEFAULT_OMEGA_MAX
    yaw_max: float = trajectories.DEFAULT_YAW_MAX
    yaw_rate_max: float = trajectories.DEFAULT_YAW_RATE_MAX
    intensity_min: float = trajectories.DEFAULT_INTENSITY_MIN
    family_weights: tuple = (1.0, 0.0, 0.0)
    family_speed: tuple = (1.0, 8.0)
    family_acceleration: float = 8.0
    family_start_time: tuple = (0.5, 3.0)
    family_size: tuple = (1.0, 8.0)
    family_min_altitude: float | None = None

    def __post_init__(self) -> None:
        # RandomSmooth.sample validates its own fields; draw one to check
        self.sample(0, 0)
        s = lambda k, v: object.__setattr__(self, k, v)  # noqa: E731 (frozen dataclass)
        try:
            w = tuple(float(v) for v in self.family_weights)
        except (TypeError, ValueError):
            w = ()
        if len(w) != 3 or not all(math.isfinite(v) and v >= 0.0 for v in w) or sum(w) <= 0.0:
            raise ValueError(f"family_weights must be three non-negative weights (random smooth, "
                             f"helix, figure-8) with a positive sum, got {self.family_weights!r}")
        s("family_weights", w)
        s("family_speed", _interval("family_speed", self.family_speed, positive=True))
        s("family_acceleration", _num("family_acceleration", self.family_acceleration,
                                      positive=True))
        s("family_start_time", _interval("family_start_time", self.family_start_time))
        s("family_size", _interval("family_size", self.family_size, positive=True))
        if self.family_min_altitude is not None:
            alt = _num("family_min_altitude", self.family_min_altitude, lo=0.0)
            if alt >= -float(self.start_position[2]):
                raise ValueError(f"family_min_altitude must be below the start altitude "
                                 f"({-float(self.start_position[2])!r} m), got "
                                 f"{self.family_min_altitude!r}")
            s("family_min_altitude", alt)

    def sample(self, seed: int, episode: int) -> trajectories.RandomSmooth:
        """The track the environment flies for ``(seed, episode)``."""
        return trajectories.RandomSmooth.sample(
            seed, episode, self.v_max, self.a_max, self.start_position, yaw0=self.yaw0,
            start_time=self.start_time, extent=self.extent, omega_min=self.omega_min,
            omega_max=self.omega_max, yaw_max=self.yaw_max, yaw_rate_max=self.yaw_rate_max,
            intensity_min=self.intensity_min)

    @classmethod
    def from_any(cls, value) -> "TrackOptions":
        return _options(cls, value, "track_options", "track option")


@dataclass(frozen=True)
class ObsOptions:
    """Optional observation blocks, appended after the 50 base entries (``task.obs_layout``).

    Attributes:
        preview_steps: K future reference points: ``R^T (p_ref(t + j preview_dt) - p)`` and
            ``R^T (v_ref(t + j preview_dt) - v)``, j = 1..K, in the body frame (``R`` the
            observed attitude), 6 K floats; 0: off.
        preview_dt: spacing of the preview points (s), > 0.
        action_history: H past actions (most recent first, so its first 4 entries equal
            ``previous_action``), 4 H floats, zeros after a reset; 0: off.
        rate_history: H_w past observed body rates: the ``body_rates`` entries of the H_w
            decisions before this one, most recent first (rad/s), 3 H_w floats, zeros after a
            reset; 0: off. With ``action_history`` a memoryless actor can see the angular
            acceleration its torque gave, that is the inertia in force (DATT's adaptation from
            a state-action history); the current rates alone do not tell it.
        privileged: the privileged block (true parameters in force: ``log(m / m_nom)``,
            ``log(J_kk / J_nom_kk)``, the motor time constant (s), the time to the next parameter
            event (s, at most 30), and the wind in force (NED, m/s; zero without
            ``wind=``)), meant for the critic only (``train.policies.AsymmetricActorCriticPolicy``).
    """

    preview_steps: int = 0
    preview_dt: float = 0.1
    action_history: int = 0
    privileged: bool = False
    rate_history: int = 0

    def __post_init__(self) -> None:
        for name, hi in (("preview_steps", 64), ("action_history", 64), ("rate_history", 64)):
            v = getattr(self, name)
            if isinstance(v, bool) or not isinstance(v, (int, np.integer)) or not 0 <= v <= hi:
                raise ValueError(f"{name} must be an integer in [0, {hi}], got {v!r}")
            object.__setattr__(self, name, int(v))
        object.__setattr__(self, "preview_dt", _num("preview_dt", self.preview_dt, positive=True))
        if not isinstance(self.privileged, (bool, np.bool_)):
            raise ValueError(f"privileged must be a bool, got {self.privileged!r}")
        object.__setattr__(self, "privileged", bool(self.privileged))

    @property
    def extra_dim(self) -> int:
        """Floats after the 50 base entries."""
        return rec.optional_blocks(self.preview_steps, self.action_history, self.privileged,
                                   self.rate_history).size

    @property
    def history_dim(self) -> int:
        """Floats of the per-vehicle history rings after the fixed vehicle record (``rec.XD``)."""
        return 4 * self.action_history + 3 * self.rate_history

    def layout(self) -> dict[str, slice]:
        return rec.obs_layout(self.preview_steps, self.action_history, self.privileged,
                              self.rate_history)

    @classmethod
    def from_any(cls, value) -> "ObsOptions":
        return _options(cls, value, "obs_options", "obs option")


ensure_random_track_scenario()


#: k_p (rad/s per rad) of the pose-corrected attitude filter (``estimator="pose"``): the
#: attitude error decays at 5 rad/s, the gyro-bias estimate with k_i = k_p^2/4 (critical).
POSE_FILTER_GAIN = 5.0
