"""Scenarios: a reference, an initial state, an airframe and timed parameter changes.

The paper's experiments (``equations.md`` section 10) are registered presets::

    hover              hold (0, 0, -4) for 10 s, starting there
    flip               22 s, hover at (0, 0, -4), one turn about body y at 15 s, then (0, 0, -2)
    helix-nominal      60 s elliptical helix from 10 s, starting at rest at (0, 0, -5)
    helix-m            ... with the true mass jumping to 0.093 kg at 20 s
    helix-J            ... with the true inertia jumping to diag(0.0030, 0.0037, 0.0051) at 10 s
    helix-mJ           ... with both
    figure8-nominal    50 s figure-8 from 10 s, starting at rest at (8, 0, -4)
    figure8-uncertain  ... with both jumps, the IMU of section 9 and a 20 ms motor lag

Beyond the paper (``docs/AERODYNAMICS.md``), the Mambo with its estimated aerodynamic
coefficients (``QuadrotorParams.mambo(aero=True)``)::

    hover-wind           hover in the "gusty" wind
    helix-wind           helix-nominal in the "gusty" wind
    figure8-wind         figure8-nominal in the "gusty" wind
    hover-ground-effect  10 s hover 5 cm above the ground (p_z = 0), no wind

``get(name)`` returns a preset, ``names()`` lists them, ``register(scenario)`` adds one.
Parameter changes are ``ParamEvent`` s; ``params_at(base, events, t)`` gives the values in
force at time ``t`` (the environment applies them at control steps). The controllers are not
told about events: they start from the nominal values and must adapt.
"""

from __future__ import annotations

import dataclasses
from dataclasses import dataclass, field

import numpy as np

from quad_env.params import QuadrotorParams, validate_inertia
from quad_env.wind import Wind, wind_from_any
from quad_env.trajectories import EllipticalHelix, Figure8, Flip, Hover, Trajectory
from quad_env import validate
from quad_env.validate import number as _num

__all__ = [
    "ParamEvent",
    "Scenario",
    "UNCERTAINTY_KINDS",
    "ESTIMATORS",
    "PAPER_INERTIA_AFTER",
    "PAPER_MASS_AFTER",
    "uncertainty_events",
    "params_at",
    "get",
    "names",
    "register",
]

UNCERTAINTY_KINDS = ("none", "m", "J", "mJ")
ESTIMATORS = ("none", "complementary", "pose")

#: True inertia after the paper's jump (kg m^2), at ``PAPER_INERTIA_TIME``.
PAPER_INERTIA_AFTER = np.diag([0.0030, 0.0037, 0.0051])
PAPER_INERTIA_AFTER.setflags(write=False)
PAPER_INERTIA_TIME = 10.0
#: True mass after the paper's jump (kg), at ``PAPER_MASS_TIME``.
PAPER_MASS_AFTER = 0.093
PAPER_MASS_TIME = 20.0

_PARAM_FIELDS = ("mass", "inertia", "k_f", "k_tau", "motor_time_constant")


def _readonly(a, shape: tuple, name: str) -> np.ndarray:
    arr = validate.array(name, a, shape)
    arr.setflags(write=False)
    return arr


def _fields_equal(a, b) -> bool:
    for f in dataclasses.fields(a):
        x, y = getattr(a, f.name), getattr(b, f.name)
        if isinstance(x, np.ndarray) or isinstance(y, np.ndarray):
            if x is None or y is None or not np.array_equal(x, y):
                return False
        elif x != y:
            return False
    return True


