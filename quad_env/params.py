"""Physical parameters of a quadrotor airframe (``equations.md`` sections 2 and 8).

Frames: inertial North-East-Down, body Front-Right-Down; thrust acts along ``-R e3``.
"""

from __future__ import annotations

import dataclasses
import math
from dataclasses import dataclass, field

import numpy as np

from quad_env import validate

__all__ = ["QuadrotorParams", "quad_x_geometry", "AERO_FIELDS", "MAMBO", "CRAZYFLIE", "CRAZYFLIE_AERO",
           "MAMBO_AERO"]

#: The aerodynamic coefficients (RotorPy's names; ``docs/AERODYNAMICS.md``), all 0 by default.
AERO_FIELDS = ("c_Dx", "c_Dy", "c_Dz", "k_d", "k_z", "k_h", "k_flap")

#: Parrot Mambo, the paper's airframe (MathWorks' Quadcopter Project; eqs. sheet s. 8).
MAMBO = dict(name="mambo", mass=0.063, inertia=np.diag([5.82857e-5, 7.16914e-5, 1.0e-4]), gravity=9.8,
             arm_length=0.0624, k_f=4.72e-8, k_tau=1.14e-10, rotor_speed_min=372.0,
             rotor_speed_max=2631.0, motor_time_constant=0.0, rotor_radius=0.033)
#: Bitcraze Crazyflie 2.x (Förster 2015 system identification; 21.7k rpm maximum).
CRAZYFLIE = dict(name="crazyflie", mass=0.027, inertia=np.diag([1.4e-5, 1.4e-5, 2.17e-5]), gravity=9.81,
                 arm_length=0.046, k_f=2.88e-8, k_tau=7.24e-10, rotor_speed_min=400.0,
                 rotor_speed_max=2272.0, motor_time_constant=0.03, rotor_radius=0.0231)

#: RotorPy's Crazyflie 2.x set (spencerfolk/rotorpy, ``rotorpy/vehicles/crazyflie_params.py``,
#: v3.0.0: ``k_d = 10.2506e-07``, ``k_z = 7.553e-07``, ``k_h = k_flap = 0``; its parasitic drag
#: ``c_Dx = c_Dy = 0.5e-2``, ``c_Dz = 1e-2`` N/(m/s)^2 is the one of its first release, commit
#: 4d7fca1, which the later releases set to zero) plus ground effect on its 23.1 mm rotors.
CRAZYFLIE_AERO = dict(c_Dx=0.5e-2, c_Dy=0.5e-2, c_Dz=1e-2, k_d=10.2506e-07, k_z=7.553e-07,
                      k_h=0.0, k_flap=0.0, ground_effect=True)

#: Parrot Mambo: an estimate (no published identification). Rotor drag and inflow scaled from
#: RotorPy's Crazyflie at equal advance ratio: blade-element theory gives ``H/T ~ mu = v/(n R)``
#: for similar blades, so ``k_d / k_f`` scales as ``1/R``:
#: ``k_d = k_f,mambo (k_d R / k_f)_cf / R_mambo = 4.72e-8 * (10.2506e-7 * 0.022 / 2.3e-8) / 0.033
#: = 1.40e-6`` and likewise ``k_z = 1.03e-6`` (geometric similarity, ``k ~ R^3``, would give
#: 2.4x more; the thrust-normalized value is used because the Mambo's rotors are lightly loaded).
#: Parasitic drag ``c_D = rho C_D A / 2`` with rho = 1.225 kg/m^3, a bluff-body C_D = 1.0 on the
#: frontal area 0.18 m x 0.04 m (x, y) and C_D = 1.1 on the plan area of the hull 0.10 m x 0.08 m
#: (z): ``c_Dx = c_Dy = 4.4e-3``, ``c_Dz = 5.4e-3`` N/(m/s)^2. No translational lift or flapping
#: (RotorPy's Crazyflie has none either); ground effect on.
MAMBO_AERO = dict(c_Dx=4.4e-3, c_Dy=4.4e-3, c_Dz=5.4e-3, k_d=1.40e-6, k_z=1.03e-6,
                  k_h=0.0, k_flap=0.0, ground_effect=True)


