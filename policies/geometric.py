"""The four geometric controllers as stable-baselines3 ``PolicyPredictor`` s.

``AdaptiveGeometricPolicy`` (the paper), ``LeeGeometricPolicy`` ([16]), ``LeeAdaptivePolicy``
([17] with the paper's adaptive-mass backstepping position loop) and ``LogMapGeometricPolicy``
([22]) share one implementation: observations (N, obs_dim) -> normalized actions (N, 4), with
the controller state (adaptive estimates, filter memories, diagnostics) carried in SB3's
``state`` as a float64 array (N, ``ST_DIM``). Rows where ``episode_start`` is True are reset
to the nominal estimates, so ``stable_baselines3.common.evaluation.evaluate_policy`` works
unchanged on single and vector environments.

Action types (the environment's ``action_type``; scaling by the NOMINAL airframe, as the env):

* ``thrust_torque``: ``a0 = 2 f / max_thrust - 1``, ``a_k = tau_k / max_torque_k``, not clipped
  (the plant's mixer decides what the rotors give). With ``yaw_limit`` (default) the wrench is
  first replaced by what the nominal rotors give under roll/pitch > thrust > yaw
  (``policies.allocation``, the one mixer with ``PRIORITY_THRUST``), so that a yaw demand never
  costs thrust.
* ``motor_speeds``: the policy applies a mixer with the priority roll/pitch > thrust > yaw to the
  nominal airframe and outputs normalized rotor speeds.
* ``ctbr``: collective thrust as above and body-rate commands from the attitude loop,
  ``w_cmd = w_db + k_att r_err`` (``k_att = diag(K_r)/diag(K_w)`` per axis, 1/s; the rate that
  makes ``r_err`` decay as ``exp(-k_att t)`` through ``r_err_dot = J_l^-1 (w_db - w)``), scaled by
  the env's ``ctbr_max_rates``. The env's inner rate loop then replaces the paper's torque law;
  the adaptive inertia law still runs but no longer acts.

The whole path obs -> action is one compiled call (``_predict_batch``).
"""

from __future__ import annotations

import math
from typing import Any, ClassVar

import numba as nb
import numpy as np

from quad_env import threads as _threads
from quad_env import validate
from quad_env.params import QuadrotorParams

from quad_env.records import OBS_LAYOUT

from policies import core, laws
from policies.allocation import WORK_DIM, AllocationModel, feasible_wrench_one, mix_priority_one
from policies.gains import GeometricGains
from policies.linalg import JIT
from policies.records import (CONTROLLER_STATE, IN_DIM, IN_FIELDS, IN_W, N_MATRICES, N_VECTORS,
                              OUT_AINV, OUT_DIM, OUT_FMAX, OUT_FMIN, OUT_KATT, OUT_KF, OUT_MAXF,
                              OUT_MAXTAU, OUT_MODE, OUT_NMAX, OUT_NMIN, OUT_RATE, OUT_YAWLIM,
                              ST_DIM, ST_RERR, ST_WERR)

__all__ = [
    "GeometricPolicy",
    "AdaptiveGeometricPolicy",
    "LeeGeometricPolicy",
    "LeeAdaptivePolicy",
    "LogMapGeometricPolicy",
    "DEFAULT_OBS_LAYOUT",
    "policy_class",
    "ACTION_TYPES",
]

_JIT = JIT

ACTION_TYPES = ("thrust_torque", "motor_speeds", "ctbr")

#: the environment's observation layout without options (``quad_env.records.OBS_LAYOUT``)
DEFAULT_OBS_LAYOUT: dict[str, slice] = dict(OBS_LAYOUT)


@nb.njit(**_JIT)
def _clip1(x):
    if x > 1.0:
        return 1.0
    if x < -1.0:
        return -1.0
    return x


