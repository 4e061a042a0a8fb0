"""Gains and declared parameter ranges of the geometric controllers (frozen dataclasses).

Units (SI; angles in rad):

========================  =========================  =========================================
field                     unit                       role
========================  =========================  =========================================
``K_p``                   1/s                        position gain of ``v_r = p_ref_dot - K_p p_err``
``K_v``                   1/s                        velocity-error gain of the backstepping loop
``K_r``                   N m / rad                  attitude gain (log-map error ``r_err``)
``K_w``                   N m s / rad                angular-rate gain
``c``                     1/s                        composite error ``e = w_err + c r_err``
``gamma_m``               kg s^2 / m^2               mass adaptation gain
``gamma_J``               kg m^2 s^2 / rad^2         inertia adaptation gain
``rate_filter_tau``       s                          low-pass time constant of numerical ``w_d``
``acc_filter_tau``        s                          low-pass time constant of numerical ``w_d_dot``
``max_w_d_dot``           rad/s^2                    norm cap of numerical ``w_d_dot``
========================  =========================  =========================================

The four controllers use the same gains ("matched", ``equations.md`` section 7):

* Lee [16]: its PD position gains are ``k_x = m_nom (K_v K_p + I)``, ``k_v = m_nom (K_v + K_p)``,
  which makes its thrust vector identical to the backstepping one at the nominal mass (the
  backstepping law expands to exactly that PD form); ``k_R = K_r``, ``k_W = K_w``.
* Lee adaptive [17]: ``k_R = 2 K_r``, ``k_W = K_w``. Its error ``e_R`` is ``-r_err/2`` at small
  angles (``|e_R| = sin(theta/2)``), so the factor 2 is what makes the attitude gains coincide
  at small angles (the sheet's ``k_R = K_r`` holds for [16], whose ``e_R = -r_err + O(r^3)``).
* Log-map [22]: the adaptive controller's law with ``gamma_m = gamma_J = 0`` and the nominal
  mass and inertia.

The bound on ``c`` (``equations.md`` section 6, corrected form) is checked over the declared
inertia range at construction (``ValueError`` naming ``c``).
"""

from __future__ import annotations

import dataclasses
import math
from dataclasses import dataclass

import numpy as np

from quad_env import validate
from quad_env.params import QuadrotorParams

from policies import laws
from policies.records import GAINS

__all__ = ["ParameterRanges", "GeometricGains", "c_bound"]

#: The paper's inertia after the jump (equations.md section 10), kg m^2.
PAPER_INERTIA_JUMP = np.diag([0.0030, 0.0037, 0.0051])
PAPER_MASS_JUMP = 0.093


def _frozen(a) -> np.ndarray:
    a = np.array(a, dtype=np.float64, copy=True)
    a.setflags(write=False)
    return a


def _gain_matrix(name: str, value) -> np.ndarray:
    """Scalar -> s I, (3,) -> diag, (3, 3) symmetric positive definite; else ValueError."""
    a = np.asarray(value, dtype=np.float64)
    if a.ndim == 0:
        a = float(a) * np.eye(3)
    elif a.shape == (3,):
        a = np.diag(a)
    if a.shape != (3, 3):
        raise ValueError(f"{name} must be a scalar, 3 values or a 3x3 matrix, got shape {a.shape}")
    return _frozen(validate.spd(name, a, symmetry_tolerance=1e-12)[0])


def _nonneg(name: str, v) -> float:
    v = float(v)
    if not math.isfinite(v) or v < 0:
        raise ValueError(f"{name} must be a finite number >= 0, got {v!r}")
    return v


