"""Closed-loop rollouts of a controller through the environment's compiled core.

``fly(scenario, controller)`` flies a scenario with a geometric controller (``policies.make``)
and returns time series. It is the same closed loop that users, ``evaluate compare`` and the
learned-policy rows fly: the vector environment's kernel (plant, mixer and saturation, motor
lag, parameter events, IMU, attitude filter, wind), with the controller acting on the
environment's observation. The controller's thrust-torque action goes unclipped to the plant's
mixer, whose priority decides what the rotors give (``quad_env.envs.task._command``).

Timing: sample ``k`` of every series is the state at ``t_k = k ctrl_dt`` and the command
computed from its observation; ``applied_wrench[k]`` and ``saturated[k]`` belong to the period
that follows.

A vehicle is marked diverged (and parked at hover thrust, its records meaningless from then on)
when its episode terminates: position error beyond ``DIVERGED_ERROR`` or a non-finite state.
"""

from __future__ import annotations

from typing import Any

import numpy as np

from quad_env import records as rec

__all__ = ["fly", "tracking_mse", "DIVERGED_ERROR"]

#: a vehicle whose position error exceeds this (m) is marked diverged and no longer flown
DIVERGED_ERROR = 100.0
#: limits of the rollout env beyond which a vehicle is not stopped (the paper's flip spins at
#: 4 pi rad/s; the paper's simulator has no ground)
_NO_LIMIT = 1e9


def _scenario(s):
    from quad_env import scenarios

    if isinstance(s, str):
        return scenarios.get(s)
    if isinstance(s, scenarios.Scenario):
        return s
    raise ValueError(f"scenario must be a registered name or a Scenario, got {s!r}")


def _broadcast(name, value, default, shape, n):
    v = np.asarray(default if value is None else value, dtype=np.float64)
    try:
        return np.broadcast_to(v, (n,) + shape).copy()
    except ValueError:
        raise ValueError(f"{name} must broadcast to ({n}, {shape}), got shape {v.shape}") from None


def _make_env(sc, n, duration, estimator, ctrl_dt, substeps, params):
    from quad_env.envs.vector_env import QuadrotorVectorEnv

    steps = int(round(duration / ctrl_dt))
    env = QuadrotorVectorEnv(
        n, sc, max_episode_steps=steps + 1, autoreset_mode="Disabled", estimator=estimator,
        ctrl_freq=1.0 / ctrl_dt, sim_freq=substeps / ctrl_dt, params=params,
        max_position_error=DIVERGED_ERROR, max_velocity_error=_NO_LIMIT,
        max_body_rate=_NO_LIMIT, ground_altitude=None)
    return env, steps


def _initial_state(sc, n, initial_position, initial_velocity, initial_rotation,
                   initial_body_rates) -> dict[str, np.ndarray] | None:
    given = {"position": initial_position, "velocity": initial_velocity,
             "rotation": initial_rotation, "body_rates": initial_body_rates}
    if all(v is None for v in given.values()):
        return None
    defaults = {"position": (sc.initial_position, (3,)), "velocity": (sc.initial_velocity, (3,)),
                "rotation": (sc.initial_rotation, (3, 3)),
                "body_rates": (sc.initial_body_rates, (3,))}
    return {k: _broadcast(f"initial_{k}", given[k], d, shape, n)
            for k, (d, shape) in defaults.items()}