@nb.njit(**_JIT)
def _predict_one(obs, idx, st, nst, g, dt, o, inp, wr, nr, V, M, act, mw):
    for k in range(IN_DIM):
        inp[k] = obs[idx[k]]
    core.control_one(inp, st, g, dt, wr, nst, V, M)
    mode = int(o[OUT_MODE])
    ainv = o[OUT_AINV:OUT_AINV + 16]
    if mode == 1:
        mix_priority_one(wr, ainv, o[OUT_FMIN], o[OUT_FMAX], o[OUT_KF], nr, mw)
        span = o[OUT_NMAX] - o[OUT_NMIN]
        for i in range(4):
            act[i] = _clip1(2.0 * (nr[i] - o[OUT_NMIN]) / span - 1.0)
        return
    if mode == 0 and o[OUT_YAWLIM] > 0.5:
        feasible_wrench_one(wr, ainv, o[OUT_FMIN], o[OUT_FMAX], mw)
    if mode == 0:  # not clipped: the plant's mixer decides what the rotors give
        act[0] = 2.0 * wr[0] / o[OUT_MAXF] - 1.0
        for k in range(3):
            act[1 + k] = wr[1 + k] / o[OUT_MAXTAU + k]
    else:
        act[0] = _clip1(2.0 * wr[0] / o[OUT_MAXF] - 1.0)
        for k in range(3):
            wdb = nst[ST_WERR + k] + inp[IN_W + k]
            act[1 + k] = _clip1((wdb + o[OUT_KATT + k] * nst[ST_RERR + k]) / o[OUT_RATE + k])


@nb.njit(inline="always", **_JIT)
def _row_bad(obs, st):
    """True when the observation row or the state row has a non-finite entry."""
    for k in range(obs.shape[0]):
        if not math.isfinite(obs[k]):
            return True
    for k in range(st.shape[0]):
        if not math.isfinite(st[k]):
            return True
    return False


# Each row is checked right before it is computed, inside the parallel loop (the separate
# serial pass over the batch that came first took 0.26 ms of a 3.4 ms call at N = 4096 on two
# threads). A bad row stops its block; the caller raises for the first one and discards the
# outputs.
@nb.njit(**_JIT)
def _predict_serial(obs, idx, st, nst, g, dt, o, act, inp, wr, nr, V, M, mw):
    for i in range(obs.shape[0]):
        if _row_bad(obs[i], st[i]):
            return i
        _predict_one(obs[i], idx, st[i], nst[i], g, dt, o, inp, wr, nr, V, M, act[i], mw)
    return -1


@nb.njit(parallel=True, **_JIT)
def _predict_parallel(obs, idx, st, nst, g, dt, o, act):
    n = obs.shape[0]
    nblocks = min(n, 64)
    first_bad = np.full(nblocks, n)
    for b in nb.prange(nblocks):
        inp = np.empty(IN_DIM)
        wr = np.empty(4)
        nr = np.empty(4)
        V = np.empty((N_VECTORS, 3))
        M = np.empty((N_MATRICES, 3, 3))
        mw = np.empty(WORK_DIM)
        lo = b * n // nblocks
        hi = (b + 1) * n // nblocks
        for i in range(lo, hi):
            if _row_bad(obs[i], st[i]):
                first_bad[b] = i
                break
            _predict_one(obs[i], idx, st[i], nst[i], g, dt, o, inp, wr, nr, V, M, act[i], mw)
    bad = first_bad.min()
    return bad if bad < n else -1


def _layout_indices(layout) -> tuple[np.ndarray, int]:
    """Column indices (IN_DIM,) of the controller inputs in an observation with ``layout``
    (name -> slice / (start, stop) / index array), and the observation width it implies."""
    idx = np.empty(IN_DIM, dtype=np.int64)
    width = 0
    for name, sl in layout.items():
        cols = _cols(sl)
        if cols.size:
            width = max(width, int(cols.max()) + 1)
    for name, (off, size) in IN_FIELDS.items():
        if name not in layout:
            raise ValueError(f"observation layout lacks {name!r} (has {sorted(layout)})")
        cols = _cols(layout[name])
        if cols.size != size:
            raise ValueError(f"observation field {name!r} has {cols.size} entries, expected {size}")
        idx[off:off + size] = cols
    return idx, width


