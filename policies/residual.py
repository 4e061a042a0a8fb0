"""Residual reinforcement learning on top of a controller (the adaptive one by default).

The learner acts with a *residual* ``a_res`` in ``[-1, 1]^4``; the action sent to the
environment is

    a = clip(a_base(obs) + g(obs) * scale * a_res, -1, 1)

where ``a_base`` is the base controller's normalized action (any policy of ``policies.make``,
by registry name, or any object with the ``predict`` protocol). The learner observes the
environment's observation followed by the base action (4 floats, clipped to ``[-1, 1]``) and,
optionally, the base controller's parameter estimates (``log(m_hat / m_nominal)`` and
``log(diag(J_hat) / diag(J_nominal))``, 4 floats). A residual of zero reproduces the base
controller exactly.

``g(obs)`` is 1 unless a ``gate = (r_p, r_v)`` is given (m, m/s); then

    g = min(1, |p - p_ref| / r_p + |v - p_ref_dot| / r_v)

from the observation's ``position_error`` and ``velocity_error`` entries (by name). With
``gate = (r_p, r_v, 1)`` the previewed errors count too (the env's ``preview_position`` and
``preview_velocity`` entries, ``obs_options={"preview_steps": K}``):
``g = min(1, max_j (|e_p(t + j dt)| / r_p + |e_v(t + j dt)| / r_v))`` over j = 0..K, so the gate
opens as soon as the reference is about to leave the vehicle (a velocity step ahead), and a
residual can act before it (as a feed-forward on the preview); it still vanishes on a
reference that the vehicle holds.
The gated residual fades out as the vehicle nears its reference (it vanishes on it), so the
learner reshapes large transients only (a start with a velocity step, a parameter jump) and no
learned bias can offset the steady state. Without a gate a learned residual
is never exactly zero: a bias of a few hundredths of the torque range already costs centimetres
of steady tracking error, a difference too small for the return to resolve.

**Command level** (``level="command"``): instead of adding to the base's normalized output
(where a saturated base clips the residual away), the residual shifts the base's *commands*
before its attitude loop and allocation: ``a_res[0:3] * scale[0:3]`` (m/s^2, inertial) is added
to the reference acceleration the base reads (its desired thrust vector moves by
``m_hat`` times it) and ``a_res[3] * scale[3]`` (rad/s) to the reference yaw rate (its desired
body rates), i.e. the base flies ``base(obs + delta(a_res))``. The base's own saturation logic
then realizes the shifted command (tilt rather than a clipped torque). A zero residual leaves
the observation bit for bit unchanged, so it reproduces the base exactly. ``smoothing = tau``
(s) low-passes the residual first (``r_f += dt / (tau + dt) (r - r_f)``, reset at episode
starts): the adaptive base is hypersensitive to step-to-step changes of its reference
acceleration (white noise of 0.09 m/s^2 std on one axis makes it crash on the helix after the
51x inertia jump and raises its nominal-helix MSE 100x, while constant shifts of 0.3 m/s^2 are
harmless and the same noise low-passed at tau = 0.05 s leaves its MSE unchanged), so
Gaussian exploration on this channel needs the filter. The learner then
observes the env's observation (and optionally the estimates) without a base action (the base
acts after the residual is chosen).

**Residual cost** (``penalty = w``, training wrappers only): the reward gets the term
``-w |clip(a_res, -1, 1)|^2`` (``info["reward_terms"]["residual"]``), on the learner's raw output,
before the gate and the low-pass. Where the gate is closed (or the base alone is best) the
residual has no effect on the return, so without this term the policy gradient there is pure
noise and the output drifts as a random walk; the network carries that drift into the states
where the gate opens (measured on the first command-level residuals: a constant output of
(0.13, 0.31, -0.47, 0) on the reference, 1.4 m/s^2 once the helix's velocity step opened the
gate, which then pushed the vehicle away from its reference). The cost gives those states a
consistent pull towards zero, the base.

* ``ResidualEnv(env, base="adaptive", scale=0.1)``: single-env ``gymnasium.Wrapper``.
* ``ResidualVectorEnv(vec_env, base="adaptive", scale=0.1)``: ``gymnasium.vector.VectorWrapper``
  for a (natively batched) vector env, in any autoreset mode; in ``SAME_STEP`` mode the
  terminal observations in ``infos["final_obs"]`` are augmented as well (with the base action
  the controller would have produced there), so value bootstrapping sees consistent inputs.
* ``ResidualPolicy(base, model, scale=0.1)``: the trained residual composed with its base for
  evaluation, with the stable-baselines3 ``predict`` protocol (batched or single observations,
  controller memory in ``state``, rows reset where ``episode_start`` is True), so
  ``stable_baselines3.common.evaluation.evaluate_policy`` runs it unchanged.

Nothing here imports torch: ``model`` is anything with ``predict(obs, deterministic=...)``.
"""

