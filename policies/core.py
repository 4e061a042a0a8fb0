"""The compiled controller: the paper's adaptive geometric controller and its baselines.

One njit kernel serves every registered law (``policies.laws``), batched over N independent
vehicles. It is a pure function

    (inputs (N, IN_DIM), ctrl_state (N, ST_DIM), gains (GAIN_DIM,), dt)
        -> (wrench (N, 4) = [f, tau_x, tau_y, tau_z], new ctrl_state (N, ST_DIM))

The three records are declared in ``policies.records``: ``inputs`` is the state estimate plus
the reference, the observation's entries ``position_error`` .. ``attitude_mode`` (``IN_*``);
``gains`` is what ``policies.gains.GeometricGains.pack(law)`` returns (``GAIN_*``; the law
code is one of its entries, so one packed gains vector fully defines a controller);
``ctrl_state`` holds the adaptive estimates, the filter memories of the numerically
differentiated desired rates, and the diagnostics (``ST_*``); ``initial_state`` builds it.

``control_one`` runs the controller's units in order (``../shared/equations.md``; NED
inertial frame, FRD body frame, thrust ``-f R e3``):

1. the position loop (``policies.position``: commanded acceleration, the saturation-aware
   thrust-vector bound and tilt governor, collective thrust, the paper's mass law),
2. the desired attitude and rates (``policies.desired``),
3. the attitude errors and the law's torque (``policies.laws``: one module per law; the
   inertia laws and the projection are in ``policies.adaptation``),
4. the saturation-aware output stage (``policies.saturation``: applied thrust, augmented-error
   mass law, the ``xi`` filter),

passing data through a per-thread workspace of named rows (``records.VECTORS`` /
``records.MATRICES``).

Attitude-only mode (``inputs[IN_MODE] > 0.5``): ``R_d, w_d, w_d_dot`` from the reference,
thrust ``attitude_thrust_scale * m_hat g`` (``m_nom g`` for [16]), mass law frozen, inertia
law frozen unless ``adapt_inertia_in_attitude_mode``. Why freeze it: the flip's ``w_d`` steps
from 0 to 4 pi rad/s, outside Assumption 1 (a C^3 reference), and with adaptation on the step
drove ``J_hat`` to 45x the true inertia within 0.1 s and the roll torque into sign-alternating
chatter at 22x the rotors' capacity (measured with ``evaluate.rollout.fly("flip")``); frozen,
the roll/yaw torque stays zero through the turn and the rotors saturate in 7 % of the segment
instead of 88 %. The saturation-aware stages are inactive in this mode.
"""

from __future__ import annotations

import math
import pkgutil

import numba as nb
import numpy as np

from quad_env import threads as _threads

from policies import laws as _laws
from policies.adaptation import CLAMP_TOL
from policies.desired import attitude_reference, desired_attitude, desired_rates
from policies.laws import (LAW_ADAPTIVE, LAW_LEE, LAW_LEE_ADAPTIVE, LAW_LOGMAP, LAW_NAMES,
                           attitude_law)
from policies.laws.base import attitude_errors
from policies.linalg import JIT, load33
from policies.position import position_loop
from policies.records import (GAIN_ATT_THRUST, GAIN_DIM, GAIN_GRAV, GAIN_JNOM, GAIN_JUMP_ACC, GAIN_LAW,
                              GAIN_MNOM, GAIN_PROJ_THRUST, GAIN_SAT, GAIN_SING, IN_ACC, IN_DIM,
                              IN_FIELDS, IN_JERK, IN_MODE, IN_PERR, IN_R, IN_RATT, IN_SNAP,
                              IN_VERR, IN_W, IN_WATT, IN_WDATT, IN_YAW, M_JHAT, M_R, M_RD,
                              M_RDPREV, N_MATRICES, N_VECTORS, ST_ACTIVE_J, ST_ACTIVE_M,
                              ST_CLAMP_J, ST_CLAMP_M, ST_DIM, ST_HMAX_J, ST_HMAX_M, ST_INIT,
                              ST_JHAT, ST_JUMPS, ST_MHAT, ST_MODE, ST_RDPREV, ST_RERR, ST_SAT, ST_STEPS,
                              ST_VPREV, ST_WDDF, ST_WDF, ST_WERR, ST_WRENCH, ST_XI, V_RERR, V_STATS_J,
                              V_STATS_M, V_TAU, V_W, V_WDDF, V_WDF, V_WERR, V_XI, V_Z, V_ZERO)