def _cols(sl) -> np.ndarray:
    if isinstance(sl, slice):
        return np.arange(sl.start or 0, sl.stop, sl.step or 1)
    if isinstance(sl, tuple) and len(sl) == 2:
        return np.arange(int(sl[0]), int(sl[1]))
    return np.asarray(sl, dtype=np.int64).ravel()


def _env_attr(env, name: str, default: Any = None):
    """An attribute of an env, its ``unwrapped`` env, a wrapped vector env, an SB3 VecEnv
    (``get_attr``) or its ``config``; ``default`` if none has it."""
    seen = set()
    stack = [env]
    while stack:
        e = stack.pop(0)
        if e is None or id(e) in seen:
            continue
        seen.add(id(e))
        try:
            d = vars(e)
        except TypeError:
            d = {}
        try:
            if name in d or hasattr(type(e), name):
                return getattr(e, name)
        except Exception:  # noqa: BLE001 (a property that cannot be read here)
            pass
        cfg = d.get("config")
        if cfg is not None and hasattr(cfg, name):
            return getattr(cfg, name)
        for attr in ("unwrapped", "venv", "env"):
            try:
                sub = getattr(e, attr, None)
            except Exception:  # noqa: BLE001
                sub = None
            if sub is not None and sub is not e:
                stack.append(sub)
        get_attr = getattr(e, "get_attr", None)
        if callable(get_attr) and type(e).__module__.startswith(("stable_baselines3", "quad_env.sb3")):
            try:
                return get_attr(name, [0])[0]
            except Exception:  # noqa: BLE001
                pass
    return default