class _Recorder:
    """Time series of a rollout, every ``every``-th sample."""

    FIELDS = {"position": (3,), "velocity": (3,), "rotation": (3, 3), "body_rates": (3,),
              "ref_position": (3,), "ref_velocity": (3,), "ref_yaw": (), "attitude_mode": (),
              "thrust_cmd": (), "torque_cmd": (3,), "applied_wrench": (4,), "saturated": (),
              "m_hat": (), "J_hat": (3, 3), "R_d": (3, 3), "r_err": (3,), "w_err": (3,),
              "xi": (6,), "bound_active": (), "true_mass": (), "true_inertia": (3, 3)}

    def __init__(self, steps: int, n: int, ctrl_dt: float, every: int, on: bool):
        self.keep = list(range(0, steps + 1, max(1, int(every)))) if on else []
        self.slot = {k: j for j, k in enumerate(self.keep)}
        nk = len(self.keep)
        self.data = {k: np.zeros((nk, n) + s, dtype=bool if k == "saturated" else np.float64)
                     for k, s in self.FIELDS.items()} if on else {}
        self.states: list[np.ndarray] = []
        if on:
            self.data["t"] = np.asarray(self.keep, dtype=np.float64) * ctrl_dt

    def sample(self, k: int, info: dict, st: np.ndarray) -> None:
        j = self.slot.get(k)
        if j is None:
            return
        d = self.data
        s, r = info["state"], info["reference"]
        d["position"][j] = s["position"]
        d["velocity"][j] = s["velocity"]
        d["rotation"][j] = s["rotation"]
        d["body_rates"][j] = s["body_rates"]
        d["ref_position"][j] = r["position"]
        d["ref_velocity"][j] = r["velocity"]
        d["ref_yaw"][j] = r["yaw"]
        d["attitude_mode"][j] = r["attitude_mode"]
        d["true_mass"][j] = info["true_mass"]
        d["true_inertia"][j] = info["true_inertia"]
        self.states.append(st)

    def controller_series(self, policy) -> None:
        """The controller's series from the recorded controller states (one call)."""
        if not self.states:
            return
        st = np.stack(self.states)
        nk, n = st.shape[:2]
        diag = policy.diagnostics(st.reshape(nk * n, -1))
        d = self.data
        d["thrust_cmd"][:nk] = diag["thrust"].reshape(nk, n)
        d["torque_cmd"][:nk] = diag["torque"].reshape(nk, n, 3)
        for key in ("m_hat", "J_hat", "R_d", "r_err", "w_err", "xi", "bound_active"):
            d[key][:nk] = diag[key].reshape((nk, n) + d[key].shape[2:])

    def applied(self, k: int, info: dict) -> None:
        j = self.slot.get(k)
        if j is not None:
            self.data["applied_wrench"][j] = info["applied_wrench"]
            self.data["saturated"][j] = info["saturated"]