@dataclass(frozen=True, eq=False)
class ParamEvent:
    """A change of the true plant parameters at a given time (jump or linear ramp).

    Only the fields that are not None change. From ``time`` on, each changed value moves
    linearly from the value in force just before the event to the new value over
    ``ramp_duration`` seconds (``ramp_duration = 0``: a jump at ``time``).

    Attributes:
        time: start of the change (s), >= 0.
        ramp_duration: length of the ramp (s), >= 0; 0 is a jump.
        mass: new mass (kg), > 0.
        inertia: new 3x3 body inertia (kg m^2), checked by ``params.validate_inertia``.
        k_f: new thrust coefficient (N/(rad/s)^2), > 0.
        k_tau: new drag-torque coefficient (N m/(rad/s)^2), >= 0.
        motor_time_constant: new motor lag (s), >= 0.

    Raises:
        ValueError: naming the offending field; also when the event changes nothing.
    """

    time: float
    ramp_duration: float = 0.0
    mass: float | None = None
    inertia: np.ndarray | None = None
    k_f: float | None = None
    k_tau: float | None = None
    motor_time_constant: float | None = None

    def __post_init__(self) -> None:
        s = lambda k, v: object.__setattr__(self, k, v)  # noqa: E731 (frozen dataclass)
        s("time", _num("time", self.time, lo=0.0))
        s("ramp_duration", _num("ramp_duration", self.ramp_duration, lo=0.0))
        if self.mass is not None:
            s("mass", _num("mass", self.mass, positive=True))
        if self.inertia is not None:
            J = validate_inertia(self.inertia, "inertia").copy()
            J.setflags(write=False)
            s("inertia", J)
        if self.k_f is not None:
            s("k_f", _num("k_f", self.k_f, positive=True))
        if self.k_tau is not None:
            s("k_tau", _num("k_tau", self.k_tau, lo=0.0))
        if self.motor_time_constant is not None:
            s("motor_time_constant",
              _num("motor_time_constant", self.motor_time_constant, lo=0.0))
        if not self.changes:
            raise ValueError(f"ParamEvent at {self.time} s changes nothing: set one of "
                             f"{', '.join(_PARAM_FIELDS)}")

    @property
    def changes(self) -> dict:
        """The parameter names this event sets, with their target values."""
        return {k: getattr(self, k) for k in _PARAM_FIELDS if getattr(self, k) is not None}

    @property
    def end_time(self) -> float:
        """``time + ramp_duration`` (s): when the new values are fully in force."""
        return self.time + self.ramp_duration

    def __eq__(self, other: object) -> bool:
        if not isinstance(other, ParamEvent):
            return NotImplemented
        return _fields_equal(self, other)

    __hash__ = None  # type: ignore[assignment]


def uncertainty_events(kind: str) -> tuple[ParamEvent, ...]:
    """The paper's parameter jumps (``equations.md`` section 10).

    Args:
        kind: ``"none"`` (no events), ``"m"`` (mass to 0.093 kg at 20 s), ``"J"`` (inertia to
            diag(0.0030, 0.0037, 0.0051) kg m^2 at 10 s) or ``"mJ"`` (both).

    Raises:
        ValueError: unknown kind; the message lists the valid ones.
    """
    if kind not in UNCERTAINTY_KINDS:
        raise ValueError(
            f"unknown uncertainty kind {kind!r}; valid kinds: {', '.join(UNCERTAINTY_KINDS)}"
        )
    events = []
    if "J" in kind:
        events.append(ParamEvent(time=PAPER_INERTIA_TIME, inertia=PAPER_INERTIA_AFTER))
    if "m" in kind:
        events.append(ParamEvent(time=PAPER_MASS_TIME, mass=PAPER_MASS_AFTER))
    return tuple(events)


def params_at(base: QuadrotorParams, events, t: float) -> dict:
    """Parameter values in force at time ``t`` (s).

    Events are applied in time order (ties in the given order). A jump takes effect at
    ``t >= time``; a ramp moves linearly from the value in force at ``time`` (which may itself
    be mid-ramp of an earlier event: the later event takes over) to its target, reaching it at
    ``time + ramp_duration``. Inertia ramps are element-wise, which stays a valid inertia
    (the set of rigid-body inertias is convex).

    Args:
        base: the airframe at t = 0.
        events: iterable of ``ParamEvent``.
        t: time (s).

    Returns:
        dict with ``mass`` (kg), ``inertia`` ((3, 3) array, kg m^2), ``k_f``, ``k_tau`` and
        ``motor_time_constant`` (s).
    """
    from quad_env import airframe  # the one implementation (compiled; the env runs it too)

    return airframe.params_at(base, events, t)


_IDENTITY = np.eye(3)
_IDENTITY.setflags(write=False)
_ZERO3 = np.zeros(3)
_ZERO3.setflags(write=False)