from policies.saturation import absorb_reference_jump, saturation_stage

__all__ = [
    "IN_DIM",
    "ST_DIM",
    "GAIN_DIM",
    "IN_FIELDS",
    "LAW_ADAPTIVE",
    "LAW_LEE",
    "LAW_LEE_ADAPTIVE",
    "LAW_LOGMAP",
    "LAW_NAMES",
    "CLAMP_TOL",
    "controller_step",
    "initial_state",
    "reset_rows",
    "control_batch",
    "readonly",
    "control_one",
    "workspace",
    "KERNEL_MODULES",
    # re-exported from policies.records (readers of controller inputs and state find them here)
    "IN_PERR", "IN_VERR", "IN_R", "IN_W", "IN_ACC", "IN_JERK", "IN_SNAP", "IN_YAW", "IN_RATT",
    "IN_WATT", "IN_WDATT", "IN_MODE", "ST_MHAT", "ST_JHAT", "ST_RDPREV", "ST_WDF", "ST_WDDF",
    "ST_INIT", "ST_RERR", "ST_WRENCH", "ST_CLAMP_M", "ST_CLAMP_J", "ST_ACTIVE_M", "ST_ACTIVE_J",
    "ST_HMAX_M", "ST_HMAX_J", "ST_STEPS", "ST_WERR", "ST_MODE", "ST_XI", "ST_SAT",
]

#: the modules whose code the compiled controller runs (what a cache of controller results,
#: e.g. ``evaluate.paper``'s code fingerprint, must hash): this one, its units and every law
KERNEL_MODULES: tuple[str, ...] = (
    "policies.core", "policies.records", "policies.linalg", "policies.position",
    "policies.desired", "policies.adaptation", "policies.saturation", "policies.allocation",
    "policies.laws",
    *sorted(f"policies.laws.{m.name}" for m in pkgutil.iter_modules(_laws.__path__)),
)

# Below this many vehicles the thread pool costs more than it saves.
PARALLEL_MIN_VEHICLES = _threads.PARALLEL_MIN_VEHICLES  # serial below (quad_env.threads)


def workspace() -> tuple[np.ndarray, np.ndarray]:
    """A fresh per-thread workspace ``(V (N_VECTORS, 3), M (N_MATRICES, 3, 3))``."""
    return np.empty((N_VECTORS, 3)), np.empty((N_MATRICES, 3, 3))


@nb.njit(inline="always", **JIT)
def _load_state(inp, st, V, M):
    """Copy what the kernel reads of ``st`` and ``inp`` into the workspace (``nst`` may alias
    ``st``, so nothing is read from it after the first write)."""
    load33(st, ST_JHAT, M[M_JHAT])
    load33(st, ST_RDPREV, M[M_RDPREV])
    wdf = V[V_WDF]
    wddf = V[V_WDDF]
    for i in range(3):
        wdf[i] = st[ST_WDF + i]
        wddf[i] = st[ST_WDDF + i]
    stats_m = V[V_STATS_M]
    stats_m[0] = st[ST_CLAMP_M]
    stats_m[1] = st[ST_ACTIVE_M]
    stats_m[2] = st[ST_HMAX_M]
    stats_j = V[V_STATS_J]
    stats_j[0] = st[ST_CLAMP_J]
    stats_j[1] = st[ST_ACTIVE_J]
    stats_j[2] = st[ST_HMAX_J]
    xi = V[V_XI:V_XI + 2].reshape(6)
    for i in range(6):
        xi[i] = st[ST_XI + i]
    load33(inp, IN_R, M[M_R])
    w = V[V_W]
    zero = V[V_ZERO]
    for i in range(3):
        w[i] = inp[IN_W + i]
        zero[i] = 0.0