def quad_x_geometry(arm_length: float) -> tuple[np.ndarray, np.ndarray]:
    """Rotor positions (4, 3) in FRD and spin directions (4,) for a quad-X airframe, PX4's
    ``quad_x`` (``src/lib/mixer/MultirotorMixer/geometries/quad_x.toml`` in PX4-Autopilot).

    ``arm_length`` is the distance ``d`` from the centre to each rotor (m); each rotor sits at
    ``l = d sqrt(2)/2`` along both body axes. Index ``i`` here is PX4's motor ``i + 1``:

    | index | PX4 motor | position | turns (seen from above) | ``s`` |
    |---|---|---|---|---|
    | 0 | 1 | front-right `(+l, +l)` | counter-clockwise | -1 |
    | 1 | 2 | rear-left `(-l, -l)` | counter-clockwise | -1 |
    | 2 | 3 | front-left `(+l, -l)` | clockwise | +1 |
    | 3 | 4 | rear-right `(-l, +l)` | clockwise | +1 |

    ``s = +1`` is a rotor whose angular velocity points along the body's +z (down) axis, i.e. it
    turns clockwise seen from above; its drag torque on the body is ``-s k_tau n^2`` about z, so
    speeding up a counter-clockwise rotor yaws the nose right (positive FRD yaw), as in PX4's
    mixer (yaw coefficient +1 for motors 1 and 2). This ``s`` is RotorPy's
    ``rotor_directions`` for the same physical rotor (RotorPy's Crazyflie: front-left +1,
    front-right -1, rear-right +1, rear-left -1, its yaw row ``+k_m/k_eta dir`` about FLU's
    up axis is ``-s k_tau/k_f`` about FRD's down axis).
    """
    l = arm_length * math.sqrt(2.0) / 2.0
    positions = np.array([[l, l, 0.0], [-l, -l, 0.0], [l, -l, 0.0], [-l, l, 0.0]])
    spins = np.array([-1.0, -1.0, 1.0, 1.0])
    return positions, spins


def _frozen(a: np.ndarray) -> np.ndarray:
    a = np.array(a, dtype=np.float64, copy=True)
    a.setflags(write=False)
    return a


