"""The reference sample's layout, the kind codes, and what every trajectory family shares: the
``Trajectory`` base class (encode / evaluate through the compiled evaluator), ``TrajectorySample``
and the encoding helpers. The layout is the record ``quad_env.records.REFERENCE``."""

from __future__ import annotations

from typing import ClassVar, NamedTuple

import numpy as np

from quad_env import validate
from quad_env.records import REFERENCE, TRAJ_OUT, TRAJ_PARAMS

__all__ = ["TRAJ_OUT", "TRAJ_PARAMS", "REF_POS", "REF_VEL", "REF_ACC", "REF_JERK", "REF_SNAP",
           "REF_YAW", "REF_YAW_RATE", "REF_YAW_ACC", "REF_ATT_MODE", "REF_RD", "REF_WD",
           "REF_WD_DOT", "CODE_HOVER", "CODE_HELIX", "CODE_FIGURE8", "CODE_FLIP",
           "CODE_RANDOM_SMOOTH", "TrajectorySample", "Trajectory"]

#: the compile options of the trajectory kernels
_JIT = dict(cache=True, nogil=True, error_model="numpy")

# --------------------------------------------------------------------------------------------
# Layout of one reference sample (quad_env.records.REFERENCE)
# --------------------------------------------------------------------------------------------
REF_POS, REF_VEL, REF_ACC, REF_JERK, REF_SNAP, REF_RD, REF_WD, REF_WD_DOT = (
    REFERENCE.slice(name) for name in ("position", "velocity", "acceleration", "jerk", "snap",
                                       "att_rotation", "att_rates", "att_acc"))
REF_YAW, REF_YAW_RATE, REF_YAW_ACC, REF_ATT_MODE = REFERENCE.offsets("yaw", "yaw_rate",
                                                                     "yaw_acc", "attitude_mode")

# integer offsets for the compiled code (numba does not take slice globals)
(_POS, _VEL, _ACC, _JERK, _SNAP, _YAW, _YAW_RATE, _YAW_ACC, _MODE, _RD, _WD,
 _WD_DOT) = REFERENCE.offsets()

CODE_HOVER = 1
CODE_HELIX = 2
CODE_FIGURE8 = 3
CODE_FLIP = 4
CODE_RANDOM_SMOOTH = 5


# --------------------------------------------------------------------------------------------
# Python API shared by the families
# --------------------------------------------------------------------------------------------
class TrajectorySample(NamedTuple):
    """Reference samples at ``T`` times (leading axis ``T``; inertial NED, SI units).

    Attributes:
        position, velocity, acceleration, jerk, snap: (T, 3) ``p_ref`` and its derivatives
            (m, m/s, m/s^2, m/s^3, m/s^4).
        yaw, yaw_rate, yaw_acc: (T,) ``psi_ref`` (rad) and derivatives (rad/s, rad/s^2).
        attitude_mode: (T,) 1.0 in attitude-only segments, else 0.0.
        R_d: (T, 3, 3) desired attitude of attitude-only segments (identity otherwise).
        w_d, w_d_dot: (T, 3) desired body rates (desired frame, rad/s) and their derivative
            (rad/s^2); zero outside attitude-only segments.
    """

    position: np.ndarray
    velocity: np.ndarray
    acceleration: np.ndarray
    jerk: np.ndarray
    snap: np.ndarray
    yaw: np.ndarray
    yaw_rate: np.ndarray
    yaw_acc: np.ndarray
    attitude_mode: np.ndarray
    R_d: np.ndarray
    w_d: np.ndarray
    w_d_dot: np.ndarray

    @classmethod
    def from_packed(cls, packed: np.ndarray) -> "TrajectorySample":
        """Split packed samples (T, TRAJ_OUT) into named fields (views, no copy)."""
        p = np.asarray(packed, dtype=np.float64)
        if p.ndim != 2 or p.shape[1] != TRAJ_OUT:
            raise ValueError(f"packed samples must have shape (T, {TRAJ_OUT}), got {p.shape}")
        return cls(
            position=p[:, REF_POS],
            velocity=p[:, REF_VEL],
            acceleration=p[:, REF_ACC],
            jerk=p[:, REF_JERK],
            snap=p[:, REF_SNAP],
            yaw=p[:, REF_YAW],
            yaw_rate=p[:, REF_YAW_RATE],
            yaw_acc=p[:, REF_YAW_ACC],
            attitude_mode=p[:, REF_ATT_MODE],
            R_d=p[:, REF_RD].reshape(-1, 3, 3),
            w_d=p[:, REF_WD],
            w_d_dot=p[:, REF_WD_DOT],
        )