@dataclass(frozen=True, eq=False)
class Scenario:
    """One experiment: reference, initial state, airframe and parameter events.

    Attributes:
        name: registry name.
        description: one line for humans.
        trajectory: the reference (``quad_env.trajectories.Trajectory``).
        duration: episode length (s), > 0.
        initial_position: (3,) p(0) (m, NED).
        initial_velocity: (3,) v(0) (m/s, inertial).
        initial_rotation: (3, 3) R(0) body -> inertial (a rotation; default identity).
        initial_body_rates: (3,) w(0) (rad/s, body).
        params: the true airframe at t = 0 (default ``QuadrotorParams.mambo()``); the
            controllers' nominal model.
        events: tuple of ``ParamEvent`` (true-plant changes the controllers are not told of).
        imu: simulate the IMU of ``equations.md`` section 9 (bias, noise) for the rates.
        motor_time_constant: motor lag override (s); None keeps the airframe's.
        estimator: attitude estimator, ``"none"`` (true attitude) or ``"complementary"``.
        randomize: randomize the airframe/initial state per episode (training).
        uncertainty: label of the paper's uncertainty, one of ``"none", "m", "J", "mJ"``.
        wind: the wind (``quad_env.wind.wind_from_any``: a preset name, a ``Wind``, ...);
            default none. It acts through ``params``' aerodynamic coefficients.

    Raises:
        ValueError: naming the offending field.
    """

    name: str
    description: str
    trajectory: Trajectory
    duration: float
    initial_position: np.ndarray = field(default_factory=lambda: _ZERO3)
    initial_velocity: np.ndarray = field(default_factory=lambda: _ZERO3)
    initial_rotation: np.ndarray = field(default_factory=lambda: _IDENTITY)
    initial_body_rates: np.ndarray = field(default_factory=lambda: _ZERO3)
    params: QuadrotorParams = field(default_factory=QuadrotorParams.mambo)
    events: tuple = ()
    imu: bool = False
    motor_time_constant: float | None = None
    estimator: str = "none"
    randomize: bool = False
    uncertainty: str = "none"
    wind: Wind = field(default_factory=Wind)

    def __post_init__(self) -> None:
        s = lambda k, v: object.__setattr__(self, k, v)  # noqa: E731 (frozen dataclass)
        if not isinstance(self.name, str) or not self.name:
            raise ValueError(f"name must be a non-empty string, got {self.name!r}")
        if not isinstance(self.description, str):
            raise ValueError(f"description must be a string, got {self.description!r}")
        if not isinstance(self.trajectory, Trajectory):
            raise ValueError(f"trajectory must be a Trajectory, got {self.trajectory!r}")
        s("duration", _num("duration", self.duration, positive=True))
        s("initial_position", _readonly(self.initial_position, (3,), "initial_position"))
        s("initial_velocity", _readonly(self.initial_velocity, (3,), "initial_velocity"))
        R = _readonly(self.initial_rotation, (3, 3), "initial_rotation")
        if not np.allclose(R.T @ R, np.eye(3), atol=1e-9) or np.linalg.det(R) <= 0:
            raise ValueError(f"initial_rotation must be a rotation matrix, got {R!r}")
        s("initial_rotation", R)
        s("initial_body_rates", _readonly(self.initial_body_rates, (3,), "initial_body_rates"))
        if not isinstance(self.params, QuadrotorParams):
            raise ValueError(f"params must be a QuadrotorParams, got {self.params!r}")
        events = tuple(self.events)
        for ev in events:
            if not isinstance(ev, ParamEvent):
                raise ValueError(f"events must be ParamEvent instances, got {ev!r}")
        s("events", events)
        for flag in ("imu", "randomize"):
            if not isinstance(getattr(self, flag), (bool, np.bool_)):
                raise ValueError(f"{flag} must be a bool, got {getattr(self, flag)!r}")
            s(flag, bool(getattr(self, flag)))
        if self.motor_time_constant is not None:
            s("motor_time_constant", _num("motor_time_constant", self.motor_time_constant,
                                             lo=0.0))
        if self.estimator not in ESTIMATORS:
            raise ValueError(
                f"estimator must be one of {', '.join(ESTIMATORS)}, got {self.estimator!r}")
        if self.uncertainty not in UNCERTAINTY_KINDS:
            raise ValueError(f"uncertainty must be one of {', '.join(UNCERTAINTY_KINDS)}, "
                             f"got {self.uncertainty!r}")
        s("wind", wind_from_any(self.wind))

    @property
    def base_params(self) -> QuadrotorParams:
        """``params`` with the ``motor_time_constant`` override applied (the plant at t = 0)."""
        if self.motor_time_constant is None:
            return self.params
        return self.params.replace(motor_time_constant=self.motor_time_constant)

    def params_at(self, t: float) -> dict:
        """True parameter values at time ``t`` (s): ``params_at(base_params, events, t)``."""
        return params_at(self.base_params, self.events, t)

    def with_uncertainty(self, kind: str) -> "Scenario":
        """A copy whose events are the paper's ``uncertainty_events(kind)`` (replacing any
        others) and whose ``uncertainty`` label is ``kind``."""
        return dataclasses.replace(self, events=uncertainty_events(kind), uncertainty=kind)

    def replace(self, **changes) -> "Scenario":
        """A copy with some fields changed (validated again)."""
        return dataclasses.replace(self, **changes)

    def __eq__(self, other: object) -> bool:
        if not isinstance(other, Scenario):
            return NotImplemented
        return _fields_equal(self, other)

    __hash__ = None  # type: ignore[assignment]