class GeometricPolicy:
    """Base class of the four controllers (choose one of the subclasses).

    Args:
        gains: ``GeometricGains`` (default ``GeometricGains.for_airframe(nominal_params)``, the
            airframe's one configuration, saturation-aware stage on).
        nominal_params: the airframe whose limits scale the actions (the env's
            ``nominal_params``); default the Mambo.
        ctrl_dt: control period (s), the step of the adaptive laws and of the numerical
            differentiation.
        obs_layout: name -> slice of the observation (default ``DEFAULT_OBS_LAYOUT``).
        action_type: ``"thrust_torque"``, ``"motor_speeds"`` or ``"ctbr"``.
        ctbr_max_rates: (3,) rad/s scaling of ``ctbr`` rate commands (required for ``ctbr``).
        yaw_limit: the output stage: the wrench the nominal rotors give under roll/pitch >
            thrust > yaw (``thrust_torque`` only; see ``policies.allocation``).
    """

    law: ClassVar[int] = -1
    name: ClassVar[str] = ""

    def __init__(
        self,
        gains: GeometricGains | None = None,
        *,
        nominal_params: QuadrotorParams | None = None,
        ctrl_dt: float = 0.005,
        obs_layout=None,
        action_type: str = "thrust_torque",
        ctbr_max_rates=None,
        yaw_limit: bool = True,
    ) -> None:
        if type(self).law not in core.LAW_NAMES:
            raise TypeError("GeometricPolicy is abstract: use one of its subclasses")
        p = QuadrotorParams.mambo() if nominal_params is None else nominal_params
        if not isinstance(p, QuadrotorParams):
            raise ValueError(f"nominal_params must be a QuadrotorParams, got {p!r}")
        if gains is None:
            gains = GeometricGains.for_airframe(p)
        if not isinstance(gains, GeometricGains):
            raise ValueError(f"gains must be a GeometricGains, got {type(gains).__name__}")
        ctrl_dt = float(ctrl_dt)
        if not (math.isfinite(ctrl_dt) and ctrl_dt > 0):
            raise ValueError(f"ctrl_dt must be > 0, got {ctrl_dt!r}")
        if action_type not in ACTION_TYPES:
            raise ValueError(f"unsupported action_type {action_type!r}; supported: {ACTION_TYPES}")
        self.gains = gains
        self.nominal_params = p
        self.ctrl_dt = ctrl_dt
        self.action_type = action_type
        self.obs_layout = dict(DEFAULT_OBS_LAYOUT if obs_layout is None else obs_layout)
        self._idx, self.obs_dim = _layout_indices(self.obs_layout)
        self._g = core.readonly(np.ascontiguousarray(gains.pack(self.law, ctrl_dt)))
        o = np.zeros(OUT_DIM)
        o[OUT_MODE] = ACTION_TYPES.index(action_type)
        o[OUT_MAXF] = p.max_thrust
        o[OUT_MAXTAU:OUT_MAXTAU + 3] = p.max_torque
        if action_type == "ctbr":
            if ctbr_max_rates is None:
                raise ValueError("action_type 'ctbr' needs ctbr_max_rates (the env's rate scaling)")
            rates = np.broadcast_to(np.asarray(ctbr_max_rates, dtype=np.float64), (3,))
            if not np.all(np.isfinite(rates)) or np.any(rates <= 0):
                raise ValueError(f"ctbr_max_rates must be 3 values > 0, got {ctbr_max_rates!r}")
            o[OUT_RATE:OUT_RATE + 3] = rates
        else:
            o[OUT_RATE:OUT_RATE + 3] = 1.0
        o[OUT_KATT:OUT_KATT + 3] = np.diag(gains.K_r) / np.diag(gains.K_w)
        o[OUT_YAWLIM] = 1.0 if yaw_limit else 0.0
        alloc = AllocationModel(p)
        o[OUT_FMIN], o[OUT_FMAX], o[OUT_KF] = alloc.fmin, alloc.fmax, alloc.k_f
        o[OUT_NMIN], o[OUT_NMAX] = alloc.n_min, alloc.n_max
        o[OUT_AINV:OUT_AINV + 16] = alloc.ainv
        self._o = o
        self.yaw_limit = bool(yaw_limit)
        self._inp = np.empty(IN_DIM)
        self._wr = np.empty(4)
        self._nr = np.empty(4)
        self._V, self._M = core.workspace()
        self._mw = np.empty(WORK_DIM)

    # ---- construction from an environment ----------------------------------------------------
    @classmethod
    def for_env(cls, env, gains: GeometricGains | None = None, **gain_overrides) -> "GeometricPolicy":
        """Build the controller for ``env`` (single, vector or SB3 vector env): observation
        layout, control period, nominal airframe and action type come from the env, and the
        default gains are ``GeometricGains.for_airframe(env.nominal_params)``: the same
        controller for every env of an airframe, whatever its scenario or track.
        ``gain_overrides`` are ``GeometricGains`` fields (or ``kr`` / ``kw`` multiples of the
        nominal inertia) applied to the airframe's defaults, or to ``gains``."""
        p = _env_attr(env, "nominal_params")
        if p is None:
            raise ValueError("env has no nominal_params (not a quad_env environment?)")
        layout = _env_attr(env, "obs_layout")
        ctrl_dt = _env_attr(env, "ctrl_dt")
        action_type = _env_attr(env, "action_type", "thrust_torque")
        if layout is None or ctrl_dt is None:
            raise ValueError("env must expose obs_layout and ctrl_dt")
        rates = _env_attr(env, "ctbr_max_rates") if action_type == "ctbr" else None
        if gains is None:
            # one configuration per airframe: the scenario (its name, track, uncertainty) is
            # deliberately not consulted
            gains = GeometricGains.for_airframe(p, **gain_overrides)
        elif gain_overrides:
            gains = gains.replace(**gain_overrides)
        pol = cls(gains, nominal_params=p, ctrl_dt=float(ctrl_dt), obs_layout=layout,
                  action_type=action_type, ctbr_max_rates=rates)
        space = _env_attr(env, "single_observation_space") or _env_attr(env, "observation_space")
        shape = getattr(space, "shape", None)
        if shape:
            width = shape[-1]
            if width < pol.obs_dim:
                raise ValueError(f"env observations have {width} entries, layout needs {pol.obs_dim}")
            pol.obs_dim = int(width)
        return pol

    # ---- state -----------------------------------------------------------------------------
    @property
    def packed_gains(self) -> np.ndarray:
        """The (G_DIM,) gains vector of the compiled core (read-only copy)."""
        g = self._g.copy()
        g.setflags(write=False)
        return g

    def initial_state(self, n: int = 1) -> np.ndarray:
        """(n, ST_DIM) controller state at reset (nominal estimates)."""
        return core.initial_state(n, self._g)

    def reset_state(self, state: np.ndarray, mask=None) -> np.ndarray:
        """A copy of ``state`` with the rows in ``mask`` (bool (N,), default all) reset."""
        st = np.array(state, dtype=np.float64, copy=True)
        m = np.ones(st.shape[0], dtype=bool) if mask is None else np.asarray(mask, dtype=bool)
        core.reset_rows(st, m, self._g)
        return st

    # ---- SB3 PolicyPredictor ----------------------------------------------------------------
    def predict(self, observation, state=None, episode_start=None, deterministic: bool = True):
        """Normalized actions for a batch of observations (SB3 ``PolicyPredictor``).

        Args:
            observation: (N, obs_dim) or (obs_dim,) observations.
            state: None (fresh controllers) or the (N, ST_DIM) array returned by the last call.
            episode_start: (N,) bool; rows that are True are reset before computing.
            deterministic: ignored (the controllers are deterministic).

        Returns:
            ``(actions, state)``: float32 (N, 4) (or (4,) for a 1-D observation) in [-1, 1],
            and the new (N, ST_DIM) controller state (a new array; the input is not modified).

        Raises:
            ValueError: wrong observation width or state shape, non-finite observation or state.
        """
        obs, single = validate.batch("observation", observation, self.obs_dim)
        if obs.dtype != np.float64 and obs.dtype != np.float32:
            obs = obs.astype(np.float64)
        obs = np.ascontiguousarray(obs)
        n = obs.shape[0]
        if state is None:
            st = core.initial_state(n, self._g)
        else:
            st = np.asarray(state, dtype=np.float64)
            if st.shape != (n, ST_DIM):
                raise ValueError(f"state must have shape ({n}, {ST_DIM}), got {st.shape} "
                                 "(pass state=None to start fresh controllers)")
            if episode_start is not None:
                es = np.asarray(episode_start, dtype=bool).reshape(-1)
                if es.shape != (n,):
                    raise ValueError(f"episode_start must have shape ({n},), got {np.shape(episode_start)}")
                if es.any():
                    st = np.array(st, copy=True)
                    core.reset_rows(st, es, self._g)
            st = np.ascontiguousarray(st)
        nst = np.empty((n, ST_DIM))
        act = np.empty((n, 4))
        if n >= core.PARALLEL_MIN_VEHICLES:
            bad = _threads.run_parallel(n, _predict_parallel, obs, self._idx, st, nst, self._g,
                                        self.ctrl_dt, self._o, act)
        else:
            bad = _predict_serial(obs, self._idx, st, nst, self._g, self.ctrl_dt, self._o, act,
                                  self._inp, self._wr, self._nr, self._V, self._M, self._mw)
        if bad >= 0:
            what = "observation" if not np.all(np.isfinite(obs[bad])) else "state"
            raise ValueError(f"non-finite {what} in row {bad}: refusing to compute an action")
        act = act.astype(np.float32)
        return (act[0] if single else act), nst

    __call__ = predict

    # ---- physical wrench (no normalization) ------------------------------------------------------
    def compute_wrench(self, observation, state=None):
        """``(wrench (N, 4) [f N, tau N m], new_state)`` of the controller law alone (before the
        output stage), for analysis."""
        obs = np.atleast_2d(np.asarray(observation, dtype=np.float64))
        if obs.shape[1] != self.obs_dim:
            raise ValueError(f"observation must have {self.obs_dim} entries, got {obs.shape[1]}")
        if not np.all(np.isfinite(obs)):
            raise ValueError("non-finite observation")
        inp = np.ascontiguousarray(obs[:, self._idx])
        st = core.initial_state(obs.shape[0], self._g) if state is None else state
        f, tau, nst = core.controller_step(inp, st, self._g, self.ctrl_dt)
        return np.column_stack([f, tau]), nst

    # ---- diagnostics ---------------------------------------------------------------------------
    def diagnostics(self, state) -> dict[str, np.ndarray]:
        """Per-vehicle quantities for figures from a controller ``state`` (N, ST_DIM):
        ``m_hat`` (N,) kg, ``J_hat`` (N, 3, 3) kg m^2, ``R_d`` (N, 3, 3), ``r_err`` (N, 3) rad,
        ``w_err`` (N, 3) rad/s, ``thrust`` (N,) N and ``torque`` (N, 3) N m commanded by the law,
        ``attitude_mode`` (N,), ``steps`` (N,) since reset, and the projection counters
        ``clamp_count_mass`` / ``clamp_count_inertia`` (discrete-time clamps),
        ``projection_active_mass`` / ``projection_active_inertia`` (steps with h > 0) and
        ``h_max_mass`` / ``h_max_inertia``."""
        st = np.atleast_2d(np.asarray(state, dtype=np.float64))
        if st.shape[1] != ST_DIM:
            raise ValueError(f"state must have shape (N, {ST_DIM}), got {st.shape}")
        n = st.shape[0]

        def field(name):
            return st[:, CONTROLLER_STATE.slice(name)]

        def scalar(name):
            return st[:, CONTROLLER_STATE.offset(name)].copy()

        wrench = field("wrench")
        return dict(
            m_hat=scalar("m_hat"),
            J_hat=field("J_hat").reshape(n, 3, 3).copy(),
            R_d=field("R_d").reshape(n, 3, 3).copy(),
            r_err=field("r_err").copy(),
            w_err=field("w_err").copy(),
            thrust=wrench[:, 0].copy(),
            torque=wrench[:, 1:4].copy(),
            **{name: scalar(name) for name in (
                "attitude_mode", "steps", "clamp_count_mass", "clamp_count_inertia",
                "projection_active_mass", "projection_active_inertia", "h_max_mass",
                "h_max_inertia")},
            xi=field("xi").copy(),
            bound_active=scalar("bound_active_count"),
        )

    def __repr__(self) -> str:
        return (f"{type(self).__name__}(action_type={self.action_type!r}, ctrl_dt={self.ctrl_dt}, "
                f"gains={self.gains.name!r})")


