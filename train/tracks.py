"""The paper's tracks as (env id, keyword arguments), shared by training-time evaluation and
``python -m evaluate compare``; and the tracking metrics computed from step infos."""

from __future__ import annotations

from dataclasses import dataclass, field

import numpy as np

__all__ = ["Track", "TRACKS", "CONDITIONS", "track", "track_kwargs", "EpisodeMetrics", "RANDOMIZED_MASS_INERTIA"]


@dataclass(frozen=True)
class Track:
    """A paper track: the registered env id, the keyword arguments of its nominal variant, the
    start of the tracking phase used for the MSE (s), and whether it has attitude-only
    segments (the flip)."""

    name: str
    env_id: str
    kwargs: dict = field(default_factory=dict)
    t_start: float = 0.0
    attitude: bool = False


TRACKS: dict[str, Track] = {
    "hover": Track("hover", "quad_env/Hover-v0", {}, 0.0),
    "helix": Track("helix", "quad_env/Helix-v0", {}, 10.0),
    "figure8": Track("figure8", "quad_env/Figure8-v0", {}, 10.0),
    "flip": Track("flip", "quad_env/Flip-v0", {}, 0.0, attitude=True),
}

#: Evaluation conditions: nominal parameters, the paper's uncertainties (the mass and inertia
#: jumps; on the figure-8 also the IMU and a 20 ms motor lag, i.e. ``figure8-uncertain``), and
#: randomized mass and inertia (one draw per seed).
#: ``wind``: the ``<track>-wind`` scenarios (the Mambo with its estimated aerodynamic
#: coefficients in the ``"gusty"`` wind); ``wind-<preset>``: the same airframe in the preset
#: ``calm`` / ``breeze`` / ``gusty`` / ``storm`` (``quad_env.wind.PRESETS``). No flip variant.
CONDITIONS = ("nominal", "uncertain", "randomized", "wind", "wind-calm", "wind-breeze",
              "wind-gusty", "wind-storm")

#: ``randomize`` of the "randomized" condition: mass and inertia drawn from the training ranges
#: (``Randomization`` defaults: mass x0.8-1.5, inertia x0.7-60), nothing else (no motor-constant
#: change, no mid-flight events, no initial-state offsets; the motor lag is fixed at 1 ms,
#: practically none, kept at that value so that results stay comparable with earlier runs).
RANDOMIZED_MASS_INERTIA = {
    "motor_constant": (1.0, 1.0),
    "motor_time_constant": (0.001, 0.001),
    "event_probability": 0.0,
    "position_offset": 0.0,
    "velocity_offset": 0.0,
    "attitude_offset": 0.0,
    "body_rate_offset": 0.0,
}


def track_kwargs(name: str, condition: str = "nominal") -> dict:
    """Keyword arguments of ``gym.make(TRACKS[name].env_id, **kwargs)`` for a condition."""
    t = TRACKS[name]
    kw = dict(t.kwargs)
    if condition == "nominal":
        return kw
    if condition == "uncertain":
        if name == "figure8":
            kw["scenario"] = "figure8-uncertain"
        elif name == "flip":
            raise ValueError("the flip has no uncertainty variant in the paper")
        else:
            kw["uncertainty"] = "mJ"
        return kw
    if condition == "randomized":
        kw["randomize"] = dict(RANDOMIZED_MASS_INERTIA)
        return kw
    if condition == "wind" or condition.startswith("wind-"):
        if name == "flip":
            raise ValueError("the flip has no wind variant")
        preset = condition[5:]
        if preset:
            from quad_env.wind import PRESETS

            if preset not in PRESETS:
                raise ValueError(f"unknown condition {condition!r}; known: {', '.join(CONDITIONS)}")
            kw["wind"] = preset
        kw["scenario"] = f"{name}-wind"
        return kw
    raise ValueError(f"unknown condition {condition!r}; known: {', '.join(CONDITIONS)}")


def track(spec: str) -> tuple[str, str, dict, float]:
    """Parse ``"figure8-uncertain"`` / ``"helix"`` / ``"hover-randomized"`` into
    ``(label, env_id, kwargs, t_start)``."""
    name, _, cond = spec.partition("-")
    if name not in TRACKS:
        raise ValueError(f"unknown track {spec!r}; tracks: {', '.join(TRACKS)}")
    cond = cond or "nominal"
    t = TRACKS[name]
    return spec, t.env_id, track_kwargs(name, cond), t.t_start