@dataclass(frozen=True, eq=False)
class QuadrotorParams:
    """Parameters of one quadrotor. Validated at construction (``ValueError`` naming the field).

    Attributes:
        mass: total mass (kg), > 0.
        inertia: 3x3 body inertia about the centre of mass (kg m^2), symmetric positive definite
            and physically realizable (principal moments satisfy ``J_i + J_j >= J_k``).
        gravity: gravitational acceleration (m/s^2), > 0; acts along ``+e3`` (down).
        arm_length: centre-to-rotor distance ``d`` (m), > 0 (informational; geometry below).
        rotor_positions: (4, 3) rotor positions in the body FRD frame (m).
        rotor_spins: (4,) spin directions ``s_i = +-1`` (+1: clockwise seen from above); rotor
            ``i`` adds ``-s_i k_tau/k_f f_i`` of yaw torque (FRD). Default: PX4's quad_x
            (``quad_x_geometry``).
        k_f: thrust coefficient, ``f_i = k_f n_i^2`` (N / (rad/s)^2), > 0.
        k_tau: drag-torque coefficient, ``tau_i = k_tau n_i^2`` (N m / (rad/s)^2), >= 0.
        rotor_speed_min, rotor_speed_max: rotor speed limits (rad/s), ``0 <= min < max``.
        motor_time_constant: first-order motor lag ``1/k_m`` (s), >= 0; 0 is a static map.
        drag_coefficients: (3,) linear body-frame drag ``f_drag = -R diag(c) R^T v`` (N s/m), >= 0.
        rotor_radius: rotor radius ``R`` (m), >= 0; used by the ground effect.
        c_Dx, c_Dy, c_Dz: parasitic (frame) drag ``D = -|v_a| diag(c_Dx, c_Dy, c_Dz) v_a`` at
            the centre of mass, ``v_a`` the air-relative velocity in body axes (N/(m/s)^2), >= 0.
        k_d: rotor drag (H-force) in the rotor plane, ``H_i = -n_i diag(k_d, k_d, k_z) v_a,i`` at
            each hub, ``v_a,i = v_a + w x r_i`` (N/(rad/s · m/s) = kg/rad), >= 0.
        k_z: induced-inflow coefficient, the axial part of ``H_i`` (kg/rad), >= 0.
        k_h: translational lift, rotor ``i``'s thrust gains ``k_h (v_a,i,x^2 + v_a,i,y^2)``
            (N/(m/s)^2 = kg/m), >= 0.
        k_flap: blade-flapping moment ``M_i = k_flap n_i (v_a,i x e3)`` (FRD; RotorPy's
            ``-k_flap n_i (v_a,i x e3)`` in its z-up body frame) (N m/(rad/s · m/s)), >= 0.
        ground_effect: scale each rotor's thrust by Cheeseman-Bennett's
            ``1 / (1 - (R / 4 z_i)^2)``, ``z_i`` the hub's height above the ground plane
            ``p_z = 0`` (NED: ``z_i = -(p + R_b r_i)_z``).
        ground_effect_max_ratio: the ratio's bound near (and below) the ground, > 1 (the
            formula diverges at ``z_i = R/4``; 1.5 is reached at ``z_i = 0.43 R``).
        name: airframe name.

    All aerodynamic terms (``docs/AERODYNAMICS.md``) are zero by default: the plant then is
    exactly the one of the paper.
    """

    mass: float
    inertia: np.ndarray
    gravity: float = 9.8
    arm_length: float = 0.0624
    rotor_positions: np.ndarray | None = None
    rotor_spins: np.ndarray | None = None
    k_f: float = 4.72e-8
    k_tau: float = 1.14e-10
    rotor_speed_min: float = 372.0
    rotor_speed_max: float = 2631.0
    motor_time_constant: float = 0.0
    drag_coefficients: np.ndarray = field(default_factory=lambda: np.zeros(3))
    rotor_radius: float = 0.033
    c_Dx: float = 0.0
    c_Dy: float = 0.0
    c_Dz: float = 0.0
    k_d: float = 0.0
    k_z: float = 0.0
    k_h: float = 0.0
    k_flap: float = 0.0
    ground_effect: bool = False
    ground_effect_max_ratio: float = 1.5
    name: str = "custom"

    def __post_init__(self) -> None:
        set_ = lambda k, v: object.__setattr__(self, k, v)  # noqa: E731 (frozen dataclass)
        validate.number("mass", self.mass, positive=True)
        validate.number("gravity", self.gravity, positive=True)
        validate.number("arm_length", self.arm_length, positive=True)
        validate.number("k_f", self.k_f, positive=True)
        validate.number("k_tau", self.k_tau, nonnegative=True)
        validate.number("rotor_speed_min", self.rotor_speed_min, nonnegative=True)
        validate.number("rotor_speed_max", self.rotor_speed_max, positive=True)
        validate.number("motor_time_constant", self.motor_time_constant, nonnegative=True)
        validate.number("rotor_radius", self.rotor_radius, nonnegative=True)
        for name in AERO_FIELDS:
            validate.number(name, getattr(self, name), nonnegative=True)
        if not isinstance(self.ground_effect, (bool, np.bool_)):
            raise ValueError(f"ground_effect must be a bool, got {self.ground_effect!r}")
        set_("ground_effect", bool(self.ground_effect))
        validate.number("ground_effect_max_ratio", self.ground_effect_max_ratio, positive=True)
        if not self.ground_effect_max_ratio > 1.0:
            raise ValueError(f"ground_effect_max_ratio must be > 1, got "
                             f"{self.ground_effect_max_ratio!r}")
        if self.ground_effect and self.rotor_radius <= 0.0:
            raise ValueError("ground_effect needs rotor_radius > 0")
        if not self.rotor_speed_min < self.rotor_speed_max:
            raise ValueError(
                f"rotor_speed_min ({self.rotor_speed_min}) must be below rotor_speed_max "
                f"({self.rotor_speed_max})"
            )
        set_("inertia", _frozen(validate_inertia(self.inertia, "inertia")))
        if self.rotor_positions is None or self.rotor_spins is None:
            pos, spins = quad_x_geometry(self.arm_length)
            set_("rotor_positions", pos if self.rotor_positions is None else self.rotor_positions)
            set_("rotor_spins", spins if self.rotor_spins is None else self.rotor_spins)
        pos = np.asarray(self.rotor_positions, dtype=np.float64)
        if pos.shape != (4, 3) or not np.all(np.isfinite(pos)):
            raise ValueError(f"rotor_positions must be a finite (4, 3) array, got shape {pos.shape}")
        spins = np.asarray(self.rotor_spins, dtype=np.float64)
        if spins.shape != (4,) or not np.all(np.abs(spins) == 1.0):
            raise ValueError(f"rotor_spins must be 4 values of +1 or -1, got {self.rotor_spins!r}")
        drag = np.asarray(self.drag_coefficients, dtype=np.float64)
        if drag.shape != (3,) or not np.all(np.isfinite(drag)) or np.any(drag < 0):
            raise ValueError(f"drag_coefficients must be 3 finite values >= 0, got {drag!r}")
        set_("rotor_positions", _frozen(pos))
        set_("rotor_spins", _frozen(spins))
        set_("drag_coefficients", _frozen(drag))
        A = self._allocation()
        if abs(np.linalg.det(A)) < 1e-18:
            raise ValueError("rotor_positions and rotor_spins give a singular allocation matrix")

    # ----------------------------------------------------------------------------------------
    @classmethod
    def mambo(cls, aero: bool = False, **overrides) -> "QuadrotorParams":
        """Parrot Mambo, the paper's airframe (``MAMBO``). ``aero=True`` adds the estimated
        coefficients ``MAMBO_AERO``."""
        return cls._preset(MAMBO, aero, MAMBO_AERO, overrides)

    @classmethod
    def crazyflie(cls, aero: bool = False, **overrides) -> "QuadrotorParams":
        """Bitcraze Crazyflie 2.x (``CRAZYFLIE``). ``aero=True`` adds RotorPy's published
        coefficients ``CRAZYFLIE_AERO``."""
        return cls._preset(CRAZYFLIE, aero, CRAZYFLIE_AERO, overrides)

    @classmethod
    def _preset(cls, values: dict, aero: bool, aero_values: dict, overrides: dict) -> "QuadrotorParams":
        """An airframe from its ``values``, its aerodynamic set when ``aero``, then
        ``overrides``."""
        return cls(**{**values, **(aero_values if aero else {}), **overrides})

    def replace(self, **changes) -> "QuadrotorParams":
        """A copy with some fields changed (validated again)."""
        return dataclasses.replace(self, **changes)

    # ----------------------------------------------------------------------------------------
    def _allocation(self) -> np.ndarray:
        pos, spins = self.rotor_positions, self.rotor_spins
        return np.vstack(
            [np.ones(4), -pos[:, 1], pos[:, 0], -spins * (self.k_tau / self.k_f)]
        )

    @property
    def allocation_matrix(self) -> np.ndarray:
        """``A`` with ``[f, tau_x, tau_y, tau_z] = A @ rotor_thrusts`` (FRD body frame)."""
        return self._allocation()

    @property
    def allocation_inverse(self) -> np.ndarray:
        """``A^-1``: rotor thrusts (N) for a wrench ``[f, tau_x, tau_y, tau_z]``."""
        return np.linalg.inv(self._allocation())

    @property
    def has_aero(self) -> bool:
        """Any aerodynamic term on (a coefficient > 0 or the ground effect)."""
        return self.ground_effect or any(getattr(self, k) != 0.0 for k in AERO_FIELDS)

    def ground_effect_ratio(self, height) -> np.ndarray:
        """``T_IGE / T_OGE`` of one rotor at hub ``height`` (m) above the ground (1 without
        ground effect): ``1 / (1 - (R / 4 z)^2)``, bounded by ``ground_effect_max_ratio``."""
        z = np.asarray(height, dtype=np.float64)
        if not self.ground_effect:
            return np.ones_like(z)
        z_min = ground_effect_min_height(self.rotor_radius, self.ground_effect_max_ratio)
        zc = np.maximum(z, z_min)
        return 1.0 / (1.0 - (self.rotor_radius / (4.0 * zc)) ** 2)

    @property
    def weight(self) -> float:
        """``m g`` (N)."""
        return self.mass * self.gravity

    @property
    def rotor_thrust_min(self) -> float:
        """Thrust of one rotor at ``rotor_speed_min`` (N)."""
        return self.k_f * self.rotor_speed_min**2

    @property
    def rotor_thrust_max(self) -> float:
        """Thrust of one rotor at ``rotor_speed_max`` (N)."""
        return self.k_f * self.rotor_speed_max**2

    @property
    def max_thrust(self) -> float:
        """Collective thrust with every rotor at ``rotor_speed_max`` (N)."""
        return 4.0 * self.rotor_thrust_max

    @property
    def min_thrust(self) -> float:
        """Collective thrust with every rotor at ``rotor_speed_min`` (N)."""
        return 4.0 * self.rotor_thrust_min

    @property
    def thrust_to_weight(self) -> float:
        return self.max_thrust / self.weight

    @property
    def hover_rotor_speed(self) -> float:
        """Rotor speed at which four equal rotors carry the weight (rad/s)."""
        return math.sqrt(self.weight / (4.0 * self.k_f))

    @property
    def hover_thrust(self) -> float:
        return self.weight

    @property
    def max_torque(self) -> np.ndarray:
        """Largest ``|tau|`` per body axis (N m) the rotors produce about the mid thrust, with the
        other two torques zero: ``0.5 sum_i |A[k, i]| (f_max - f_min)``."""
        A = self._allocation()
        span = self.rotor_thrust_max - self.rotor_thrust_min
        return 0.5 * np.abs(A[1:]).sum(axis=1) * span

    @property
    def inertia_inv(self) -> np.ndarray:
        return np.linalg.inv(self.inertia)

    def __eq__(self, other: object) -> bool:
        if not isinstance(other, QuadrotorParams):
            return NotImplemented
        return fields_equal(self, other)

    __hash__ = None  # type: ignore[assignment]