def fly(scenario, controller: str = "adaptive", *, gains=None, num_vehicles: int = 1,
        duration: float | None = None, ctrl_dt: float = 0.005, substeps: int = 5,
        params=None, initial_position=None, initial_velocity=None, initial_rotation=None,
        initial_body_rates=None, estimator: str | None = None, seed: int = 0,
        record: bool = True, record_every: int = 1) -> dict[str, Any]:
    """Fly ``scenario`` with ``controller`` on N identical vehicles through the env's core.

    Args:
        scenario: a ``quad_env.scenarios`` name (``"helix-mJ"``, ...) or a ``Scenario``.
        controller: a registered controller name (``policies.REGISTRY``: ``"adaptive"``,
            ``"lee"``, ``"lee-adaptive"``, ``"logmap"``).
        gains: ``GeometricGains`` (default ``GeometricGains.for_airframe``: the airframe's one
            configuration, whatever the scenario).
        num_vehicles: N.
        duration: seconds to fly (default the scenario's).
        ctrl_dt, substeps: control period (s) and RK4 steps per period.
        params: true airframe at t = 0 (default the scenario's); the controller's nominal
            model is the scenario's ``params``.
        initial_position, initial_velocity, initial_rotation, initial_body_rates: per-vehicle
            initial state (broadcast to N); default the scenario's.
        estimator: override the scenario's attitude estimator (``"none"``,
            ``"complementary"``, ``"pose"``).
        seed: noise seed of the first vehicle (vehicle i: ``seed + i``).
        record: keep time series (False: only final values and summaries).
        record_every: keep every k-th sample.

    Returns:
        dict of numpy arrays, leading axes (T, N): ``t`` (T,), ``position``, ``velocity``,
        ``rotation`` (T,N,3,3), ``body_rates``, ``ref_position``, ``ref_velocity``,
        ``ref_yaw``, ``attitude_mode``, ``position_error``, ``thrust_cmd``, ``torque_cmd``,
        ``applied_wrench`` (T,N,4), ``saturated``, ``m_hat``, ``J_hat`` (T,N,3,3), ``R_d``,
        ``r_err``, ``w_err``, ``xi``, ``bound_active``, ``true_mass`` / ``true_inertia``;
        summaries ``final_state`` (N, controller state), ``diverged`` (N,) bool,
        ``diverged_time`` (N,) (nan if not), ``clamp_mass``, ``clamp_inertia``,
        ``active_mass``, ``active_inertia`` (N,), ``gains``, ``law``, ``scenario`` (name),
        ``ctrl_dt``.
    """
    import policies

    sc = _scenario(scenario)
    if controller not in policies.REGISTRY:
        raise ValueError(f"unknown controller {controller!r}; known: "
                         f"{', '.join(policies.REGISTRY)}")
    n = int(num_vehicles)
    if n < 1:
        raise ValueError(f"num_vehicles must be >= 1, got {num_vehicles}")
    T = float(sc.duration if duration is None else duration)
    env, steps = _make_env(sc, n, T, estimator, ctrl_dt, substeps, params)
    pol = policies.make(controller, env, **({} if gains is None else {"gains": gains}))
    init = _initial_state(sc, n, initial_position, initial_velocity, initial_rotation,
                          initial_body_rates)
    obs, info = env.reset(seed=[int(seed) + i for i in range(n)],
                          options=None if init is None else {"initial_state": init})
    rec_ = _Recorder(steps, n, ctrl_dt, record_every, record)
    state = None
    pad_at = None
    diverged = np.zeros(n, dtype=bool)
    div_time = np.full(n, np.nan)
    hover = env.wrench_to_action(np.full(n, sc.params.weight), np.zeros((n, 3)))
    core = env._core
    x_vel = slice(rec.X_VEL, rec.X_VEL + 3)
    x_rate = slice(rec.X_RATE, rec.X_RATE + 3)
    for k in range(steps + 1):
        action, state = pol.predict(obs, state)
        if record:
            rec_.sample(k, info, state)
        if k == steps:
            break
        if diverged.any():
            # keep diverged vehicles finite: park them at hover thrust
            action[diverged] = hover[diverged]
            core.X[diverged, x_vel] = 0.0
            core.X[diverged, x_rate] = 0.0
        obs, _, term, _, info = env.step(action)
        if record:
            rec_.applied(k, info)
        newly = term & ~diverged
        if newly.any():
            diverged |= newly
            div_time[newly] = (k + 1) * ctrl_dt
            if diverged.all():
                pad_at = k  # the last sample recorded
                break
        if diverged.any():  # a parked vehicle may observe non-finite values
            obs = np.where(diverged[:, None], np.nan_to_num(obs), obs)
    env.close()
    rec_.controller_series(pol)
    if pad_at is not None:
        _pad(rec_, pad_at)
    out = dict(rec_.data)
    if record:
        out["position_error"] = out["position"] - out["ref_position"]
    d = pol.diagnostics(state)
    out.update(final_state=np.array(state, copy=True), diverged=diverged, diverged_time=div_time,
               clamp_mass=d["clamp_count_mass"], clamp_inertia=d["clamp_count_inertia"],
               active_mass=d["projection_active_mass"],
               active_inertia=d["projection_active_inertia"],
               gains=pol.gains, law=controller, scenario=sc.name, ctrl_dt=ctrl_dt)
    return out


def _pad(recorder: _Recorder, k: int) -> None:
    """Nothing left to fly: repeat the last recorded sample to the end."""
    if not recorder.data:
        return
    j = max((s for kk, s in recorder.slot.items() if kk <= k), default=None)
    if j is None:
        return
    for key, arr in recorder.data.items():
        if key != "t":
            arr[j + 1:] = arr[j]


def tracking_mse(result: dict, t_start: float = 10.0, t_end: float | None = None) -> np.ndarray:
    """(N, 3) position-tracking MSE per axis (m^2) over ``t_start <= t <= t_end`` of a ``fly``
    result (the paper's Table 2 convention here: the tracking phase ``t >= 10 s``). A diverged
    vehicle gets ``inf``."""
    t = result["t"]
    sel = t >= t_start - 1e-9
    if t_end is not None:
        sel &= t <= t_end + 1e-9
    e = result["position_error"][sel]
    mse = np.mean(e**2, axis=0)
    mse[result["diverged"]] = np.inf
    return mse
