"""Wind fields per vehicle: constant, sinusoidal, discrete 1-cos gusts and Dryden turbulence.

Everything is inertial NED (m/s): a wind *velocity* ``w(t)``, the velocity of the air mass; the
plant's aerodynamic terms see the air-relative velocity ``v - w`` (``docs/AERODYNAMICS.md``).
Components compose by addition (``Wind(Constant(...), Dryden(...), Gust(...))`` or ``a + b``)::

    w(t) = c                                         Constant(velocity=c)
         + A_k sin(2 pi f t + phi_k)                  Sinusoid(amplitude=A, frequency=f, phase=phi)
         + sum_j a_j (1 - cos(2 pi (t - t_j)/d_j))/2  Gust(start=t_j, duration=d_j, amplitude=a_j)
           (for t_j <= t <= t_j + d_j; peak a_j at mid-gust)
         + u d_u + v d_v + w_d e3                     Dryden(wind_speed_6m, altitude, heading)

Dryden turbulence (MIL-F-8785C, low altitude, as MIL-HDBK-1797 restates it): the components
along the mean wind (``u``), across it (``v``, horizontal) and vertical (``w``, down) are
stationary Gaussian processes with the one-sided power spectral densities (rad/s)::

    Phi_u(om) = sigma_u^2 (2 L_u / (pi V)) / (1 + (L_u om / V)^2)
    Phi_v(om) = sigma_v^2 (L_v / (pi V)) (1 + 3 (L_v om / V)^2) / (1 + (L_v om / V)^2)^2   (same for w)

with, for the altitude ``h`` in feet (low-altitude model; ``W20`` the wind speed at 20 ft = 6 m):
``L_w = h``, ``L_u = L_v = h / (0.177 + 0.000823 h)^1.2``, ``sigma_w = 0.1 W20``,
``sigma_u = sigma_v = sigma_w / (0.177 + 0.000823 h)^0.4``; ``V`` is the airspeed that carries
the frozen turbulence past the vehicle. The shaping filters are discretized exactly (the
covariance of the sampled process equals that of the continuous one: AR(1) for ``u``, the
exact 2-state transition and noise covariance for ``v`` and ``w``), sampled once per control
period and held; they start in their stationary distribution (no transient).

Randomness is counter-based (``quad_env.rng``, stream ``STREAM_WIND``): the gusts of a vehicle
are a function of its seed, episode and step only, the same in a batch of any size.

Presets (``PRESETS``, the env's ``wind="breeze"`` etc.; mean wind towards north, ``+x``):

=======  ===========  ==========================  ===================================
name     mean (m/s)   Dryden ``W20`` at 5 m       gusts / other
=======  ===========  ==========================  ===================================
calm     0            none                        none (aerodynamics still act)
breeze   2            2 m/s (sigma_u 0.39 m/s)    none
gusty    4            4 m/s (sigma_u 0.78 m/s)    1-cos, 3 m/s east at 20 s and 35 s (2 s)
storm    7            8 m/s (sigma_u 1.55 m/s)    1-cos, 5 m/s east at 15, 30, 45 s (1.5 s);
                                                  0.5 m/s vertical sinusoid at 0.2 Hz
=======  ===========  ==========================  ===================================
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from typing import Mapping

import numba as nb
import numpy as np

from quad_env import rng
from quad_env import validate
from quad_env.validate import number as _num

__all__ = [
    "Constant",
    "Sinusoid",
    "Gust",
    "Dryden",
    "Wind",
    "PRESETS",
    "wind_from_any",
    "dryden_parameters",
    "dryden_psd",
    "wind_series",
    "WIND_DIM",
    "MAX_GUSTS",
]

_JIT = dict(cache=True, nogil=True, error_model="numpy")

FT = 0.3048  #: metres per foot
MIN_ALTITUDE = 10.0 * FT  #: the low-altitude model's lower end (10 ft); lower altitudes use it
MIN_AIRSPEED = 0.5  #: smallest airspeed V for the frozen-turbulence time scale (m/s)
# the packed per-vehicle wind row (quad_env.records.WIND)
from quad_env.records import (  # noqa: E402
    GUSTD, MAX_GUSTS, SECOND_ORDER_FILTER, W_CONST, W_CU, W_CV, W_CW, W_DRY_DIR, W_DRY_L, W_DRY_ON,
    W_DRY_SIGMA, W_DRY_V, W_DT, W_GUST, W_NGUST, W_ON, W_OUT, W_SIN_AMP, W_SIN_OMEGA, W_SIN_PHASE,
    W_X, WIND_DIM,
)
# offsets inside a second-order coefficient block
_C_E, _C_HE, _C_Q00, _C_Q10, _C_Q11, _C_Y1, _C_Y2, _C_P00, _C_P10, _C_P11 = (
    SECOND_ORDER_FILTER.offsets())


# ---------------------------------------------------------------------------------------------
# Components
# ---------------------------------------------------------------------------------------------
def _vec3(name: str, value) -> tuple:
    return tuple(float(v) for v in validate.vector(name, value, 3, broadcast=True))


@dataclass(frozen=True)
class Constant:
    """A steady wind ``velocity`` (3,) (m/s, NED: the direction the air moves towards)."""

    velocity: tuple = (0.0, 0.0, 0.0)

    def __post_init__(self) -> None:
        object.__setattr__(self, "velocity", _vec3("Constant.velocity", self.velocity))


@dataclass(frozen=True)
class Sinusoid:
    """``amplitude_k sin(2 pi frequency t + phase_k)`` per axis: ``amplitude`` (3,) m/s,
    ``frequency`` Hz (>= 0), ``phase`` (3,) rad."""

    amplitude: tuple = (0.0, 0.0, 0.0)
    frequency: float = 0.0
    phase: tuple = (0.0, 0.0, 0.0)

    def __post_init__(self) -> None:
        s = lambda k, v: object.__setattr__(self, k, v)  # noqa: E731 (frozen dataclass)
        s("amplitude", _vec3("Sinusoid.amplitude", self.amplitude))
        s("frequency", _num("Sinusoid.frequency", self.frequency, lo=0.0))
        s("phase", _vec3("Sinusoid.phase", self.phase))


@dataclass(frozen=True)
class Gust:
    """A discrete 1-cos gust: from ``start`` (s) for ``duration`` (s, > 0) the wind gains
    ``amplitude (1 - cos(2 pi (t - start) / duration)) / 2``, peak ``amplitude`` (3,) m/s."""

    start: float
    duration: float
    amplitude: tuple

    def __post_init__(self) -> None:
        s = lambda k, v: object.__setattr__(self, k, v)  # noqa: E731 (frozen dataclass)
        s("start", _num("Gust.start", self.start, lo=0.0))
        s("duration", _num("Gust.duration", self.duration, positive=True))
        s("amplitude", _vec3("Gust.amplitude", self.amplitude))


@dataclass(frozen=True)
class Dryden:
    """Dryden turbulence (MIL-F-8785C low-altitude model, see the module docstring).

    Attributes:
        wind_speed_6m: ``W20``, the mean wind speed at 20 ft = 6.1 m (m/s), >= 0; it sets the
            intensities (``sigma_w = 0.1 W20``). Light turbulence is W20 = 15 kt (7.7 m/s).
        altitude: altitude ``h`` (m) of the scale lengths and intensities, > 0; below 10 ft
            (3.05 m) the 10 ft values are used (the low-altitude model's range).
        heading: direction the mean wind blows towards (rad, from north towards east): the
            ``u`` axis; ``v`` is 90 degrees to its right, ``w`` is down.
        airspeed: ``V`` (m/s) of the frozen-turbulence hypothesis (time scales ``L / V``);
            None: ``wind_speed_6m`` (the air carried past a hovering vehicle), at least 0.5.
    """

    wind_speed_6m: float
    altitude: float = 5.0
    heading: float = 0.0
    airspeed: float | None = None

    def __post_init__(self) -> None:
        s = lambda k, v: object.__setattr__(self, k, v)  # noqa: E731 (frozen dataclass)
        s("wind_speed_6m", _num("Dryden.wind_speed_6m", self.wind_speed_6m, lo=0.0))
        s("altitude", _num("Dryden.altitude", self.altitude, positive=True))
        s("heading", _num("Dryden.heading", self.heading))
        if self.airspeed is not None:
            s("airspeed", _num("Dryden.airspeed", self.airspeed, positive=True))

    @property
    def parameters(self) -> dict:
        """``sigma`` (3,) m/s, ``length`` (3,) m (u, v, w) and ``airspeed`` V (m/s)."""
        return dryden_parameters(self.wind_speed_6m, self.altitude, self.airspeed)


def dryden_parameters(wind_speed_6m: float, altitude: float, airspeed: float | None = None) -> dict:
    """Intensities ``sigma`` (u, v, w; m/s), scale lengths ``length`` (m) and airspeed ``V``
    of the MIL-F-8785C low-altitude model (formulas in feet, converted)."""
    h = max(float(altitude), MIN_ALTITUDE) / FT
    k = 0.177 + 0.000823 * h
    sigma_w = 0.1 * float(wind_speed_6m)
    sigma_u = sigma_w / k**0.4
    L_w = h * FT
    L_u = h / k**1.2 * FT
    V = float(wind_speed_6m) if airspeed is None else float(airspeed)
    return {"sigma": np.array([sigma_u, sigma_u, sigma_w]),
            "length": np.array([L_u, L_u, L_w]), "airspeed": max(V, MIN_AIRSPEED)}


def dryden_psd(omega, sigma: float, length: float, airspeed: float, axis: str) -> np.ndarray:
    """The specification's one-sided PSD (m^2/s^2 per rad/s) of axis ``"u"`` or ``"v"``/``"w"``
    at angular frequencies ``omega`` (rad/s)."""
    x = length * np.asarray(omega, dtype=np.float64) / airspeed
    if axis == "u":
        return sigma**2 * 2.0 * length / (math.pi * airspeed) / (1.0 + x * x)
    return sigma**2 * length / (math.pi * airspeed) * (1.0 + 3.0 * x * x) / (1.0 + x * x) ** 2


_COMPONENTS = (Constant, Sinusoid, Gust, Dryden)


class Wind:
    """A composition of wind components (any number of ``Constant`` s, at most one ``Sinusoid``,
    up to ``MAX_GUSTS`` ``Gust`` s, at most one ``Dryden``). ``Wind()`` is no wind.

    ``a + b`` composes two winds (or a wind and a component)."""

    def __init__(self, *components) -> None:
        flat = []
        for c in components:
            if isinstance(c, Wind):
                flat += list(c.components)
            elif isinstance(c, _COMPONENTS):
                flat.append(c)
            else:
                raise ValueError(f"wind components must be Constant, Sinusoid, Gust or Dryden, "
                                 f"got {c!r}")
        if sum(isinstance(c, Sinusoid) for c in flat) > 1:
            raise ValueError("a wind has at most one Sinusoid component")
        if sum(isinstance(c, Gust) for c in flat) > MAX_GUSTS:
            raise ValueError(f"a wind has at most {MAX_GUSTS} Gust components")
        if sum(isinstance(c, Dryden) for c in flat) > 1:
            raise ValueError("a wind has at most one Dryden component")
        self.components = tuple(flat)

    def __add__(self, other) -> "Wind":
        return Wind(self, other)

    __radd__ = __add__

    def __eq__(self, other) -> bool:
        return isinstance(other, Wind) and self.components == other.components

    __hash__ = None  # type: ignore[assignment]

    def __repr__(self) -> str:
        return f"Wind({', '.join(map(repr, self.components))})"

    @property
    def is_calm(self) -> bool:
        return not self.components

    @property
    def mean(self) -> np.ndarray:
        """Sum of the constant components (m/s)."""
        m = np.zeros(3)
        for c in self.components:
            if isinstance(c, Constant):
                m += c.velocity
        return m

    @property
    def dryden(self) -> Dryden | None:
        return next((c for c in self.components if isinstance(c, Dryden)), None)

    def pack(self, dt: float, out: np.ndarray | None = None) -> np.ndarray:
        """The ``WIND_DIM`` row the kernels read, for sample period ``dt`` (s); filter
        coefficients included, filter state zero (``wind_reset`` draws it)."""
        o = np.zeros(WIND_DIM) if out is None else out
        o[:] = 0.0
        o[W_DT] = dt
        if self.is_calm:
            return o
        o[W_ON] = 1.0
        o[W_CONST:W_CONST + 3] = self.mean
        gusts = [c for c in self.components if isinstance(c, Gust)]
        o[W_NGUST] = len(gusts)
        for j, g in enumerate(gusts):
            r = W_GUST + GUSTD * j
            o[r] = g.start
            o[r + 1] = g.duration
            o[r + 2:r + 5] = g.amplitude
        for c in self.components:
            if isinstance(c, Sinusoid):
                o[W_SIN_AMP:W_SIN_AMP + 3] = c.amplitude
                o[W_SIN_OMEGA] = 2.0 * math.pi * c.frequency
                o[W_SIN_PHASE:W_SIN_PHASE + 3] = c.phase
        d = self.dryden
        if d is not None:
            p = d.parameters
            set_dryden(o, p["sigma"], p["length"], p["airspeed"], d.heading)
        return o


def set_dryden(o: np.ndarray, sigma, length, airspeed: float, heading: float) -> None:
    """Write the Dryden settings of a packed row and derive its filter coefficients."""
    o[W_ON] = 1.0
    o[W_DRY_ON] = 1.0
    o[W_DRY_SIGMA:W_DRY_SIGMA + 3] = sigma
    o[W_DRY_L:W_DRY_L + 3] = length
    o[W_DRY_V] = airspeed
    o[W_DRY_DIR] = math.cos(heading)
    o[W_DRY_DIR + 1] = math.sin(heading)
    dryden_coefficients(o)


def _presets() -> dict[str, Wind]:
    east = (0.0, 1.0, 0.0)
    return {
        "calm": Wind(),
        "breeze": Wind(Constant((2.0, 0.0, 0.0)), Dryden(2.0, altitude=5.0, heading=0.0)),
        "gusty": Wind(Constant((4.0, 0.0, 0.0)), Dryden(4.0, altitude=5.0, heading=0.0),
                      Gust(20.0, 2.0, tuple(3.0 * np.array(east))),
                      Gust(35.0, 2.0, tuple(3.0 * np.array(east)))),
        "storm": Wind(Constant((7.0, 0.0, 0.0)), Dryden(8.0, altitude=5.0, heading=0.0),
                      Gust(15.0, 1.5, tuple(5.0 * np.array(east))),
                      Gust(30.0, 1.5, tuple(5.0 * np.array(east))),
                      Gust(45.0, 1.5, tuple(5.0 * np.array(east))),
                      Sinusoid((0.0, 0.0, 0.5), 0.2)),
    }


#: Named winds (see the module docstring's table).
PRESETS: dict[str, Wind] = _presets()


def wind_from_any(value) -> Wind:
    """None / ``"calm"`` -> no wind; a preset name; a ``Wind``; a component; a list of
    components or winds; a mapping ``{"constant": (3,), "sinusoid": {...}, "gusts": [{...}],
    "dryden": {...}}``."""
    if value is None:
        return Wind()
    if isinstance(value, Wind):
        return value
    if isinstance(value, str):
        if value not in PRESETS:
            raise ValueError(f"unknown wind preset {value!r}; known: {', '.join(PRESETS)}")
        return PRESETS[value]
    if isinstance(value, _COMPONENTS):
        return Wind(value)
    if isinstance(value, Mapping):
        known = {"constant", "sinusoid", "gusts", "dryden"}
        bad = sorted(set(value) - known)
        if bad:
            raise ValueError(f"unknown wind keys {bad}; known: {sorted(known)}")
        parts = []
        if "constant" in value:
            parts.append(Constant(value["constant"]))
        if "sinusoid" in value:
            parts.append(Sinusoid(**value["sinusoid"]))
        for g in value.get("gusts", ()):
            parts.append(Gust(**g))
        if "dryden" in value:
            parts.append(Dryden(**value["dryden"]))
        return Wind(*parts)
    if isinstance(value, (list, tuple)):
        return Wind(*[wind_from_any(v) if not isinstance(v, _COMPONENTS) else v for v in value])
    raise ValueError(f"wind must be None, a preset name ({', '.join(PRESETS)}), a Wind, a wind "
                     f"component, a list of them or a mapping, got {value!r}")


# ---------------------------------------------------------------------------------------------
# Compiled kernels
# ---------------------------------------------------------------------------------------------
@nb.njit(**_JIT)
def _second_order(o, c, sigma, length, V, h):
    """Exact discretization of ``H(s) = K (1 + sqrt(3) tau s) / (1 + tau s)^2`` (tau = L / V,
    K = sigma sqrt(tau / pi)) driven by white noise of intensity pi (so that the one-sided PSD
    of the output is ``|H(j om)|^2`` and its variance sigma^2). States z1' = -a z1 + n,
    z2' = -a z2 + z1, a = 1/tau; output y = K a (sqrt(3) z1 + (1 - sqrt(3)) a z2)."""
    a = V / length
    e = math.exp(-a * h)
    o[c + _C_E] = e
    o[c + _C_HE] = h * e
    e2 = e * e
    ah = a * h
    q = math.pi
    i0 = (1.0 - e2) / (2.0 * a)
    i1 = (1.0 - e2 * (1.0 + 2.0 * ah)) / (4.0 * a * a)
    i2 = (2.0 - e2 * (2.0 + 4.0 * ah + 4.0 * ah * ah)) / (8.0 * a * a * a)
    l00 = math.sqrt(q * i0)
    l10 = q * i1 / l00
    l11 = math.sqrt(max(q * i2 - l10 * l10, 0.0))
    o[c + _C_Q00] = l00
    o[c + _C_Q10] = l10
    o[c + _C_Q11] = l11
    # stationary covariance: q [[1/(2a), 1/(4a^2)], [1/(4a^2), 1/(4a^3)]]
    p00 = math.sqrt(q / (2.0 * a))
    p10 = q / (4.0 * a * a) / p00
    p11 = math.sqrt(max(q / (4.0 * a * a * a) - p10 * p10, 0.0))
    o[c + _C_P00] = p00
    o[c + _C_P10] = p10
    o[c + _C_P11] = p11
    K = sigma * math.sqrt(1.0 / (a * math.pi))
    sq3 = math.sqrt(3.0)
    o[c + _C_Y1] = K * a * sq3
    o[c + _C_Y2] = K * a * (1.0 - sq3) * a


@nb.njit(**_JIT)
def dryden_coefficients(o):
    """Filter coefficients of a packed row from its sigma, L, V and dt (in place)."""
    h = o[W_DT]
    V = o[W_DRY_V]
    a = math.exp(-V * h / o[W_DRY_L])
    o[W_CU] = a
    o[W_CU + 1] = o[W_DRY_SIGMA] * math.sqrt(max(1.0 - a * a, 0.0))
    _second_order(o, W_CV, o[W_DRY_SIGMA + 1], o[W_DRY_L + 1], V, h)
    _second_order(o, W_CW, o[W_DRY_SIGMA + 2], o[W_DRY_L + 2], V, h)


@nb.njit(**_JIT)
def set_random_dryden(o, wind_speed_6m, heading, altitude):
    """Kernel form of a ``Constant(wind_speed_6m along heading) + Dryden(wind_speed_6m,
    altitude, heading)`` row (the per-episode wind randomization); keeps the other components."""
    ch = math.cos(heading)
    sh = math.sin(heading)
    o[W_ON] = 1.0
    o[W_CONST] = wind_speed_6m * ch
    o[W_CONST + 1] = wind_speed_6m * sh
    o[W_CONST + 2] = 0.0
    h = max(altitude, MIN_ALTITUDE) / FT
    k = 0.177 + 0.000823 * h
    sigma_w = 0.1 * wind_speed_6m
    o[W_DRY_ON] = 1.0
    o[W_DRY_SIGMA] = sigma_w / k**0.4
    o[W_DRY_SIGMA + 1] = sigma_w / k**0.4
    o[W_DRY_SIGMA + 2] = sigma_w
    o[W_DRY_L] = h / k**1.2 * FT
    o[W_DRY_L + 1] = h / k**1.2 * FT
    o[W_DRY_L + 2] = h * FT
    o[W_DRY_V] = max(wind_speed_6m, MIN_AIRSPEED)
    o[W_DRY_DIR] = ch
    o[W_DRY_DIR + 1] = sh
    dryden_coefficients(o)


@nb.njit(**_JIT)
def wind_reset(o, key, episode):
    """Dryden states drawn from their stationary distribution (counter-based), output zero."""
    for k in range(3):
        o[W_OUT + k] = 0.0
    if o[W_DRY_ON] <= 0.0:
        for k in range(5):
            o[W_X + k] = 0.0
        return
    base = rng.STREAM_WIND + 16
    z = np.empty(5)
    for k in range(5):
        z[k] = rng.normal(key, episode, np.uint64(0), np.uint64(base + k))
    o[W_X] = o[W_DRY_SIGMA] * z[0]
    for j in range(2):
        c = W_CV if j == 0 else W_CW
        s = W_X + 1 + 2 * j
        n1 = z[1 + 2 * j]
        n2 = z[2 + 2 * j]
        o[s] = o[c + _C_P00] * n1
        o[s + 1] = o[c + _C_P10] * n1 + o[c + _C_P11] * n2


@nb.njit(inline="always", **_JIT)
def _normal_pair(prefix, index):
    """Two independent standard normals (Box-Muller, both branches) from the uniforms at
    ``index`` and ``index + 1`` of the wind stream (``prefix``: ``rng.hash_prefix`` of the
    vehicle's key, episode and step)."""
    u1 = rng.uniform_from_prefix(prefix, np.uint64(index))
    u2 = rng.uniform_from_prefix(prefix, np.uint64(index + 1))
    r = math.sqrt(-2.0 * math.log(u1))
    a = 2.0 * math.pi * u2
    return r * math.cos(a), r * math.sin(a)


@nb.njit(inline="always", **_JIT)
def _five_normals(key, episode, step):
    base = rng.STREAM_WIND
    prefix = rng.hash_prefix(key, episode, step)  # shared by the six uniforms of the step
    a, b = _normal_pair(prefix, base)
    c, d = _normal_pair(prefix, base + 2)
    e, _ = _normal_pair(prefix, base + 4)
    return a, b, c, d, e


@nb.njit(**_JIT)
def wind_step(o, key, episode, step, t):
    """The wind over the control period that starts at time ``t`` (s), step counter ``step``,
    into ``o[W_OUT:W_OUT+3]``; advances the Dryden filters by one period."""
    w0 = o[W_CONST]
    w1 = o[W_CONST + 1]
    w2 = o[W_CONST + 2]
    om = o[W_SIN_OMEGA]
    # (an axis without amplitude adds 0 * sin: skip its sine)
    if o[W_SIN_AMP] != 0.0:
        w0 += o[W_SIN_AMP] * math.sin(om * t + o[W_SIN_PHASE])
    if o[W_SIN_AMP + 1] != 0.0:
        w1 += o[W_SIN_AMP + 1] * math.sin(om * t + o[W_SIN_PHASE + 1])
    if o[W_SIN_AMP + 2] != 0.0:
        w2 += o[W_SIN_AMP + 2] * math.sin(om * t + o[W_SIN_PHASE + 2])
    for j in range(int(o[W_NGUST])):
        r = W_GUST + GUSTD * j
        s = t - o[r]
        d = o[r + 1]
        if 0.0 <= s <= d:
            f = 0.5 * (1.0 - math.cos(2.0 * math.pi * s / d))
            w0 += f * o[r + 2]
            w1 += f * o[r + 3]
            w2 += f * o[r + 4]
    if o[W_DRY_ON] > 0.0:
        x = W_X
        u = o[x]
        cv = W_CV
        cw = W_CW
        v = o[cv + _C_Y1] * o[x + 1] + o[cv + _C_Y2] * o[x + 2]
        w = o[cw + _C_Y1] * o[x + 3] + o[cw + _C_Y2] * o[x + 4]
        ch = o[W_DRY_DIR]
        sh = o[W_DRY_DIR + 1]
        w0 += ch * u - sh * v
        w1 += sh * u + ch * v
        w2 += w
        # advance: u AR(1); (z1, z2) <- e [[1, 0], [h, 1]] (z1, z2) + L n; the five normals
        # from three Box-Muller pairs (both the cosine and the sine of each pair)
        n0, n1, n2, n3, n4 = _five_normals(key, episode, step)
        o[x] = o[W_CU] * u + o[W_CU + 1] * n0
        z1 = o[x + 1]
        z2 = o[x + 2]
        o[x + 1] = o[cv + _C_E] * z1 + o[cv + _C_Q00] * n1
        o[x + 2] = o[cv + _C_HE] * z1 + o[cv + _C_E] * z2 + o[cv + _C_Q10] * n1 + o[cv + _C_Q11] * n2
        z1 = o[x + 3]
        z2 = o[x + 4]
        o[x + 3] = o[cw + _C_E] * z1 + o[cw + _C_Q00] * n3
        o[x + 4] = o[cw + _C_HE] * z1 + o[cw + _C_E] * z2 + o[cw + _C_Q10] * n3 + o[cw + _C_Q11] * n4
    o[W_OUT] = w0
    o[W_OUT + 1] = w1
    o[W_OUT + 2] = w2


@nb.njit(**_JIT)
def _series(o, key, episode, n, out):
    wind_reset(o, key, episode)
    dt = o[W_DT]
    for k in range(n):
        wind_step(o, key, episode, np.uint64(k), k * dt)
        for j in range(3):
            out[k, j] = o[W_OUT + j]


def wind_series(wind, dt: float, n_steps: int, seed: int = 0, episode: int = 0) -> np.ndarray:
    """(n_steps, 3) wind samples (m/s, NED) at ``t = k dt`` as the simulator draws them for a
    vehicle with ``seed`` (host helper for tests and plots)."""
    row = wind_from_any(wind).pack(float(dt))
    out = np.empty((int(n_steps), 3))
    _series(row, np.uint64(rng.seed_to_key(seed)), np.uint64(episode), int(n_steps), out)
    return out
