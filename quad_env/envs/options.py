"""The keyword arguments of both environments, declared once.

``EnvOptions`` is a frozen dataclass: its fields give the signature of ``QuadrotorEnv`` and
``QuadrotorVectorEnv`` (``env_signature``), the input of ``EnvConfig`` (which validates them) and
the "Arguments" section of both docstrings (``arguments_doc``). Adding an env option means one
field here (with its ``doc``) and its use in ``EnvConfig``.
"""

from __future__ import annotations

import dataclasses
import difflib
import inspect
import math
import textwrap
from dataclasses import dataclass, field
from typing import TYPE_CHECKING, Any, Mapping, Sequence

if TYPE_CHECKING:  # annotations only (this module imports nothing of the project)
    from quad_env.envs.core import ObsOptions, Randomization, TrackOptions
    from quad_env.params import QuadrotorParams
    from quad_env.scenarios import Scenario
    from quad_env.sensors import ImuConfig
    from quad_env.trajectories import Trajectory
    from quad_env.wind import Wind

__all__ = ["EnvOptions", "env_signature", "arguments_doc"]


def _opt(default: Any, doc: str):
    return field(default=default, metadata={"doc": doc})


@dataclass(frozen=True)
class EnvOptions:
    """Everything an environment is built from (validated by ``EnvConfig``)."""

    scenario: str | Scenario = _opt("hover", "a name from `quad_env.scenarios.names()` (`\"hover\"`, "
                         "`\"helix-nominal\"`, `\"figure8-nominal\"`, `\"flip\"`, "
                         "`\"random-track\"`, ...) or a `Scenario`.")
    trajectory: str | Trajectory | None = _opt(None, "a `Trajectory`, a name of `trajectories.make_trajectory`, or "
                           "`\"random\"` (a random smooth track per episode, `track_options`), "
                           "replacing the scenario's.")
    uncertainty: str | None = _opt(None, "`\"none\"`, `\"m\"`, `\"J\"`, `\"mJ\"`: the paper's "
                                   "jumps (inertia to diag(0.0030, 0.0037, 0.0051) at 10 s, mass "
                                   "to 0.093 kg at 20 s), replacing the scenario's events; None "
                                   "keeps them. A change at or after the episode's end "
                                   "(`Hover-v0` lasts 10 s) is never flown: the env warns and "
                                   "names the `max_episode_steps` to pass.")
    imu: bool | ImuConfig | None = _opt(None, "True (the paper's IMU, `ImuConfig.paper()`), False, or an "
                    "`ImuConfig`; None: the scenario's.")
    estimator: str | None = _opt(None, "`\"none\"` (true attitude) or `\"complementary\"` "
                                 "(Mahony filter on the IMU, heading from the true attitude as "
                                 "a compass would give) or `\"pose\"` (complementary filter on "
                                 "SO(3): gyro integration corrected by the pose sensor's full "
                                 "attitude, with gyro-bias estimation, "
                                 "`quad_env.sensors.pose_cf_update_into`); None: the "
                                 "scenario's.")
    action_type: str = _opt("thrust_torque", "`\"thrust_torque\"`, `\"motor_speeds\"` or "
                            "`\"ctbr\"`. A thrust-torque action outside the box goes to the "
                            "plant's mixer as it is (its priority decides what the rotors "
                            "give); the observation's `previous_action` is the clipped one.")
    randomize: bool | Mapping | Randomization | None = _opt(None, "True (the `Randomization()` training ranges), False, a dict of "
                          "`Randomization` fields or a `Randomization`; None: the scenario's "
                          "flag.")
    motor_lag: float | None = _opt(None, "motor time constant (s) of the true airframe; None: "
                                   "the scenario's.")
    ctrl_freq: float = _opt(200.0, "control rate (Hz).")
    sim_freq: float = _opt(1000.0, "physics rate (Hz), a multiple of `ctrl_freq`.")
    reward_weights: Mapping[str, float] | None = _opt(None, "dict overriding the default "
                                                      "weights.")
    params: QuadrotorParams | str | None = _opt(None, "the airframe (`QuadrotorParams`, or a name of "
                       "`quad_env.params.AIRFRAMES`: `\"mambo\"`, `\"mambo-aero\"`, "
                       "`\"crazyflie\"`, `\"crazyflie-aero\"`), default the scenario's "
                       "(Parrot Mambo).")
    max_position_error: float = _opt(10.0, "termination: position error (m).")
    catch_up_error: float | None = _opt(None, "termination: the position error (m) allowed "
                                        "instead of `max_position_error` for `catch_up_time` "
                                        "after the reference leaves its start (the velocity "
                                        "step of the paper's helix and figure-8 and of the "
                                        "family tracks), so that a training episode can fly "
                                        "the catch-up after a step it cannot follow within "
                                        "`max_position_error`; >= `max_position_error`. The "
                                        "observation's position-error bound is the larger of "
                                        "the two.")
    catch_up_time: float = _opt(0.0, "how long `catch_up_error` applies after the "
                                "reference's start (s); 0: never.")
    max_velocity_error: float = _opt(20.0, "termination: velocity error (m/s).")
    max_body_rate: float = _opt(35.0, "termination: body rate (rad/s).")
    ground_altitude: float | None = _opt(0.0, "termination: the ground (NED z, m); None: no "
                                         "ground.")
    ctbr_max_rates: tuple[float, float, float] = _opt((15.0, 15.0, 5.0), "the `\"ctbr\"` action's rate scaling "
                               "(rad/s).")
    ctbr_gains: tuple[float, float, float] = _opt((20.0, 20.0, 10.0), "the `\"ctbr\"` inner rate loop's gains (1/s).")
    ctbr_inertia: str = _opt("nominal", "the inertia of the `\"ctbr\"` rate loop "
                             "`tau = J K (w_c - w) + w x J w`: `\"nominal\"` (the airframe's "
                             "nominal inertia, as a flight controller tuned once; after the "
                             "paper's 51x jump the loop is 51x slower) or `\"true\"` (the true "
                             "inertia in force, events included: an oracle inner loop, "
                             "privileged, for learning studies; say so when comparing).")
    track_options: Mapping | TrackOptions | None = _opt(None, "dict of `TrackOptions` for random tracks (with "
                              "`family_weights` also helices and figure-8s of random size, "
                              "speed and start time).")
    wind: str | Wind | Sequence | Mapping | None = _opt(None, "the wind (`quad_env.wind`): a preset name (`\"calm\"`, "
                     "`\"breeze\"`, `\"gusty\"`, `\"storm\"`), a `Wind`, a component "
                     "(`Constant`, `Sinusoid`, `Gust`, `Dryden`), a list of them or a mapping; "
                     "None: the scenario's (none for the paper's). Wind acts through the "
                     "airframe's aerodynamic coefficients (`QuadrotorParams.mambo(aero=True)`; "
                     "the paper's airframe has none, so it feels no wind). "
                     "`randomize={\"wind\": (lo, hi)}` draws, per episode, a mean wind speed in "
                     "that range (m/s) towards a uniform heading, with Dryden turbulence of "
                     "that `W20`. See `docs/AERODYNAMICS.md`.")
    obs_options: Mapping | ObsOptions | None = _opt(None, "dict of `ObsOptions` (`preview_steps`, `preview_dt`, "
                            "`action_history`, `rate_history`, `privileged`), see the observation space.")
    action_repeat: int = _opt(1, "control periods per env step (the action is held; decisions "
                              "at `ctrl_freq / action_repeat` with the plant and, for "
                              "`\"ctbr\"`, the rate loop at `ctrl_freq`). `max_episode_steps` "
                              "counts env steps: pass the registered length divided by "
                              "`action_repeat` to keep the scenario's duration (`train.envs` "
                              "does).")
    position_exp_scale: float = _opt(0.5, "`s` of the bounded tracking term (m).")
    tilt_cost_angle: float = _opt(math.radians(30.0), "the tilt (the body z axis's angle from "
                                  "the vertical, rad) above which the `tilt` reward term "
                                  "costs, in [0, pi); default 30 degrees.")
    tilt_cost_stopping: bool = _opt(False, "`True`: the `tilt` term counts, while the tilt "
                                    "grows, the tilt at which the rotors' full differential "
                                    "torque can stop the roll and pitch rate (the tilt plus "
                                    "`J w_t^2 / (2 tau_max)`, with the true inertia: a heavy "
                                    "airframe pays for its rate before it overshoots).")

    @classmethod
    def from_kwargs(cls, kwargs: Mapping[str, Any], owner: str = "the environment") -> "EnvOptions":
        """Options from keyword arguments; an unknown name is a ``TypeError`` naming it and
        the closest valid one."""
        names = [f.name for f in dataclasses.fields(cls)]
        for key in kwargs:
            if key not in names:
                close = difflib.get_close_matches(key, names, n=1)
                hint = f"; did you mean {close[0]!r}?" if close else ""
                raise TypeError(f"{owner} got an unexpected keyword argument {key!r}{hint} "
                                f"(valid: {', '.join(names)})")
        return cls(**kwargs)

    def as_kwargs(self) -> dict[str, Any]:
        return {f.name: getattr(self, f.name) for f in dataclasses.fields(self)}


