"""The compiled evaluator: one kernel, ``eval_traj_into(code, coeffs, t, out)``, evaluates any
family's encoding at one time (dispatching on the code); ``eval_traj_batch`` does the same for
many vehicles at once (each its own kind and time). ``Trajectory.evaluate`` goes through the same
kernel, so single and vector environments see bit-identical references.

Adding a family: its module's ``_eval_<family>(c, t, out)`` kernel and one branch below (the
cached kernels recompile after the edit: ``quad_env._jit_cache``)."""

from __future__ import annotations

import numba as nb
import numpy as np

from quad_env.threads import row_kernels, run_rows
from quad_env.trajectories.base import (_JIT, _RD, CODE_FIGURE8, CODE_FLIP, CODE_HELIX,
                                        CODE_HOVER, CODE_RANDOM_SMOOTH, TRAJ_OUT, TRAJ_PARAMS)
from quad_env.trajectories.figure8 import _eval_figure8
from quad_env.trajectories.flip import _eval_flip
from quad_env.trajectories.helix import _eval_helix
from quad_env.trajectories.hover import _eval_hover
from quad_env.trajectories.random_smooth import _RS_START, _eval_random_smooth

__all__ = ["eval_traj_into", "eval_traj_batch", "start_time_of"]


@nb.njit(**_JIT)
def eval_traj_into(code, coeffs, t, out):
    """Evaluate one encoded trajectory at time ``t`` (s) into ``out`` (``TRAJ_OUT`` floats).

    Args:
        code: trajectory kind (``CODE_*``); an unknown code fills ``out`` with NaN.
        coeffs: (TRAJ_PARAMS,) float64 coefficients from ``Trajectory.encode()``.
        t: time (s).
        out: (TRAJ_OUT,) float64 output, laid out as the ``REF_*`` constants say.
    """
    for i in range(TRAJ_OUT):
        out[i] = 0.0
    out[_RD + 0] = 1.0
    out[_RD + 4] = 1.0
    out[_RD + 8] = 1.0
    if code == CODE_HOVER:
        _eval_hover(coeffs, t, out)
    elif code == CODE_HELIX:
        _eval_helix(coeffs, t, out)
    elif code == CODE_FIGURE8:
        _eval_figure8(coeffs, t, out)
    elif code == CODE_FLIP:
        _eval_flip(coeffs, t, out)
    elif code == CODE_RANDOM_SMOOTH:
        _eval_random_smooth(coeffs, t, out)
    else:
        for i in range(TRAJ_OUT):
            out[i] = np.nan


@nb.njit(**_JIT)
def start_time_of(code, coeffs):
    """When an encoded trajectory leaves its start point (s): the velocity step of a helix or
    figure-8, the end of a random smooth track's hold; NaN for kinds without one (hover, the
    flip)."""
    if code == CODE_HELIX or code == CODE_FIGURE8:
        return coeffs[3]
    if code == CODE_RANDOM_SMOOTH:
        return coeffs[_RS_START]
    return np.nan


#: one trajectory at the times ``t`` (``Trajectory.evaluate``; serial: one vehicle)
_eval_many = row_kernels("eval_times", "t, code, coeffs, out",
                         "eval_traj_into(code, coeffs, t[i], out[i])", globals())[0]
_eval_serial, _eval_parallel = row_kernels("eval_traj_batch", "codes, coeffs, t, out",
                                           "eval_traj_into(codes[i], coeffs[i], t[i], out[i])",
                                           globals())


def eval_traj_batch(codes, coeffs, t, out):
    """Evaluate ``N`` encoded trajectories, row ``i`` at its own time ``t[i]``.

    Each row is independent (a serial loop below ``quad_env.threads.PARALLEL_MIN_VEHICLES``
    rows, else ``prange``), so the result does not depend on the thread count and row ``i``
    equals ``eval_traj_into(codes[i], coeffs[i], t[i], out[i])`` bit for bit. Allocates
    nothing.

    Args:
        codes: (N,) int64 trajectory kinds.
        coeffs: (N, TRAJ_PARAMS) float64 coefficients.
        t: (N,) float64 times (s).
        out: (N, TRAJ_OUT) float64 output.

    Raises:
        ValueError: on mismatched shapes.
    """
    n = codes.shape[0]
    if coeffs.shape[0] != n or t.shape[0] != n or out.shape[0] != n:
        raise ValueError("eval_traj_batch: codes, coeffs, t and out need the same length N")
    if coeffs.shape[1] < TRAJ_PARAMS or out.shape[1] < TRAJ_OUT:
        raise ValueError("eval_traj_batch: coeffs must be (N, TRAJ_PARAMS), out (N, TRAJ_OUT)")
    run_rows(_eval_serial, _eval_parallel, codes, coeffs, t, out)