# --------------------------------------------------------------------------------------------
# Registry
# --------------------------------------------------------------------------------------------
_REGISTRY: dict[str, Scenario] = {}


def register(scenario: Scenario, *, overwrite: bool = False) -> Scenario:
    """Add ``scenario`` to the registry under ``scenario.name`` and return it.

    Raises:
        ValueError: the name is taken and ``overwrite`` is False.
        TypeError: not a Scenario.
    """
    if not isinstance(scenario, Scenario):
        raise TypeError(f"register() takes a Scenario, got {type(scenario).__name__}")
    if scenario.name in _REGISTRY and not overwrite:
        raise ValueError(f"scenario {scenario.name!r} is already registered "
                         f"(pass overwrite=True to replace it)")
    _REGISTRY[scenario.name] = scenario
    return scenario


def names() -> list[str]:
    """Registered scenario names, sorted."""
    return sorted(_REGISTRY)


def get(name: str) -> Scenario:
    """The registered scenario ``name``.

    Raises:
        KeyError: unknown name; the message lists the known names.
    """
    try:
        return _REGISTRY[name]
    except (KeyError, TypeError):
        raise KeyError(
            f"unknown scenario {name!r}; known scenarios: {', '.join(names())}"
        ) from None


def _register_presets() -> None:
    register(Scenario(
        name="hover",
        description="Hold (0, 0, -4) (4 m up) for 10 s, starting there at rest.",
        trajectory=Hover(position=(0.0, 0.0, -4.0)),
        duration=10.0,
        initial_position=(0.0, 0.0, -4.0),
    ))
    register(Scenario(
        name="flip",
        description="Paper 6.2: hover at (0, 0, -4), one full turn about body y in 0.5 s at "
                    "15 s (attitude-only), then hover at (0, 0, -2). No uncertainty.",
        trajectory=Flip(),
        duration=22.0,
        initial_position=(0.0, 0.0, -4.0),
    ))
    helix = Scenario(
        name="helix-nominal",
        description="Paper 6.3: elliptical helix from 10 s, starting at rest at (0, 0, -5); "
                    "nominal parameters.",
        trajectory=EllipticalHelix(),
        duration=60.0,
        initial_position=(0.0, 0.0, -5.0),
    )
    register(helix)
    labels = {"m": "mass jump to 0.093 kg at 20 s",
              "J": "inertia jump to diag(0.0030, 0.0037, 0.0051) kg m^2 at 10 s",
              "mJ": "inertia jump at 10 s and mass jump at 20 s"}
    for kind, text in labels.items():
        register(helix.with_uncertainty(kind).replace(
            name=f"helix-{kind}",
            description=f"Paper 6.3: elliptical helix from 10 s, starting at rest at (0, 0, -5); "
                        f"{text}.",
        ))
    fig8 = Scenario(
        name="figure8-nominal",
        description="Paper 6.4: figure-8 from 10 s, starting at rest at (8, 0, -4); nominal "
                    "parameters.",
        trajectory=Figure8(),
        duration=50.0,
        initial_position=(8.0, 0.0, -4.0),
    )
    register(fig8)
    register(fig8.with_uncertainty("mJ").replace(
        name="figure8-uncertain",
        description="Paper 6.4: figure-8 from 10 s with the inertia (10 s) and mass (20 s) "
                    "jumps, the IMU of section 9 and a 20 ms motor lag.",
        imu=True,
        motor_time_constant=0.02,
    ))
    # ---- aerodynamics and wind (not in the paper) ----
    aero = QuadrotorParams.mambo(aero=True)
    hover = get("hover")
    register(hover.replace(
        name="hover-wind", params=aero, wind="gusty",
        description="Hover at (0, 0, -4) with the Mambo's aerodynamics in the 'gusty' wind."))
    register(helix.replace(
        name="helix-wind", params=aero, wind="gusty",
        description="helix-nominal with the Mambo's aerodynamics in the 'gusty' wind."))
    register(fig8.replace(
        name="figure8-wind", params=aero, wind="gusty",
        description="figure8-nominal with the Mambo's aerodynamics in the 'gusty' wind."))
    register(Scenario(
        name="hover-ground-effect",
        description="Hover 5 cm above the ground plane p_z = 0 for 10 s, starting there: the "
                    "Mambo's aerodynamics, ground effect (thrust ratio 1.03 at 5 cm), no wind.",
        trajectory=Hover(position=(0.0, 0.0, -0.05)),
        duration=10.0,
        initial_position=(0.0, 0.0, -0.05),
        params=aero,
    ))


_register_presets()