@dataclass(frozen=True, eq=False)
class ParameterRanges:
    """Declared ranges of the uncertain parameters; the projection balls are built from them.

    Attributes:
        mass_min, mass_max: the true mass is declared in ``[mass_min, mass_max]`` (kg).
        mass_eps: projection shell width ``eps`` for the mass (kg): the estimate stays in
            ``|m_hat - m_c| <= r + eps`` and positive when ``mass_min > eps``.
        inertia_min, inertia_max: (3,) ranges of the diagonal entries ``J_ii`` (kg m^2).
        inertia_offdiag: bound on ``|J_ij|``, ``i != j`` (kg m^2).
        inertia_eps: (3,) shell width of the ball of each column of ``J_hat`` (kg m^2).

    Column ``i`` of ``J`` lies in the box ``J_ii in [min_i, max_i]``, ``|J_ji| <= offdiag``; its
    ball is centred at the box midpoint ``mid_i e_i`` with the box's half-diagonal as radius, so
    the box is inside ``{h <= 0}`` (the true value satisfies ``h <= 0``, as the projection
    theory needs).
    """

    mass_min: float
    mass_max: float
    mass_eps: float
    inertia_min: np.ndarray
    inertia_max: np.ndarray
    inertia_offdiag: float
    inertia_eps: np.ndarray

    def __post_init__(self) -> None:
        set_ = lambda k, v: object.__setattr__(self, k, v)  # noqa: E731
        for k in ("mass_min", "mass_max", "mass_eps", "inertia_offdiag"):
            set_(k, _nonneg(k, getattr(self, k)))
        if not 0 < self.mass_min < self.mass_max:
            raise ValueError(f"mass range must satisfy 0 < mass_min < mass_max, got "
                             f"[{self.mass_min}, {self.mass_max}]")
        if not self.mass_eps > 0:
            raise ValueError(f"mass_eps must be > 0, got {self.mass_eps}")
        for k in ("inertia_min", "inertia_max", "inertia_eps"):
            a = np.asarray(getattr(self, k), dtype=np.float64)
            if a.ndim == 0:
                a = np.full(3, float(a))
            if a.shape == (3, 3):
                a = np.diag(a).copy()
            if a.shape != (3,) or not np.all(np.isfinite(a)) or np.any(a <= 0):
                raise ValueError(f"{k} must be 3 finite values > 0, got {getattr(self, k)!r}")
            set_(k, _frozen(a))
        if np.any(self.inertia_min >= self.inertia_max):
            raise ValueError(f"inertia range must satisfy inertia_min < inertia_max, got "
                             f"{self.inertia_min} and {self.inertia_max}")
        lam_m, _ = self.inertia_eigen_bounds()
        if lam_m <= 0:
            raise ValueError(
                f"inertia_offdiag ({self.inertia_offdiag}) is too large: the declared inertia "
                "range contains matrices that are not positive definite"
            )

    # ---- presets ----------------------------------------------------------------------------
    @classmethod
    def mambo(cls, **overrides) -> "ParameterRanges":
        """The Mambo with the paper's uncertainty: mass 0.063 -> 0.093 kg, inertia nominal ->
        ``diag(0.0030, 0.0037, 0.0051)`` (51x), each with margin."""
        J0 = np.diag(QuadrotorParams.mambo().inertia)
        values = dict(
            mass_min=0.050,
            mass_max=0.110,
            mass_eps=0.020,
            inertia_min=0.9 * J0,
            inertia_max=1.1 * np.diag(PAPER_INERTIA_JUMP),
            inertia_offdiag=1.0e-5,
            inertia_eps=0.8 * J0,
        )
        values.update(overrides)
        return cls(**values)

    @classmethod
    def around(cls, params: QuadrotorParams, mass_factor=(0.8, 1.6), inertia_factor=(0.9, 60.0),
               **overrides) -> "ParameterRanges":
        """Ranges relative to an airframe's nominal values (diagonal part of its inertia)."""
        m = params.mass
        J0 = np.diag(params.inertia)
        lo, hi = mass_factor
        jlo, jhi = inertia_factor
        values = dict(
            mass_min=lo * m,
            mass_max=hi * m,
            mass_eps=0.5 * lo * m,
            inertia_min=jlo * J0,
            inertia_max=jhi * J0,
            inertia_offdiag=0.1 * jlo * J0.min(),
            inertia_eps=0.8 * jlo * J0,
        )
        values.update(overrides)
        return cls(**values)

    # ---- derived ------------------------------------------------------------------------------
    def contains_mass(self, m: float) -> bool:
        return self.mass_min <= m <= self.mass_max

    def contains_inertia(self, J) -> bool:
        J = np.asarray(J, dtype=np.float64)
        d = np.diag(J)
        off = J - np.diag(d)
        return bool(np.all(d >= self.inertia_min) and np.all(d <= self.inertia_max)
                    and np.all(np.abs(off) <= self.inertia_offdiag))

    def inertia_eigen_bounds(self) -> tuple[float, float]:
        """(lambda_m, lambda_M): lower / upper bounds of the eigenvalues of every inertia in the
        declared range (Gershgorin discs of the box)."""
        off = 2.0 * self.inertia_offdiag
        return float(np.min(self.inertia_min) - off), float(np.max(self.inertia_max) + off)

    def mass_ball(self, projection: str = "centered") -> tuple[float, float, float]:
        """(centre, radius, eps) of the mass projection."""
        if projection == "zero":  # the paper's |m| <= m_0 + eps
            return 0.0, self.mass_max, self.mass_eps
        return 0.5 * (self.mass_min + self.mass_max), 0.5 * (self.mass_max - self.mass_min), self.mass_eps

    def inertia_balls(self, projection: str = "centered") -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        """(centres (3, 3) with column i the centre of column i, radii (3,), eps (3,))."""
        if projection == "zero":
            centres = np.zeros((3, 3))
            radii = np.sqrt(self.inertia_max**2 + 2.0 * self.inertia_offdiag**2)
        else:
            centres = np.diag(0.5 * (self.inertia_min + self.inertia_max))
            half = 0.5 * (self.inertia_max - self.inertia_min)
            radii = np.sqrt(half**2 + 2.0 * self.inertia_offdiag**2)
        return centres, radii, np.array(self.inertia_eps)

    def theta_intervals(self, projection: str = "centered") -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        """Per-component intervals for [17]'s ``theta = [J11, J22, J33, J12, J13, J23]``:
        (centres (6,), half-widths (6,), eps (6,))."""
        off = self.inertia_offdiag
        if projection == "zero":
            c = np.zeros(6)
            r = np.concatenate([self.inertia_max, np.full(3, off)])
        else:
            c = np.concatenate([0.5 * (self.inertia_min + self.inertia_max), np.zeros(3)])
            r = np.concatenate([0.5 * (self.inertia_max - self.inertia_min), np.full(3, off)])
        eps = np.concatenate([self.inertia_eps, np.full(3, max(off, 1e-12))])
        return c, r, eps


