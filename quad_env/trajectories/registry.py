"""The families by code (``decode``) and by name (``make_trajectory``), and ``warmup``."""

from __future__ import annotations

from typing import Callable

import numpy as np

from quad_env.trajectories.base import CODE_HOVER, TRAJ_OUT, TRAJ_PARAMS, Trajectory
from quad_env.trajectories.evaluator import (_eval_parallel, _eval_serial, eval_traj_batch,
                                             eval_traj_into)
from quad_env.trajectories.figure8 import Figure8
from quad_env.trajectories.flip import Flip
from quad_env.trajectories.helix import EllipticalHelix
from quad_env.trajectories.hover import Hover
from quad_env.trajectories.random_smooth import RandomSmooth
from quad_env.trajectories.sampler import _sample_parallel, _sample_serial

__all__ = ["FAMILIES", "decode", "make_trajectory", "trajectory_names", "warmup"]

#: every family; adding one: its module and an entry here (``docs/DESIGN.md``)
FAMILIES: tuple[type[Trajectory], ...] = (Hover, EllipticalHelix, Figure8, Flip, RandomSmooth)
_BY_CODE: dict[int, type[Trajectory]] = {cls.code: cls for cls in FAMILIES}


def decode(code: int, coeffs) -> Trajectory:
    """The trajectory object of an encoding (inverse of ``encode``).

    Raises:
        ValueError: unknown code or coefficients of the wrong length.
    """
    c = np.asarray(coeffs, dtype=np.float64)
    if c.shape != (TRAJ_PARAMS,):
        raise ValueError(f"coeffs must have shape ({TRAJ_PARAMS},), got {c.shape}")
    try:
        cls = _BY_CODE[int(code)]
    except KeyError:
        raise ValueError(f"unknown trajectory code {code}; known: {sorted(_BY_CODE)}") from None
    return cls._from_coeffs(c)


_FACTORIES: dict[str, Callable[..., Trajectory]] = {cls.name: cls.make for cls in FAMILIES}


def trajectory_names() -> list[str]:
    """Names accepted by ``make_trajectory``."""
    return list(_FACTORIES)


def make_trajectory(name: str, **kw) -> Trajectory:
    """Build a trajectory by name: ``"hover"``, ``"helix"``, ``"figure8"``, ``"flip"``
    (keyword arguments go to the class) or ``"random"`` (``RandomSmooth.sample``; ``seed`` and
    ``episode`` default to 0, the other keywords as ``sample`` takes them).

    Raises:
        KeyError: unknown name; the message lists the known names.
    """
    try:
        factory = _FACTORIES[name]
    except KeyError:
        raise KeyError(
            f"unknown trajectory {name!r}; known trajectories: {', '.join(_FACTORIES)}"
        ) from None
    return factory(**kw)


def warmup() -> None:
    """Compile (or load from the cache) every kernel with the argument types the environments
    use: ``eval_traj_batch`` and ``sample_random_smooth_into`` (serial and parallel, with (3,)
    and (N, 3) ``p0``), and the single-trajectory path of ``evaluate`` and
    ``RandomSmooth.sample``."""
    n = 2
    codes = np.empty(n, dtype=np.int64)
    coeffs = np.empty((n, TRAJ_PARAMS))
    seeds = np.zeros(n, dtype=np.uint64)
    from quad_env.trajectories.random_smooth import (DEFAULT_EXTENT, DEFAULT_INTENSITY_MIN,
                                                     DEFAULT_OMEGA_MAX, DEFAULT_OMEGA_MIN,
                                                     DEFAULT_YAW_MAX, DEFAULT_YAW_RATE_MAX)

    for p0 in (np.zeros(3), np.zeros((n, 3))):  # what the wrapper passes: a broadcast view
        for kernel in (_sample_serial, _sample_parallel):
            kernel(seeds, seeds, 2.0, 3.0, np.broadcast_to(p0, (n, 3)), 0.0, 0.0, DEFAULT_EXTENT,
                   DEFAULT_OMEGA_MIN, DEFAULT_OMEGA_MAX, DEFAULT_YAW_MAX, DEFAULT_YAW_RATE_MAX,
                   DEFAULT_INTENSITY_MIN, codes, coeffs)
    out = np.empty((n, TRAJ_OUT))
    eval_traj_batch(codes, coeffs, np.zeros(n), out)
    for kernel in (_eval_serial, _eval_parallel):
        kernel(codes, coeffs, np.zeros(n), out)
    eval_traj_into(np.int64(CODE_HOVER), coeffs[0], 0.0, out[0])
    for traj in (Hover(), EllipticalHelix(), Figure8(), Flip(), RandomSmooth.sample(0, 0)):
        traj.evaluate(0.0)