from __future__ import annotations

import copy
from typing import Any, Callable

import gymnasium as gym
import numpy as np

from quad_env import validate
from quad_env.records import OBS_DIM as _OBS_DIM
from quad_env.records import OBS_LAYOUT as _OBS_LAYOUT

__all__ = [
    "DEFAULT_SCALE",
    "ESTIMATE_DIM",
    "ResidualEnv",
    "ResidualVectorEnv",
    "ResidualPolicy",
    "make_base",
    "residual_observation_space",
]

#: Default residual scale: a full residual moves each normalized action by 0.1 (thrust: 5 % of
#: the nominal maximum thrust; torques: 10 % of what the nominal rotors can produce).
DEFAULT_SCALE = 0.1
#: Number of estimate features appended when ``include_estimates`` is on.
ESTIMATE_DIM = 4
#: Bound of the (log-ratio) estimate features.
ESTIMATE_BOUND = 10.0
#: Residual levels: "action" (added to the base's normalized action) or "command" (shifts the
#: base's reference acceleration and yaw rate, before its attitude loop and allocation).
LEVELS = ("action", "command")
#: Observation columns the command-level residual shifts: ``ref_acceleration`` and the yaw rate
#: (the second entry of ``ref_yaw``) of the env's observation layout.
COMMAND_COLUMNS = np.r_[np.arange(_OBS_DIM)[_OBS_LAYOUT["ref_acceleration"]],
                        np.arange(_OBS_DIM)[_OBS_LAYOUT["ref_yaw"]][1]]


def _gate_radii(gate) -> np.ndarray | None:
    """``(r_p, r_v, preview)`` as floats (``preview`` 0 or 1; 0 when only two are given)."""
    if gate is None:
        return None
    try:
        g = np.asarray(gate, dtype=np.float64)
    except (TypeError, ValueError):
        g = np.full(1, np.nan)
    if (g.shape not in ((2,), (3,)) or not np.all(np.isfinite(g)) or np.any(g[:2] <= 0)
            or (g.shape == (3,) and g[2] not in (0.0, 1.0))):
        raise ValueError(f"gate must be None, (position radius m, velocity radius m/s) with both "
                         f"> 0, or those and a preview flag 0 or 1, got {gate!r}")
    return np.append(g, 0.0) if g.shape == (2,) else g


def _preview_columns(obs_layout) -> tuple[np.ndarray, np.ndarray]:
    """The observation columns of the previewed position and velocity errors, (K, 3) each."""
    if not obs_layout or "preview_position" not in obs_layout or "preview_velocity" not in obs_layout:
        raise ValueError("a preview gate (gate[2] = 1) needs an env with the reference preview "
                         "(obs_options={'preview_steps': K}) and its obs_layout")
    pp, pv = obs_layout["preview_position"], obs_layout["preview_velocity"]
    return np.arange(pp.start, pp.stop).reshape(-1, 3), np.arange(pv.start, pv.stop).reshape(-1, 3)


def make_base(base: Any, env: Any) -> Any:
    """The base controller: ``policies.make(base, env)`` for a registry name, else ``base``
    itself (anything with ``predict(obs, state, episode_start, deterministic)``)."""
    if isinstance(base, str):
        import policies

        return policies.make(base, env)
    if not hasattr(base, "predict"):
        raise TypeError(f"base must be a registry name or have predict(), got {base!r}")
    return base


def _scale_vector(scale, dim: int) -> np.ndarray:
    s = np.asarray(scale, dtype=np.float64)
    if s.ndim == 0:
        s = np.full(dim, float(s))
    if s.shape != (dim,) or not np.all(np.isfinite(s)) or np.any(s < 0):
        raise ValueError(f"scale must be a non-negative number or a ({dim},) array, got {scale!r}")
    return s