@nb.njit(inline="always", **JIT)
def _store_state(inp, m_hat, steps, nsat, jumps, att_mode, out, nst, V, M):
    """Write the new controller state ``nst`` from the workspace and the wrench ``out``."""
    J_hat = M[M_JHAT]
    Rd = M[M_RD]
    nst[ST_MHAT] = m_hat
    for i in range(3):
        for j in range(3):
            nst[ST_JHAT + 3 * i + j] = J_hat[i, j]
            nst[ST_RDPREV + 3 * i + j] = Rd[i, j]
    wdf = V[V_WDF]
    wddf = V[V_WDDF]
    r = V[V_RERR]
    werr = V[V_WERR]
    for i in range(3):
        nst[ST_WDF + i] = wdf[i]
        nst[ST_WDDF + i] = wddf[i]
        nst[ST_RERR + i] = r[i]
        nst[ST_WERR + i] = werr[i]
    nst[ST_INIT] = 1.0
    for k in range(4):
        nst[ST_WRENCH + k] = out[k]
    stats_m = V[V_STATS_M]
    stats_j = V[V_STATS_J]
    nst[ST_CLAMP_M] = stats_m[0]
    nst[ST_CLAMP_J] = stats_j[0]
    nst[ST_ACTIVE_M] = stats_m[1]
    nst[ST_ACTIVE_J] = stats_j[1]
    nst[ST_HMAX_M] = stats_m[2]
    nst[ST_HMAX_J] = stats_j[2]
    nst[ST_STEPS] = steps + 1.0
    nst[ST_MODE] = 1.0 if att_mode else 0.0
    xi = V[V_XI:V_XI + 2].reshape(6)
    for i in range(6):
        nst[ST_XI + i] = xi[i]
    nst[ST_SAT] = nsat
    for i in range(3):
        nst[ST_VPREV + i] = inp[IN_VERR + i]
    nst[ST_JUMPS] = jumps


# --------------------------------------------------------------------------------------------
# one vehicle
# --------------------------------------------------------------------------------------------
@nb.njit(**JIT)
def control_one(inp, st, g, dt, out, nst, V, M):
    """Controller for one vehicle: reads ``inp`` (IN_DIM,), ``st`` (ST_DIM,), ``g``
    (GAIN_DIM,); writes the wrench ``out`` (4,) and the new state ``nst`` (ST_DIM,) (may alias
    ``st``). ``V`` (N_VECTORS, 3) and ``M`` (N_MATRICES, 3, 3) are the workspace."""
    m_hat = st[ST_MHAT]
    steps = st[ST_STEPS]
    nsat = st[ST_SAT]
    jumps = st[ST_JUMPS]
    # the last call flew the position loop: its velocity error is the one to difference
    prev_position = steps > 0.0 and st[ST_MODE] < 0.5
    initialized = st[ST_INIT] > 0.5
    _load_state(inp, st, V, M)
    att_mode = inp[IN_MODE] > 0.5
    sat_on = g[GAIN_SAT] > 0.5
    if not att_mode:
        f, m_hat_new, bounded, a_norm = position_loop(inp, g, m_hat, dt, V, M)
        if bounded:
            nsat += 1.0
        sgn = desired_attitude(V[V_Z], inp[IN_YAW], M[M_R], g[GAIN_SING], M[M_RD], V)
        desired_rates(inp, g, dt, sgn, a_norm, initialized, V, M)
    else:
        attitude_reference(inp, V, M)
        m_model = g[GAIN_MNOM] if g[GAIN_PROJ_THRUST] > 0.5 else m_hat
        f = g[GAIN_ATT_THRUST] * m_model * g[GAIN_GRAV]
        m_hat_new = m_hat
    attitude_errors(V, M)
    attitude_law(int(g[GAIN_LAW]), g, dt, att_mode, V, M)
    if sat_on and not att_mode:
        if prev_position and g[GAIN_JUMP_ACC] < math.inf and absorb_reference_jump(inp, g, dt, st, V):
            jumps += 1.0
        m_hat_new = saturation_stage(inp, g, f, m_hat_new, dt, V, M)
    tau = V[V_TAU]
    out[0] = f
    out[1] = tau[0]
    out[2] = tau[1]
    out[3] = tau[2]
    _store_state(inp, m_hat_new, steps, nsat, jumps, att_mode, out, nst, V, M)