class EpisodeMetrics:
    """Accumulates, per vehicle, the tracking metrics of one episode from step infos:
    position MSE per axis over ``t >= t_start``, final position error norm, crash flag
    (terminated, not truncated), control effort (time-mean collective thrust, N, and RMS body
    torque, N m, from ``info["applied_wrench"]``) and smoothness: the mean step-to-step action
    change ``mean_k |a_t,k - a_{t-1},k|`` (in the env's action units, per decision; from the
    actions given to ``add_batch``) and the torque sign-flip rate (the fraction of consecutive
    env steps (decisions; one control period unless ``action_repeat``) on which the applied roll
    or pitch torque (the last period's) changes sign against its last value of at least
    ``FLIP_TORQUE_FLOOR`` in magnitude (smaller ones do not count), averaged over the two axes:
    about 1 in a bang-bang limit cycle, near 0 in smooth flight)."""

    #: N m: torques below this do not count in the sign-flip rate. A controller at rest on its
    #: equilibrium applies torques at round-off level (1e-12 N m) whose sign is noise; a
    #: limit cycle worth the name swings by milli-newton-metres (the shipped scratch policy:
    #: RMS 4-7 mN m on the Mambo, whose rotors give about 28 mN m of roll torque)
    FLIP_TORQUE_FLOOR = 1e-5

    def __init__(self, n: int, t_start: float = 0.0) -> None:
        self.n = n
        self.t_start = t_start
        self.sq = np.zeros((n, 3))
        self.count = np.zeros(n)
        self.final = np.full(n, np.nan)
        self.crashed = np.zeros(n, dtype=bool)
        self.done = np.zeros(n, dtype=bool)
        self.thrust = np.zeros(n)
        self.torque_sq = np.zeros(n)
        self.steps = np.zeros(n)
        self.action_change = np.zeros(n)
        self.action_steps = np.zeros(n)
        self.prev_action: np.ndarray | None = None
        self.flips = np.zeros(n)
        self.flip_steps = np.zeros(n)
        self.prev_sign: np.ndarray | None = None  # (n, 2) last roll/pitch torque sign above the floor

    def add(self, i: int, info: dict, terminated: bool = False, truncated: bool = False) -> None:
        if self.done[i]:
            return
        e = np.asarray(info["position_error"], dtype=np.float64).reshape(3)
        t = float(info.get("time", np.inf))
        if t >= self.t_start - 1e-9:
            self.sq[i] += e * e
            self.count[i] += 1
        w = info.get("applied_wrench")
        if w is not None:
            w = np.asarray(w, dtype=np.float64).reshape(4)
            self.thrust[i] += w[0]
            self.torque_sq[i] += float(w[1:] @ w[1:])
            self.steps[i] += 1
        if terminated or truncated:
            self.done[i] = True
            self.final[i] = float(np.linalg.norm(e))
            self.crashed[i] = bool(terminated)

    def add_batch(self, info: dict, terminated, truncated, active=None, action=None) -> None:
        """Vector form of ``add``: ``info`` in Gymnasium's vector layout (arrays with a leading
        N axis), ``active`` the rows still in their first episode (default: not done),
        ``action`` the (N, A) actions of this step (for the action-change metric)."""
        act = ~self.done if active is None else (np.asarray(active, dtype=bool) & ~self.done)
        if action is not None:
            a = np.asarray(action, dtype=np.float64).reshape(self.n, -1)
            if self.prev_action is not None:
                self.action_change[act] += np.mean(np.abs(a[act] - self.prev_action[act]), axis=1)
                self.action_steps[act] += 1
            self.prev_action = a.copy()
        e = np.asarray(info["position_error"], dtype=np.float64).reshape(self.n, 3)
        t = np.asarray(info.get("time", np.full(self.n, np.inf)), dtype=np.float64).reshape(self.n)
        sel = act & (t >= self.t_start - 1e-9)
        self.sq[sel] += e[sel] ** 2
        self.count[sel] += 1
        w = info.get("applied_wrench")
        if w is not None:
            w = np.asarray(w, dtype=np.float64).reshape(self.n, 4)
            self.thrust[act] += w[act, 0]
            self.torque_sq[act] += np.sum(w[act, 1:] ** 2, axis=1)
            self.steps[act] += 1
            # sign of each axis' torque, 0 below the floor; a flip is a change against the last
            # sign above the floor (a reversal through a sub-floor sample counts too)
            tq = w[:, 1:3]
            sign = np.where(np.abs(tq) >= self.FLIP_TORQUE_FLOOR, np.sign(tq), 0.0)
            if self.prev_sign is not None:
                flipped = (sign != 0.0) & (self.prev_sign != 0.0) & (sign != self.prev_sign)
                self.flips[act] += np.mean(flipped[act], axis=1)
                self.flip_steps[act] += 1
                self.prev_sign = np.where(sign != 0.0, sign, self.prev_sign)
            else:
                self.prev_sign = sign
        term = np.asarray(terminated, dtype=bool) & act
        end = (term | np.asarray(truncated, dtype=bool)) & act
        self.final[end] = np.linalg.norm(e[end], axis=1)
        self.crashed[term] = True
        self.done |= end

    def scores(self, crash_mse: float = np.inf) -> np.ndarray:
        """Per finished episode: its total position MSE (m^2, summed over the axes), or
        ``crash_mse`` for a crashed one (what ``best/`` and the validation set rank by)."""
        r = self.result()
        return np.where(r["crashed"][self.done], crash_mse, r["mse"][self.done].sum(axis=1))

    def result(self) -> dict:
        with np.errstate(invalid="ignore", divide="ignore"):
            mse = self.sq / self.count[:, None]
            steps = np.maximum(self.steps, 1)
            return {
                "mse": mse,  # (n, 3)
                "final_error": self.final.copy(),
                "crashed": self.crashed.copy(),
                "effort_thrust": self.thrust / steps,
                "effort_torque": np.sqrt(self.torque_sq / steps),
                "action_change": self.action_change / self.action_steps,
                "torque_flip_rate": self.flips / self.flip_steps,
            }