def _action_box(space: gym.Space) -> gym.spaces.Box:
    if not isinstance(space, gym.spaces.Box) or len(space.shape) != 1:
        raise TypeError(f"residual RL needs a 1-D Box action space, got {space!r}")
    if not (np.all(space.low == -1.0) and np.all(space.high == 1.0)):
        raise ValueError(f"residual RL needs a normalized action space [-1, 1], got {space!r}")
    return space


def residual_observation_space(obs_space: gym.Space, act_dim: int,
                               include_estimates: bool = False,
                               level: str = "action") -> gym.spaces.Box:
    """The learner's observation space: the env's, then the base action (action level only),
    then (optionally) the estimate features."""
    if not isinstance(obs_space, gym.spaces.Box) or len(obs_space.shape) != 1:
        raise TypeError(f"residual RL needs a 1-D Box observation space, got {obs_space!r}")
    lows = [obs_space.low.astype(np.float32)]
    highs = [obs_space.high.astype(np.float32)]
    if level == "action":
        lows.append(-np.ones(act_dim, np.float32))
        highs.append(np.ones(act_dim, np.float32))
    if include_estimates:
        lows.append(np.full(ESTIMATE_DIM, -ESTIMATE_BOUND, np.float32))
        highs.append(np.full(ESTIMATE_DIM, ESTIMATE_BOUND, np.float32))
    return gym.spaces.Box(np.concatenate(lows), np.concatenate(highs), dtype=np.float32)


def _nominal(env: Any):
    for e in (env, getattr(env, "unwrapped", None)):
        if e is not None:
            try:
                p = getattr(e, "nominal_params")
            except AttributeError:
                continue
            if p is not None:
                return p
    get_attr = getattr(env, "get_attr", None)  # gymnasium's Sync/AsyncVectorEnv
    if get_attr is not None:
        try:
            return get_attr("nominal_params")[0]
        except Exception:
            return None
    return None


def _attr(env: Any, name: str):
    """``env.name`` or ``env.unwrapped.name``, the first that is set; None otherwise."""
    for e in (env, getattr(env, "unwrapped", None)):
        value = getattr(e, name, None) if e is not None else None
        if value:
            return value
    return None


def _obs_layout(env: Any) -> dict | None:
    layout = _attr(env, "obs_layout")
    return dict(layout) if layout else None


def _ctrl_dt(env: Any) -> float | None:
    dt = _attr(env, "ctrl_dt")
    return float(dt) if dt else None