@nb.njit(parallel=True, **JIT)
def _control_parallel(inp, st, g, dt, out, nst):
    n = inp.shape[0]
    nblocks = min(n, 64)
    for b in nb.prange(nblocks):
        V = np.empty((N_VECTORS, 3))
        M = np.empty((N_MATRICES, 3, 3))
        for i in range(b, n, nblocks):
            control_one(inp[i], st[i], g, dt, out[i], nst[i], V, M)


@nb.njit(**JIT)
def _control_serial(inp, st, g, dt, out, nst, V, M):
    for i in range(inp.shape[0]):
        control_one(inp[i], st[i], g, dt, out[i], nst[i], V, M)


_SCRATCH_V, _SCRATCH_M = workspace()


def readonly(gains: np.ndarray) -> np.ndarray:
    """``gains`` as a read-only array (a view when it is writable). The kernels see the gains
    read-only on every path: numba types a writable and a read-only array differently, and
    each kernel that takes the gains would compile twice (``control_one`` alone takes about
    35 s cold)."""
    if not gains.flags.writeable:
        return gains
    view = gains.view()
    view.setflags(write=False)
    return view


def control_batch(inputs, state, gains, dt, out, new_state):
    """Low-level entry (no checks): all arrays float64 C-contiguous; ``new_state`` may be
    ``state``. Parallel over vehicles from ``PARALLEL_MIN_VEHICLES`` on."""
    gains = readonly(gains)
    if inputs.shape[0] >= PARALLEL_MIN_VEHICLES:
        _threads.run_parallel(inputs.shape[0], _control_parallel, inputs, state, gains, dt, out,
                              new_state)
    else:
        _control_serial(inputs, state, gains, dt, out, new_state, _SCRATCH_V, _SCRATCH_M)


def controller_step(inputs, state, gains, dt, out=None, new_state=None):
    """One controller evaluation for N vehicles (pure: ``state`` is not modified unless it is
    passed as ``new_state``).

    Args:
        inputs: (N, IN_DIM) state estimate and reference (``IN_*`` layout).
        state: (N, ST_DIM) controller state (``initial_state``).
        gains: (GAIN_DIM,) packed gains (``GeometricGains.pack``).
        dt: control period (s): the step of the adaptive laws and of the numerical
            differentiation.

    Returns:
        ``(thrust (N,), torque (N, 3), new_state (N, ST_DIM))``.
    """
    inputs = np.ascontiguousarray(inputs, dtype=np.float64)
    state = np.ascontiguousarray(state, dtype=np.float64)
    gains = np.ascontiguousarray(gains, dtype=np.float64)
    if inputs.ndim != 2 or inputs.shape[1] != IN_DIM:
        raise ValueError(f"inputs must have shape (N, {IN_DIM}), got {inputs.shape}")
    n = inputs.shape[0]
    if state.shape != (n, ST_DIM):
        raise ValueError(f"state must have shape ({n}, {ST_DIM}), got {state.shape}")
    if gains.shape != (GAIN_DIM,):
        raise ValueError(f"gains must have shape ({GAIN_DIM},), got {gains.shape}")
    if not (dt > 0 and math.isfinite(dt)):
        raise ValueError(f"dt must be > 0, got {dt}")
    if out is None:
        out = np.empty((n, 4))
    if new_state is None:
        new_state = np.empty_like(state)
    control_batch(inputs, state, gains, float(dt), out, new_state)
    return out[:, 0], out[:, 1:], new_state


def initial_state(n: int, gains: np.ndarray) -> np.ndarray:
    """(n, ST_DIM) controller state at reset: estimates at the nominal values of ``gains``."""
    st = np.zeros((int(n), ST_DIM))
    reset_rows(st, np.ones(int(n), dtype=bool), gains)
    return st


def reset_rows(state: np.ndarray, mask: np.ndarray, gains: np.ndarray) -> None:
    """Reset the rows of ``state`` where ``mask`` is True (in place)."""
    idx = np.flatnonzero(mask)
    if idx.size == 0:
        return
    state[idx] = 0.0
    state[idx, ST_MHAT] = gains[GAIN_MNOM]
    state[idx, ST_JHAT : ST_JHAT + 9] = gains[GAIN_JNOM : GAIN_JNOM + 9]
    state[idx, ST_RDPREV : ST_RDPREV + 9] = np.eye(3).ravel()