#: Airframes by name (the env's ``params="mambo-aero"``, e.g. in a training YAML).
AIRFRAMES = {
    "mambo": lambda: QuadrotorParams.mambo(),
    "mambo-aero": lambda: QuadrotorParams.mambo(aero=True),
    "crazyflie": lambda: QuadrotorParams.crazyflie(),
    "crazyflie-aero": lambda: QuadrotorParams.crazyflie(aero=True),
}


def airframe(params) -> "QuadrotorParams":
    """``params`` itself (a ``QuadrotorParams``) or the airframe ``AIRFRAMES[params]``."""
    if isinstance(params, QuadrotorParams):
        return params
    if isinstance(params, str):
        if params not in AIRFRAMES:
            raise ValueError(f"unknown airframe params={params!r}; known: {', '.join(AIRFRAMES)}")
        return AIRFRAMES[params]()
    raise ValueError(f"params must be a QuadrotorParams or an airframe name "
                     f"({', '.join(AIRFRAMES)}), got {params!r}")


def fields_equal(a, b) -> bool:
    """Field-by-field equality of two dataclass instances whose fields may hold numpy arrays
    (arrays compared with ``np.array_equal``)."""
    for f in dataclasses.fields(a):
        x, y = getattr(a, f.name), getattr(b, f.name)
        if isinstance(x, np.ndarray) or isinstance(y, np.ndarray):
            if not np.array_equal(x, y):
                return False
        elif x != y:
            return False
    return True


def ground_effect_min_height(rotor_radius: float, max_ratio: float) -> float:
    """Height (m) at which ``1 / (1 - (R / 4 z)^2)`` reaches ``max_ratio``; the ground
    effect holds that ratio below it."""
    return rotor_radius / (4.0 * math.sqrt(1.0 - 1.0 / max_ratio))


def validate_inertia(inertia, name: str = "inertia") -> np.ndarray:
    """Return ``inertia`` as a float64 (3, 3) array, or raise ``ValueError`` naming ``name``
    unless it is finite, symmetric, positive definite and satisfies the triangle inequality of
    principal moments (a rigid body's ``J_i + J_j >= J_k``)."""
    J, eig = validate.spd(name, inertia)
    if eig[0] + eig[1] < eig[2] * (1.0 - 1e-9):
        raise ValueError(
            f"{name} is not a rigid body's inertia: principal moments {eig} violate J1 + J2 >= J3"
        )
    return J