class _Residual:
    """The arithmetic shared by the wrappers and ``ResidualPolicy``."""

    def _setup(self, base: Any, scale, act_dim: int, include_estimates: bool, nominal,
               gate=None, level: str = "action", smoothing: float = 0.0,
               ctrl_dt: float | None = None, obs_layout=None) -> None:
        sm = validate.number("smoothing (a time constant, s)", smoothing, nonnegative=True)
        if sm > 0.0 and level != "command":
            raise ValueError("smoothing applies to the command-level residual only")
        if sm > 0.0 and not (ctrl_dt and ctrl_dt > 0):
            raise ValueError("smoothing needs the env's ctrl_dt")
        self.smoothing = sm
        self._alpha = 1.0 if sm == 0.0 else float(ctrl_dt) / (sm + float(ctrl_dt))
        self._filt: np.ndarray | None = None
        if level not in LEVELS:
            raise ValueError(f"unknown residual level {level!r}; valid: {', '.join(LEVELS)}")
        if level == "command" and act_dim != COMMAND_COLUMNS.size:
            raise ValueError(f"a command-level residual has {COMMAND_COLUMNS.size} components, "
                             f"the action space {act_dim}")
        self.level = level
        self._start_now: np.ndarray | None = None
        self.base = base
        self.scale = _scale_vector(scale, act_dim)
        self.gate = _gate_radii(gate)
        self._preview = (_preview_columns(obs_layout)
                         if self.gate is not None and self.gate[2] == 1.0 else None)
        self._gate_now: np.ndarray | None = None
        self.act_dim = act_dim
        self.include_estimates = bool(include_estimates)
        if self.include_estimates:
            if nominal is None:
                raise ValueError("include_estimates needs the env's nominal_params")
            if not hasattr(base, "diagnostics"):
                raise ValueError("include_estimates needs a base controller with diagnostics()")
            self._m_nom = float(nominal.mass)
            self._J_nom = np.diag(np.asarray(nominal.inertia, dtype=np.float64)).copy()

    def _base_predict(self, obs: np.ndarray, state, episode_start: np.ndarray):
        a, state = self.base.predict(obs, state=state, episode_start=episode_start,
                                     deterministic=True)
        a = np.asarray(a)
        if a.ndim == 1:
            a = a[None]
        return a, state

    def _estimates(self, state, n: int) -> np.ndarray:
        d = self.base.diagnostics(state)
        m = np.asarray(d["m_hat"], dtype=np.float64).reshape(n)
        J = np.asarray(d["J_hat"], dtype=np.float64).reshape(n, 3, 3)
        Jd = np.diagonal(J, axis1=1, axis2=2)
        with np.errstate(divide="ignore", invalid="ignore"):
            feats = np.concatenate([np.log(m / self._m_nom)[:, None], np.log(Jd / self._J_nom)], axis=1)
        feats = np.nan_to_num(feats, nan=0.0, posinf=ESTIMATE_BOUND, neginf=-ESTIMATE_BOUND)
        return np.clip(feats, -ESTIMATE_BOUND, ESTIMATE_BOUND)

    def _observe_base(self, obs: np.ndarray, start: np.ndarray) -> None:
        """Wrappers: the base action (advancing the controller memory) and the gate for the
        observation ``obs``, both held for the step that follows. At the command level the
        base acts in the step (after the residual), so the observation and the episode-start
        flags are held instead (the memory rows of new episodes are reset now, so that the
        estimate features are the new episode's)."""
        self._gate_now = self._gate_factor(obs)
        if self.level == "command":
            self._obs_now = np.asarray(obs)
            start = np.asarray(start, dtype=bool).reshape(self._obs_now.shape[0])
            self._state = self._reset_rows(self._state, start)
            if self._filt is None or self._filt.shape[0] != start.shape[0]:
                self._filt = np.zeros((start.shape[0], self.act_dim))
            self._filt[start] = 0.0
            self._start_now = start if self._start_now is None else self._start_now | start
            self._base_action = np.zeros((self._obs_now.shape[0], self.act_dim), np.float32)
            return
        self._base_action, self._state = self._base_predict(obs, self._state, start)

    def _reset_rows(self, state, start: np.ndarray):
        if state is None or not start.any() or not hasattr(self.base, "reset_state"):
            return state
        return self.base.reset_state(state, start)

    def _smooth(self, residual: np.ndarray, filt: np.ndarray | None) -> np.ndarray:
        """The (low-passed, with ``smoothing``) clipped residual; ``filt`` the filter state
        (updated in place)."""
        r = np.clip(np.asarray(residual, dtype=np.float64), -1.0, 1.0)
        if self.smoothing == 0.0 or filt is None:
            return r
        filt += self._alpha * (r - filt)
        return filt.copy()

    def _command_obs(self, obs: np.ndarray, residual: np.ndarray,
                     gate: np.ndarray | None, filt: np.ndarray | None = None) -> np.ndarray:
        """The observation the base flies at the command level: ``obs`` with
        ``gate * scale * clip(residual)`` (low-passed with ``smoothing``, state ``filt``) added
        to the command columns (unchanged where that shift is zero, bit for bit)."""
        residual = np.asarray(residual)
        if residual.shape != (obs.shape[0], self.act_dim):
            raise ValueError(f"residual action must have shape ({self.act_dim},) per env, got "
                             f"{residual.shape}")
        if not np.all(np.isfinite(residual)):
            raise ValueError("residual action contains NaN or inf")
        d = self._smooth(residual, filt) * self.scale
        if gate is not None:
            d = d * gate
        out = np.array(obs, copy=True)
        cols = out[:, COMMAND_COLUMNS]
        out[:, COMMAND_COLUMNS] = np.where(d != 0.0, cols + d.astype(out.dtype), cols)
        return out

    def _command_step(self, residual: np.ndarray) -> np.ndarray:
        """Wrappers at the command level: the base's action for the held observation shifted
        by ``residual`` (advancing the controller memory)."""
        obs = self._command_obs(self._obs_now, residual, self._gate_now, self._filt)
        start = self._start_now
        self._start_now = None
        a, self._state = self._base_predict(obs, self._state, start)
        return np.clip(a, -1.0, 1.0).astype(np.float32, copy=False)

    def _gate_factor(self, obs: np.ndarray) -> np.ndarray | None:
        """``g(obs)`` per row, shape (n, 1); None without a gate."""
        if self.gate is None:
            return None
        o = np.asarray(obs, dtype=np.float64)
        p_err, v_err = _OBS_LAYOUT["position_error"], _OBS_LAYOUT["velocity_error"]
        if o.shape[1] < max(p_err.stop, v_err.stop):
            raise ValueError("a residual gate needs quad_env's observation layout (position "
                             "error, velocity error first)")
        g = (np.linalg.norm(o[:, p_err], axis=1) / self.gate[0]
             + np.linalg.norm(o[:, v_err], axis=1) / self.gate[1])
        if self._preview is not None:
            pp, pv = self._preview
            ahead = (np.linalg.norm(o[:, pp], axis=2) / self.gate[0]
                     + np.linalg.norm(o[:, pv], axis=2) / self.gate[1])
            g = np.maximum(g, ahead.max(axis=1))
        return np.minimum(1.0, g)[:, None]

    #: env observation columns the network reads (the layout it was trained on), None: all
    obs_index: np.ndarray | None = None

    def _augment(self, obs: np.ndarray, base_action: np.ndarray, state) -> np.ndarray:
        obs = obs if self.obs_index is None else np.asarray(obs)[:, self.obs_index]
        parts = [np.asarray(obs, dtype=np.float32)]
        if self.level == "action":
            parts.append(np.clip(base_action, -1.0, 1.0).astype(np.float32))
        if self.include_estimates and state is None:  # command level before the first step
            parts.append(np.zeros((obs.shape[0], ESTIMATE_DIM), np.float32))
        elif self.include_estimates:
            parts.append(self._estimates(state, obs.shape[0]).astype(np.float32))
        return np.concatenate(parts, axis=1)

    def _apply(self, base_action: np.ndarray, residual: np.ndarray,
               gate: np.ndarray | None = None) -> np.ndarray:
        """``clip(base + gate * scale * residual, -1, 1)`` in the base action's dtype (a zero
        residual gives back exactly the clipped base action)."""
        residual = np.asarray(residual)
        if residual.shape != base_action.shape:
            raise ValueError(f"residual action must have shape {base_action.shape[1:]} per env, "
                             f"got {residual.shape}")
        if not np.all(np.isfinite(residual)):
            raise ValueError("residual action contains NaN or inf")
        res = np.clip(residual.astype(np.float64), -1.0, 1.0) * self.scale
        if gate is not None:
            res = res * gate
        dtype = base_action.dtype if np.issubdtype(base_action.dtype, np.floating) else np.float32
        return np.clip(base_action + res.astype(dtype), -1.0, 1.0).astype(dtype, copy=False)