def env_signature(leading: tuple[inspect.Parameter, ...] = (),
                  trailing: tuple[inspect.Parameter, ...] = ()) -> inspect.Signature:
    """``inspect.Signature`` of an env's ``__init__``: ``self``, the ``leading`` positional
    parameters, ``scenario``, then keyword-only: the other options and ``trailing``."""
    P = inspect.Parameter
    params = [P("self", P.POSITIONAL_OR_KEYWORD), *leading]
    for f in dataclasses.fields(EnvOptions):
        kind = P.POSITIONAL_OR_KEYWORD if f.name == "scenario" else P.KEYWORD_ONLY
        params.append(P(f.name, kind, default=f.default, annotation=f.type))
    params.extend(trailing)
    return inspect.Signature(params, return_annotation=None)


def arguments_doc(extra: Mapping[str, str] | None = None, indent: str = "    ") -> str:
    """The Markdown "Arguments" list of an env docstring: ``extra`` entries (name -> text)
    first, then every option with its ``doc``."""
    lines: list[str] = []
    items = list((extra or {}).items()) + [(f.name, f.metadata["doc"])
                                           for f in dataclasses.fields(EnvOptions)]
    for name, doc in items:
        text = textwrap.wrap(f"- `{name}`: {doc}", 96 - len(indent),
                             subsequent_indent="  ")
        lines.extend(indent + t for t in text)
    return "\n".join(lines)