class AdaptiveGeometricPolicy(GeometricPolicy):
    """The paper's controller: backstepping thrust with adaptive mass, log-map attitude with
    ``J_l^-T``, adaptive inertia with the composite error, Gamma-projection on both."""

    law = laws.get("adaptive").code
    name = "adaptive"


class LeeGeometricPolicy(GeometricPolicy):
    """[16] Lee, Leok, McClamroch 2010: trace attitude error, nominal mass and inertia, PD
    position loop with gains matched to the backstepping loop."""

    law = laws.get("lee").code
    name = "lee"


class LeeAdaptivePolicy(GeometricPolicy):
    """[17] T. Lee's square-root attitude error with adaptive inertia, paired with the paper's
    adaptive-mass backstepping position loop (``equations.md`` section 7)."""

    law = laws.get("lee-adaptive").code
    name = "lee-adaptive"


class LogMapGeometricPolicy(GeometricPolicy):
    """[22] the log-map geometric tracking controller with nominal mass and inertia."""

    law = laws.get("logmap").code
    name = "logmap"


_MADE: dict[str, type[GeometricPolicy]] = {}


def policy_class(law) -> type[GeometricPolicy]:
    """The policy class of a registered law (name or code): the subclass its ``Law`` entry
    names, or one made from the entry (a law needs no class of its own).

    Raises:
        ValueError: unknown law (``policies.laws.get``).
    """
    entry = laws.get(law)
    cls = globals().get(entry.policy_class) if entry.policy_class else None
    if isinstance(cls, type) and issubclass(cls, GeometricPolicy) and cls.law == entry.code:
        return cls
    if entry.policy_class:
        raise ValueError(f"law {entry.name!r} names the policy class {entry.policy_class!r}, "
                         "which policies.geometric does not define for it")
    if entry.name not in _MADE:
        _MADE[entry.name] = type(f"GeometricPolicy[{entry.name}]", (GeometricPolicy,), dict(
            law=entry.code, name=entry.name, __doc__=entry.title, __module__=__name__))
    return _MADE[entry.name]