class _Charged:
    """The training wrappers' residual cost (module docstring, "Residual cost")."""

    def _set_penalty(self, penalty) -> None:
        self.penalty = validate.number("penalty", penalty, nonnegative=True)

    def _charge(self, rewards, residual: np.ndarray, info: dict, vector: bool):
        """``rewards - w |clip(a_res)|^2`` per row and ``info`` with the signed term in its
        ``reward_terms`` (a new dict; the vector env's ``_residual`` mask beside it); both
        unchanged when ``w = 0``."""
        if self.penalty == 0.0:
            return rewards, info
        r = np.clip(np.asarray(residual, dtype=np.float64), -1.0, 1.0)
        cost = self.penalty * np.einsum("ij,ij->i", r, r)
        if vector:
            rewards = np.asarray(rewards) - cost.astype(np.asarray(rewards).dtype)
        else:
            cost = float(cost[0])
            rewards = rewards - cost
        if "reward_terms" in info:
            info = dict(info)
            terms = {**info["reward_terms"], "residual": -cost}
            if vector:
                terms["_residual"] = np.ones(np.shape(cost), dtype=bool)
            info["reward_terms"] = terms
        return rewards, info


class ResidualEnv(gym.Wrapper, gym.utils.RecordConstructorArgs, _Residual, _Charged):
    """Single-env residual wrapper: action ``a_res`` in ``[-1, 1]^4``, applied action
    ``clip(base(obs) + scale * a_res, -1, 1)``; observation ``[obs, base_action(, estimates)]``.

    ``info`` gains ``base_action``, ``residual_action`` and ``applied_action`` after a step.

    Args:
        env: a quad_env env (or any env with a normalized 1-D Box action space).
        base: registry name (``"adaptive"``, ``"lee"``, ...) or a predict-protocol policy.
        scale: residual scale, a number or one per action component.
        include_estimates: append the base controller's mass/inertia estimate features.
        gate: None, ``(r_p, r_v)`` (m, m/s) or ``(r_p, r_v, 1)`` (the previewed errors count
            too): fade the residual out near the reference (see the module docstring).
        level: ``"action"`` (default) or ``"command"`` (see the module docstring).
        smoothing: low-pass time constant of the command-level residual (s), 0: none.
        penalty: weight ``w`` of the residual cost ``-w |a_res|^2`` in the reward (0: none;
            see the module docstring).
    """

    def __init__(self, env: gym.Env, base: Any = "adaptive", scale=DEFAULT_SCALE,
                 include_estimates: bool = False, gate=None, level: str = "action",
                 smoothing: float = 0.0, penalty: float = 0.0) -> None:
        gym.utils.RecordConstructorArgs.__init__(self, base=base, scale=scale,
                                                 include_estimates=include_estimates, gate=gate,
                                                 level=level, smoothing=smoothing,
                                                 penalty=penalty)
        self._set_penalty(penalty)
        gym.Wrapper.__init__(self, env)
        space = _action_box(env.action_space)
        self._setup(make_base(base, env), scale, space.shape[0], include_estimates, _nominal(env),
                    gate, level, smoothing, _ctrl_dt(env), _obs_layout(env))
        self.observation_space = residual_observation_space(env.observation_space, self.act_dim,
                                                            self.include_estimates, self.level)
        self.action_space = gym.spaces.Box(-1.0, 1.0, space.shape, dtype=np.float32)
        self._state = None
        self._base_action: np.ndarray | None = None

    def reset(self, *, seed=None, options=None):
        obs, info = self.env.reset(seed=seed, options=options)
        return self._observe(obs, True), info

    def _observe(self, obs, start: bool) -> np.ndarray:
        ob = np.asarray(obs)[None]
        self._observe_base(ob, np.array([start]))
        return self._augment(ob, self._base_action, self._state)[0]

    def step(self, action):
        if self._base_action is None:
            raise RuntimeError("call reset() before step()")
        res = np.asarray(action)
        res = res.reshape(1, -1) if res.ndim == 1 else res
        if self.level == "command":
            applied = self._command_step(res)
            base_action = applied[0]
        else:
            applied = self._apply(self._base_action, res, self._gate_now)
            base_action = self._base_action[0]
        obs, reward, terminated, truncated, info = self.env.step(applied[0])
        reward, info = self._charge(reward, res, info, vector=False)
        info = dict(info)
        info["base_action"] = base_action
        info["residual_action"] = np.asarray(action, dtype=np.float32)
        info["applied_action"] = applied[0]
        return self._observe(obs, False), reward, terminated, truncated, info