def c_bound(K_r, K_w, lam_m: float, lam_M: float) -> float:
    """The corrected bound of ``equations.md`` section 6::

        c < min{ sqrt(lambda_r lambda_m)/lambda_M,
                 4 lambda_r lambda_w / (4 lambda_r lambda_M sigma + lambdabar_w^2) },  sigma = pi/2
    """
    er = np.linalg.eigvalsh(np.asarray(K_r, dtype=np.float64))
    ew = np.linalg.eigvalsh(np.asarray(K_w, dtype=np.float64))
    lr, lw, lwbar = er[0], ew[0], ew[-1]
    sigma = math.pi / 2.0
    b1 = math.sqrt(lr * lam_m) / lam_M
    b2 = 4.0 * lr * lw / (4.0 * lr * lam_M * sigma + lwbar**2)
    return float(min(b1, b2))


_MATS = ("K_p", "K_v", "K_r", "K_w")


@dataclass(frozen=True, eq=False)
class GeometricGains:
    """Gains shared by the four controllers (see the module docstring for units and matching).

    Build with ``GeometricGains.for_airframe(params, ranges)`` (the airframe's one
    configuration; ``mambo()`` is that of the Mambo, ``crazyflie()`` an explicit override);
    change fields with ``gains.replace(...)``. Every
    constructor validates (``ValueError`` naming the field), including the corrected bound on
    ``c`` over ``ranges``' inertia range.

    Attributes:
        nominal_mass, nominal_inertia, gravity: the model the controllers start from (the
            estimates' initial values, and the fixed model of [16] and [22]).
        ranges: declared parameter ranges (projection balls).
        projection: ``"centered"`` (balls centred on the ranges' midpoints; default) or
            ``"zero"`` (the paper's zero-centred bound ``|theta| <= theta_0 + eps`` with
            ``theta_0`` the range's largest magnitude).
        rate_source: ``"numeric"`` (default; the paper's filtered numerical differentiation of
            ``R_d``) or ``"analytic"`` (exact derivatives of ``R_d`` along the nominal closed
            loop, from the reference's jerk and snap and the tracking errors).
        attitude_thrust_scale: collective thrust in attitude-only segments, as a multiple of
            ``m_hat g``.
        singular_threshold: below this ``|y_c x z_B_des|`` the sign of ``x_B_des`` is chosen on
            the side of the current body x axis.
        adapt_inertia_in_attitude_mode: keep the inertia law running in attitude-only segments
            (default False: the flip's step in ``w_d`` lies outside Assumption 1 and drives
            ``J_hat`` away; see ``policies.core``). The attitude-loop Lyapunov tests set it.
        saturation_aware: the saturation-aware extension of the paper's law (policies/README.md):
            thrust-vector bound, tilt governor, augmented-error mass law. False: the paper's
            law exactly (Table 2). Inactive in attitude-only segments.
        thrust_min, thrust_max: collective thrust range of the bound (N); ``for_airframe``
            takes the airframe's ``[4 f_rotor_min, 4 f_rotor_max]``.
        max_tilt: tilt limit of the bound (rad, in (0, pi/2]).
        horizontal_thrust_margin: horizontal thrust (N) kept before the vertical part takes the
            rest of ``thrust_max`` (PX4's ``MPC_THR_XY_MARG``).
        max_tilt_error: tilt governor (rad): the desired thrust axis is kept within this angle
            of the current body z axis (inf: off).
        absorb_reference_jumps: reference-jump absorption of the saturation-aware mass law
            (policies/README.md): a change of the velocity error in one control period beyond
            ``thrust_max / mass_min + g`` (what no thrust can do) goes into the augmented-error
            filter, so a reference velocity step does not drive ``m_hat`` (needs a finite
            ``thrust_max``; off: the first extension's law).
        airframe: the model airframe whose allocation and rotor limits give the applied
            thrust of the augmented-error law (None: the commanded thrust is taken as applied).
    """

    nominal_mass: float
    nominal_inertia: np.ndarray
    ranges: ParameterRanges
    K_p: np.ndarray = 2.0
    K_v: np.ndarray = 3.0
    K_r: np.ndarray | None = None
    K_w: np.ndarray | None = None
    c: float = 0.2
    gamma_m: float = 0.1
    gamma_J: float = 1e-4
    gravity: float = 9.8
    projection: str = "centered"
    rate_source: str = "numeric"
    rate_filter_tau: float = 0.02
    acc_filter_tau: float = 0.05
    max_w_d_dot: float = 30.0
    attitude_thrust_scale: float = 1.0
    singular_threshold: float = 0.1
    adapt_inertia_in_attitude_mode: bool = False
    saturation_aware: bool = True
    thrust_min: float = 0.0
    thrust_max: float = math.inf
    max_tilt: float = math.pi / 2
    airframe: QuadrotorParams | None = None
    horizontal_thrust_margin: float = 0.0
    max_tilt_error: float = math.inf
    absorb_reference_jumps: bool = True
    name: str = "custom"

    def __post_init__(self) -> None:
        set_ = lambda k, v: object.__setattr__(self, k, v)  # noqa: E731
        m = float(self.nominal_mass)
        if not (math.isfinite(m) and m > 0):
            raise ValueError(f"nominal_mass must be > 0, got {self.nominal_mass!r}")
        set_("nominal_mass", m)
        J = _gain_matrix("nominal_inertia", self.nominal_inertia)
        set_("nominal_inertia", J)
        if self.K_r is None:
            set_("K_r", 900.0 * J)
        if self.K_w is None:
            set_("K_w", 150.0 * J)
        for k in _MATS:
            set_(k, _gain_matrix(k, getattr(self, k)))
        for k in ("c", "gamma_m", "gamma_J", "rate_filter_tau", "acc_filter_tau",
                  "attitude_thrust_scale", "singular_threshold"):
            set_(k, _nonneg(k, getattr(self, k)))
        cap = float(self.max_w_d_dot)
        if not cap > 0:
            raise ValueError(f"max_w_d_dot must be > 0 (inf disables the cap), got {cap!r}")
        set_("max_w_d_dot", cap)
        g = float(self.gravity)
        if not (math.isfinite(g) and g > 0):
            raise ValueError(f"gravity must be > 0, got {self.gravity!r}")
        set_("gravity", g)
        set_("saturation_aware", bool(self.saturation_aware))
        set_("absorb_reference_jumps", bool(self.absorb_reference_jumps))
        fmin, fmax = float(self.thrust_min), float(self.thrust_max)
        if not (math.isfinite(fmin) and fmin >= 0):
            raise ValueError(f"thrust_min must be a finite number >= 0, got {self.thrust_min!r}")
        if not fmax > fmin:
            raise ValueError(f"thrust_max must be > thrust_min ({fmin}), got {self.thrust_max!r}")
        set_("thrust_min", fmin)
        set_("thrust_max", fmax)
        tilt = float(self.max_tilt)
        if not 0 < tilt <= math.pi / 2:
            raise ValueError(f"max_tilt must be in (0, pi/2] rad, got {self.max_tilt!r}")
        set_("max_tilt", tilt)
        for k in ("horizontal_thrust_margin",):
            set_(k, _nonneg(k, getattr(self, k)))
        rm = float(self.max_tilt_error)
        if not rm > 0:
            raise ValueError(f"max_tilt_error must be > 0 rad (inf: off), got {self.max_tilt_error!r}")
        set_("max_tilt_error", rm)
        if self.airframe is not None and not isinstance(self.airframe, QuadrotorParams):
            raise ValueError(f"airframe must be a QuadrotorParams or None, got {self.airframe!r}")
        if self.projection not in ("centered", "zero"):
            raise ValueError(f"projection must be 'centered' or 'zero', got {self.projection!r}")
        if self.rate_source not in ("numeric", "analytic"):
            raise ValueError(f"rate_source must be 'numeric' or 'analytic', got {self.rate_source!r}")
        if not isinstance(self.ranges, ParameterRanges):
            raise ValueError(f"ranges must be a ParameterRanges, got {type(self.ranges).__name__}")
        if not self.ranges.contains_mass(m):
            raise ValueError(f"nominal_mass {m} is outside the declared mass range "
                             f"[{self.ranges.mass_min}, {self.ranges.mass_max}]")
        if not self.ranges.contains_inertia(J):
            raise ValueError("nominal_inertia is outside the declared inertia range")
        if not self.c > 0:
            raise ValueError(f"c must be > 0, got {self.c}")
        bound = self.c_bound()
        if not self.c < bound:
            raise ValueError(
                f"c = {self.c} violates the corrected bound c < {bound:.4g} (equations.md "
                "section 6, over the declared inertia range): lower c or raise K_r / K_w"
            )

    # ---- constructors ------------------------------------------------------------------------
    @classmethod
    def for_airframe(cls, params: QuadrotorParams, ranges: ParameterRanges | None = None,
                     **overrides) -> "GeometricGains":
        """THE configuration of an airframe: gains derived from its nominal model and the
        declared parameter ranges, never from a scenario (one controller for every track).

        Rules (design constants ``DESIGN`` below, tuned once on the Mambo over the helix, see
        policies/README.md, and scaled by the airframe's own numbers):

        * attitude: ``K_r = kr J_nom``, ``K_w = kw J_nom`` (closed-loop poles independent of
          the airframe's size); position ``K_p``, ``K_v`` (1/s) as in ``DESIGN``;
        * adaptation: ``gamma_m = gamma_m_per_kg m_nom`` (the relative mass rate does not
          depend on the airframe's mass), ``gamma_J`` as in ``DESIGN``;
        * ranges: default ``ParameterRanges.around(params)`` (mass 0.8-1.6x, inertia 0.9-60x
          nominal: the paper's 1.48x / 51x jumps and RandomTrack's randomization fit in);
        * saturation-aware output stage on (``saturation_aware=True``): collective thrust in
          ``[4 f_rotor_min, 4 f_rotor_max]`` of the airframe, tilt limit ``max_tilt`` (30 deg:
          a design choice checked on the tracks; at PX4's 45 deg the 51x-inertia attitude loop
          overshoots on the figure-8 and diverges), rotor model ``airframe=params``.

        ``overrides`` are ``GeometricGains`` fields or ``DESIGN`` keys (``kr``, ``kw``, ...);
        ``saturation_aware=False`` flies the paper's law exactly.
        """
        d = dict(DESIGN)
        for k in list(overrides):
            if k in d:
                d[k] = overrides.pop(k)
        J = np.asarray(params.inertia, dtype=np.float64)
        values = dict(
            nominal_mass=params.mass,
            nominal_inertia=J,
            ranges=ParameterRanges.around(params) if ranges is None else ranges,
            K_p=d["K_p"],
            K_v=d["K_v"],
            K_r=d["kr"] * J,
            K_w=d["kw"] * J,
            c=d["c"],
            gamma_m=d["gamma_m_per_kg"] * params.mass,
            gamma_J=d["gamma_J"],
            max_w_d_dot=d["max_w_d_dot"],
            gravity=params.gravity,
            saturation_aware=True,
            thrust_min=4.0 * params.rotor_thrust_min,
            thrust_max=4.0 * params.rotor_thrust_max,
            max_tilt=d["max_tilt"],
            horizontal_thrust_margin=d["xy_margin"] * 4.0 * params.rotor_thrust_max,
            max_tilt_error=float(np.max(np.asarray(params.max_torque)[:2]
                                        / (d["kr"] * np.diag(J)[:2]))),
            airframe=params,
            name=params.name,
        )
        values.update(overrides)
        return cls(**values)

    @classmethod
    def for_params(cls, params: QuadrotorParams, ranges: ParameterRanges | None = None,
                   **overrides) -> "GeometricGains":
        """Alias of ``for_airframe``."""
        return cls.for_airframe(params, ranges, **overrides)

    @classmethod
    def mambo(cls, **overrides) -> "GeometricGains":
        """``for_airframe(QuadrotorParams.mambo())``: the paper's airframe."""
        return cls.for_airframe(QuadrotorParams.mambo(), **overrides)

    @classmethod
    def crazyflie(cls, **overrides) -> "GeometricGains":
        """EXPLICIT override for the Crazyflie 2.x (nothing selects it silently):
        ``for_airframe`` with ``K_w = 150 J_nom`` and the paper's small inertia gain scaled by
        the inertia ratio, because its 30 ms motor lag destabilizes the large inertia gain
        (evidence in policies/README.md)."""
        values = dict(CRAZYFLIE_OVERRIDES)
        values.update(overrides)
        return cls.for_airframe(QuadrotorParams.crazyflie(), **values)

    def replace(self, **changes) -> "GeometricGains":
        """A validated copy with some fields changed (a changed ``nominal_inertia`` does not
        rescale ``K_r`` / ``K_w``)."""
        return dataclasses.replace(self, **changes)

    # ---- derived ---------------------------------------------------------------------------
    def c_bound(self, inertia=None) -> float:
        """The corrected bound on ``c`` over the declared inertia range (or at one ``inertia``)."""
        if inertia is None:
            lam_m, lam_M = self.ranges.inertia_eigen_bounds()
        else:
            e = np.linalg.eigvalsh(np.asarray(inertia, dtype=np.float64))
            lam_m, lam_M = float(e[0]), float(e[-1])
        return c_bound(self.K_r, self.K_w, lam_m, lam_M)

    @property
    def lee_position_gains(self) -> tuple[np.ndarray, np.ndarray]:
        """[16]'s ``(k_x, k_v)`` (N/m, N s/m) matched to the backstepping loop."""
        I = np.eye(3)
        return (self.nominal_mass * (self.K_v @ self.K_p + I), self.nominal_mass * (self.K_v + self.K_p))

    def pack(self, law, dt: float = 0.005) -> np.ndarray:
        """The packed ``(GAIN_DIM,)`` gains vector (``policies.records.GAINS``) of the compiled
        core for ``law`` (a registered name or law code, ``policies.laws``); ``dt`` (s) is the
        control period the augmented-error filter is discretized for (the kernel falls back to
        forward Euler when called with another period)."""
        entry = laws.get(law)
        I = np.eye(3)
        mc, mr, me = self.ranges.mass_ball(self.projection)
        jc, jr, je = self.ranges.inertia_balls(self.projection)
        tc, tr, te = self.ranges.theta_intervals(self.projection)
        phi, gam = self.augmented_error_filter(dt)
        af = self.airframe
        values = {
            "law": entry.code,
            "K_p": self.K_p.ravel(),
            "K_v": self.K_v.ravel(),
            "position_gain": (self.K_v @ self.K_p + I).ravel(),
            "velocity_gain": (self.K_v + self.K_p).ravel(),
            "K_r": (entry.attitude_gain_scale * self.K_r if entry.attitude_gain_scale != 1.0
                    else self.K_r).ravel(),
            "K_w": self.K_w.ravel(),
            "c": self.c,
            "gamma_m": self.gamma_m if entry.adapts_mass else 0.0,
            "gamma_J": self.gamma_J if entry.adapts_inertia else 0.0,
            "nominal_mass": self.nominal_mass,
            "nominal_inertia": self.nominal_inertia.ravel(),
            "mass_ball_centre": mc,
            "mass_ball_radius": mr,
            "mass_ball_eps": me,
            "inertia_ball_centres": jc.ravel(),
            "inertia_ball_radii": jr,
            "inertia_ball_eps": je,
            "theta_centres": tc,
            "theta_half_widths": tr,
            "theta_eps": te,
            "gravity": self.gravity,
            "rate_filter_tau": self.rate_filter_tau,
            "acc_filter_tau": self.acc_filter_tau,
            "max_w_d_dot": self.max_w_d_dot,
            "analytic_rates": 1.0 if self.rate_source == "analytic" else 0.0,
            "attitude_thrust_scale": self.attitude_thrust_scale,
            "singular_threshold": self.singular_threshold,
            "adapt_inertia_in_attitude_mode": 1.0 if self.adapt_inertia_in_attitude_mode else 0.0,
            "saturation_aware": 1.0 if self.saturation_aware else 0.0,
            "thrust_min": self.thrust_min,
            "thrust_max": self.thrust_max,
            "tan_max_tilt": math.tan(self.max_tilt) if self.max_tilt < math.pi / 2 else math.inf,
            "xi_transition": phi.ravel(),
            "xi_input": gam.ravel(),
            "xi_dt": float(dt),
            "model_allocation_inverse": (np.zeros(16) if af is None
                                         else np.asarray(af.allocation_inverse).ravel()),
            "rotor_thrust_min": 0.0 if af is None else af.rotor_thrust_min,
            "rotor_thrust_max": math.inf if af is None else af.rotor_thrust_max,
            "max_tilt_error": float(self.max_tilt_error),
            "horizontal_thrust_margin": float(self.horizontal_thrust_margin),
            "projected_thrust": 1.0 if entry.projected_thrust else 0.0,
            "mass_law": 1.0 if entry.adapts_mass else 0.0,
            "jump_acceleration": (self.thrust_max / self.ranges.mass_min + self.gravity
                                  if self.absorb_reference_jumps else math.inf),
        }
        missing = set(GAINS.names) - set(values)
        if missing or len(values) != len(GAINS.names):
            raise AssertionError(f"pack does not fill the gains {sorted(missing)}")
        g = np.zeros(GAINS.size)
        for name, value in values.items():
            g[GAINS.slice(name)] = value
        return g

    def augmented_error_filter(self, dt: float) -> tuple[np.ndarray, np.ndarray]:
        """``(Phi (6, 6), Gamma (6, 3))``: the exact zero-order-hold discretization over ``dt``
        of ``xi_p' = xi_v - K_p xi_p``, ``xi_v' = -K_v xi_v - xi_p + delta_a`` (the
        translational error dynamics of Theorem 1 driven by the saturation error)."""
        from scipy.linalg import expm

        dt = float(dt)
        if not (math.isfinite(dt) and dt > 0):
            raise ValueError(f"dt must be > 0, got {dt!r}")
        I = np.eye(3)
        M = np.zeros((9, 9))
        M[0:3, 0:3] = -self.K_p
        M[0:3, 3:6] = I
        M[3:6, 0:3] = -I
        M[3:6, 3:6] = -self.K_v
        M[3:6, 6:9] = I
        E = expm(M * dt)
        return E[0:6, 0:6].copy(), E[0:6, 6:9].copy()

    def describe(self) -> str:
        """One line per gain, for logs."""
        J = self.nominal_inertia
        kr = np.diag(self.K_r) / np.diag(J)
        kw = np.diag(self.K_w) / np.diag(J)
        return (
            f"{self.name}: K_p={np.diag(self.K_p)} 1/s, K_v={np.diag(self.K_v)} 1/s, "
            f"K_r={kr} J_nom, K_w={kw} J_nom, c={self.c} 1/s (bound {self.c_bound():.3g}), "
            f"gamma_m={self.gamma_m}, gamma_J={self.gamma_J}, projection={self.projection}, "
            f"rates={self.rate_source}, saturation_aware={self.saturation_aware} "
            f"(thrust [{self.thrust_min:.3g}, {self.thrust_max:.3g}] N, tilt "
            f"{math.degrees(self.max_tilt):.0f} deg, governor {self.max_tilt_error:.3g} rad)"
        )


#: Design constants of ``GeometricGains.for_airframe`` (per unit of the airframe's nominal
#: values; tuned once on the Mambo over the helix, policies/README.md).
DESIGN: dict = dict(K_p=1.3, K_v=1.6, kr=1500.0, kw=200.0, c=0.2, gamma_m_per_kg=0.03 / 0.063,
                    gamma_J=1e-2, max_w_d_dot=5.0, max_tilt=math.radians(30.0), xy_margin=0.3)
#: Explicit Crazyflie override (``GeometricGains.crazyflie()``): its 30 ms motor lag
#: destabilizes the large inertia gain (evidence in policies/README.md).
CRAZYFLIE_OVERRIDES: dict = dict(kw=150.0, gamma_J=1e-4 * 1.4e-5 / 5.82857e-5)