def _finite(name: str, value, *, positive: bool = False, nonnegative: bool = False) -> float:
    return validate.number(name, value, positive=positive, nonnegative=nonnegative)


def _vec(name: str, value, n: int = 3) -> tuple:
    return tuple(float(x) for x in validate.vector(name, value, n))


def _mat(name: str, value, shape: tuple) -> tuple:
    return tuple(tuple(float(x) for x in row) for row in validate.array(name, value, shape))


class Trajectory:
    """Base class: a reference ``p_ref(t)``, ``psi_ref(t)`` (and attitude segments).

    Subclasses are frozen dataclasses that implement ``encode()``; evaluation always goes
    through the compiled ``eval_traj_into``.
    """

    code: ClassVar[int] = 0
    #: the family's name in ``make_trajectory``
    name: ClassVar[str] = ""

    @classmethod
    def make(cls, **kw) -> "Trajectory":
        """The trajectory ``make_trajectory(cls.name, **kw)`` builds: ``cls(**kw)``."""
        return cls(**kw)

    def encode(self) -> tuple[int, np.ndarray]:
        """``(code, coeffs)``: the kind and its (TRAJ_PARAMS,) float64 coefficients."""
        raise NotImplementedError

    @classmethod
    def _from_coeffs(cls, coeffs: np.ndarray) -> "Trajectory":
        raise NotImplementedError

    @property
    def duration_hint(self) -> float | None:
        """A natural end time (s) of the reference, or None when it has none."""
        return None

    def evaluate_packed(self, t) -> np.ndarray:
        """Packed samples (T, TRAJ_OUT) at times ``t`` (s; scalar or 1-D; scalar gives T = 1)."""
        tt = np.asarray(t, dtype=np.float64)
        if tt.ndim > 1:
            raise ValueError(f"t must be a scalar or a 1-D array, got shape {tt.shape}")
        tt = np.ascontiguousarray(np.atleast_1d(tt))
        from quad_env.trajectories.evaluator import _eval_many  # it imports the families

        code, coeffs = self.encode()
        out = np.empty((tt.shape[0], TRAJ_OUT))
        _eval_many(tt, np.int64(code), coeffs, out)
        return out

    def evaluate(self, t) -> TrajectorySample:
        """Reference at times ``t`` (s; scalar or 1-D array): a ``TrajectorySample`` whose
        arrays have a leading time axis (length 1 for a scalar ``t``)."""
        return TrajectorySample.from_packed(self.evaluate_packed(t))


def _check_fields(obj, *, vectors=(), finite=(), nonnegative=(), positive=()) -> None:
    """Validate the named fields of a frozen trajectory dataclass and store them as plain
    floats (``vectors``: tuples of 3 finite floats); ``ValueError`` naming the field."""
    set_ = lambda k, v: object.__setattr__(obj, k, v)  # noqa: E731 (frozen dataclass)
    for name in vectors:
        set_(name, _vec(name, getattr(obj, name)))
    for name in finite:
        set_(name, _finite(name, getattr(obj, name)))
    for name in nonnegative:
        set_(name, _finite(name, getattr(obj, name), nonnegative=True))
    for name in positive:
        set_(name, _finite(name, getattr(obj, name), positive=True))


def _coeffs(*values) -> np.ndarray:
    c = np.zeros(TRAJ_PARAMS)
    flat = []
    for v in values:
        if isinstance(v, tuple):
            for x in v:
                flat.extend(x if isinstance(x, tuple) else (x,))
        else:
            flat.append(v)
    c[: len(flat)] = flat
    return c