def _autoreset_mode(env) -> gym.vector.AutoresetMode:
    mode = env.metadata.get("autoreset_mode", gym.vector.AutoresetMode.NEXT_STEP)
    if isinstance(mode, str):
        for m in gym.vector.AutoresetMode:
            if mode in (m.value, m.name, m.name.lower()):
                return m
        raise ValueError(f"unknown autoreset mode {mode!r}")
    return mode


class ResidualVectorEnv(gym.vector.VectorWrapper, _Residual, _Charged):
    """Vector-env residual wrapper (one base controller batched over all sub-envs).

    Works in every autoreset mode of the wrapped env (``metadata["autoreset_mode"]``):
    the controller memory of a sub-env is reset when that sub-env starts a new episode
    (``NEXT_STEP``: on the step after the one that ended; ``SAME_STEP``: on the ending step, and
    ``infos["final_obs"]`` is augmented; ``DISABLED``: on ``reset(options={"reset_mask": m})``).
    Same arguments as ``ResidualEnv`` (``level``: ``"action"`` or ``"command"``; ``penalty``:
    the residual cost's weight).
    """

    def __init__(self, env: gym.vector.VectorEnv, base: Any = "adaptive", scale=DEFAULT_SCALE,
                 include_estimates: bool = False, gate=None, level: str = "action",
                 smoothing: float = 0.0, penalty: float = 0.0) -> None:
        self._set_penalty(penalty)
        gym.vector.VectorWrapper.__init__(self, env)
        space = _action_box(env.single_action_space)
        self._setup(make_base(base, env), scale, space.shape[0], include_estimates, _nominal(env),
                    gate, level, smoothing, _ctrl_dt(env), _obs_layout(env))
        self.single_observation_space = residual_observation_space(
            env.single_observation_space, self.act_dim, self.include_estimates, self.level)
        self.observation_space = gym.vector.utils.batch_space(self.single_observation_space,
                                                              self.num_envs)
        self.single_action_space = gym.spaces.Box(-1.0, 1.0, space.shape, dtype=np.float32)
        self.action_space = gym.vector.utils.batch_space(self.single_action_space, self.num_envs)
        self._mode = _autoreset_mode(env)
        self._state = None
        self._base_action: np.ndarray | None = None
        self._prev_done = np.zeros(self.num_envs, dtype=bool)

    def reset(self, *, seed=None, options=None):
        obs, info = self.env.reset(seed=seed, options=options)
        start = np.ones(self.num_envs, dtype=bool)
        if options and options.get("reset_mask") is not None and self._state is not None:
            start = np.asarray(options["reset_mask"], dtype=bool).reshape(self.num_envs)
            if self._mode == gym.vector.AutoresetMode.NEXT_STEP:
                start = start | self._prev_done
        if self._mode == gym.vector.AutoresetMode.NEXT_STEP:
            self._prev_done = self._prev_done & ~start
        self._observe_base(np.asarray(obs), start)
        return self._augment(np.asarray(obs), self._base_action, self._state), info

    def step(self, actions):
        if self._base_action is None:
            raise RuntimeError("call reset() before step()")
        res = np.asarray(actions).reshape(self._base_action.shape)
        if self.level == "command":
            applied = self._command_step(res)
        else:
            applied = self._apply(self._base_action, res, self._gate_now)
        obs, rewards, terminations, truncations, infos = self.env.step(applied)
        obs = np.asarray(obs)
        rewards, infos = self._charge(rewards, res, infos, vector=True)
        done = np.logical_or(terminations, truncations)
        if self._mode == gym.vector.AutoresetMode.SAME_STEP:
            if np.any(done) and "final_obs" in infos:
                infos = dict(infos)
                infos["final_obs"] = self._augment_final(infos, done, obs)
            start = done
        elif self._mode == gym.vector.AutoresetMode.NEXT_STEP:
            start = self._prev_done
            self._prev_done = done.copy()
        else:
            start = np.zeros(self.num_envs, dtype=bool)
        self._observe_base(obs, start)
        return (self._augment(obs, self._base_action, self._state), rewards, terminations,
                truncations, infos)

    def _augment_final(self, infos: dict, done: np.ndarray, obs: np.ndarray):
        """Augment the terminal observations with the base action the controller (continuing
        its episode, on a copy of its memory) would produce there."""
        final = infos["final_obs"]
        mask = np.asarray(infos.get("_final_obs", done), dtype=bool)
        rows = np.array(obs, dtype=np.float32, copy=True)
        for i in np.flatnonzero(mask):
            rows[i] = np.asarray(final[i], dtype=np.float32)
        if self.level == "command":  # no base action in the learner's observation
            aug = self._augment(rows, None, self._state)
        else:
            st = copy.deepcopy(self._state)
            a, st = self._base_predict(rows, st, np.zeros(self.num_envs, dtype=bool))
            aug = self._augment(rows, a, st)
        if isinstance(final, np.ndarray) and final.dtype != object:
            out = np.zeros((self.num_envs, aug.shape[1]), dtype=np.float32)
            out[mask] = aug[mask]
            return out
        out = np.empty(self.num_envs, dtype=object)
        for i in range(self.num_envs):
            out[i] = aug[i] if mask[i] else None
        return out


class ResidualPolicy(_Residual):
    """A trained residual composed with its base controller (``predict`` protocol).

    ``predict(obs, state, episode_start, deterministic)`` computes the base action (controller
    memory in ``state``, reset where ``episode_start`` is True), builds the residual
    observation exactly as the training wrappers do, normalizes it with ``normalize`` (the
    training run's observation statistics, if any), asks ``model.predict`` for the residual and
    returns ``clip(base + gate * scale * residual, -1, 1)``.

    Args:
        base: a predict-protocol policy (use ``make_base(name, env)`` for a registry name).
        model: anything with ``predict(obs, deterministic=...) -> (action, _)`` (an SB3 model),
            or a callable ``obs -> action``.
        scale: the residual scale used in training.
        include_estimates: as in training.
        nominal: the env's ``nominal_params`` (needed with ``include_estimates``).
        normalize: ``obs -> normalized obs`` applied before ``model`` (or None).
        gate: the training run's gate (None, ``(r_p, r_v)`` or ``(r_p, r_v, preview)``).
        level: the training run's residual level (``"action"`` or ``"command"``).
        smoothing, ctrl_dt: the training run's residual low-pass time constant (s) and the
            env's control period (s), command level only.
        obs_layout: the env's observation layout (``env.obs_layout``; a preview gate needs it).
    """

    def __init__(self, base: Any, model: Any, scale=DEFAULT_SCALE, include_estimates: bool = False,
                 nominal=None, normalize: Callable[[np.ndarray], np.ndarray] | None = None,
                 act_dim: int = 4, gate=None, level: str = "action", smoothing: float = 0.0,
                 ctrl_dt: float | None = None, obs_layout=None) -> None:
        self._setup(base, scale, act_dim, include_estimates, nominal, gate, level, smoothing,
                    ctrl_dt, obs_layout)
        self.model = model
        self.normalize = normalize

    def _residual(self, aug: np.ndarray, deterministic: bool) -> np.ndarray:
        x = self.normalize(aug) if self.normalize is not None else aug
        if hasattr(self.model, "predict"):
            a, _ = self.model.predict(x, deterministic=deterministic)
        else:
            a = self.model(x)
        return np.asarray(a).reshape(aug.shape[0], self.act_dim)

    def predict(self, observation, state=None, episode_start=None, deterministic: bool = True):
        obs = np.asarray(observation)
        single = obs.ndim == 1
        if single:
            obs = obs[None]
        n = obs.shape[0]
        if episode_start is None:
            episode_start = np.full(n, state is None)
        episode_start = np.asarray(episode_start, dtype=bool).reshape(n)
        if self.level == "command":
            # as the wrappers: reset new episodes' memory rows, residual from the observation
            # (and the estimates), then the base on the shifted observation; with smoothing
            # the state is (base state, filter state)
            filt = None
            if self.smoothing > 0.0:
                state, filt = state if state is not None else (None, None)
                filt = np.zeros((n, self.act_dim)) if filt is None else np.array(filt, copy=True)
                filt[episode_start] = 0.0
            state = self._reset_rows(state, episode_start)
            res = self._residual(self._augment(obs, None, state), deterministic)
            shifted = self._command_obs(obs, res, self._gate_factor(obs), filt)
            a, state = self._base_predict(shifted, state, episode_start)
            a = np.clip(a, -1.0, 1.0).astype(np.float32, copy=False)
            if self.smoothing > 0.0:
                state = (state, filt)
            return (a[0] if single else a), state
        base_action, state = self._base_predict(obs, state, episode_start)
        aug = self._augment(obs, base_action, state)
        applied = self._apply(base_action, self._residual(aug, deterministic),
                              self._gate_factor(obs))
        return (applied[0] if single else applied), state

    def diagnostics(self, state):
        """The base controller's diagnostics."""
        if isinstance(state, tuple):  # (base state, residual filter state)
            state = state[0]
        return self.base.diagnostics(state)
