"""How much a tilt-limit schedule could take off the figure-8's catch-up: ``python -m
evaluate.tilt_schedule``.

The adaptive controller's saturation-aware stage bounds the tilt of the commanded thrust
vector (``GeometricGains.max_tilt``, 30 deg as shipped). After the figure-8's velocity step
the tilt limit sets how fast the vehicle catches up (``evaluate.catchup``), and above about
37.5 deg the attitude loop under the 51x inertia jump no longer holds. A residual policy that
acts on the tilt limit could at best follow a schedule; this flies the shipped configuration
with the tilt limit chosen at every control step by a schedule (fixed, or raised while the
position error exceeds a radius), per vehicle, through the public API (``gym.make_vec`` + one
``policies`` controller per tilt; each vehicle's controller state rows go to the controller of
its tilt at that step), and reports crashes and the total position MSE over ``t >= 10 s``.

It measures room, not a controller: the schedules are evaluated on the track they are chosen
for (no held-out data), so a best schedule found here is an upper reference for what a learned
tilt channel could gain on it, not a result.
"""

from __future__ import annotations

import argparse
import math
from dataclasses import dataclass

import numpy as np

__all__ = ["Fixed", "ErrorGated", "fly_schedule", "main"]


@dataclass(frozen=True)
class Fixed:
    """The tilt limit ``deg`` (degrees) throughout."""

    deg: float

    def tilts(self) -> tuple[float, ...]:
        return (self.deg,)

    def __call__(self, position_error: np.ndarray) -> np.ndarray:
        return np.full(position_error.shape[0], float(self.deg))

    def __str__(self) -> str:
        return f"fixed {self.deg:g} deg"


@dataclass(frozen=True)
class ErrorGated:
    """Per vehicle: ``high`` degrees while its position error exceeds ``radius`` (m), else
    ``low``."""

    high: float
    low: float
    radius: float

    def tilts(self) -> tuple[float, ...]:
        return (self.high, self.low)

    def __call__(self, position_error: np.ndarray) -> np.ndarray:
        return np.where(np.linalg.norm(position_error, axis=1) > self.radius, float(self.high),
                        float(self.low))

    def __str__(self) -> str:
        return f"{self.high:g} deg while |e_p| > {self.radius:g} m, else {self.low:g} deg"


def fly_schedule(schedule, *, env_id: str = "quad_env/Figure8-v0",
                 scenario: str = "figure8-uncertain", seeds: int = 10, seed: int = 0,
                 **env_kwargs) -> dict:
    """Fly ``seeds`` vehicles (seeds ``seed``, ``seed + 1``, ...) with the adaptive
    controller whose tilt limit ``schedule(position_error)`` picks for each vehicle (degrees,
    one per row of the (N, 3) errors) at every control step; returns
    ``evaluate.acceptance.fly_vec``'s figures (``crashes``, ``crash_times``, ``mse_total``,
    ``mse_total_mean``, ...)."""
    import policies
    from evaluate.acceptance import fly_vec
    from policies.gains import GeometricGains

    if seeds < 1:
        raise ValueError(f"seeds must be >= 1, got {seeds}")
    for deg in schedule.tilts():
        if not 0.0 < deg <= 90.0:
            raise ValueError(f"schedule tilts must be in (0, 90] deg, got {deg!r}")

    def policy_for(envs, base):
        nominal = base.nominal_params
        by_tilt = {}
        for deg in schedule.tilts():
            gains = GeometricGains.for_airframe(nominal, max_tilt=math.radians(deg))
            by_tilt[deg] = policies.REGISTRY["adaptive"].for_env(envs, gains=gains)
        first = next(iter(by_tilt.values()))
        action = np.zeros((seeds,) + envs.single_action_space.shape, dtype=np.float32)

        def act(obs, state, position_error, done):
            if state is None:
                state = first.initial_state(seeds)
            tilts = np.asarray(schedule(position_error), dtype=np.float64)
            if tilts.shape != (seeds,) or not np.all(np.isin(tilts[~done], list(by_tilt))):
                raise ValueError(f"the schedule must return ({seeds},) tilts from its tilts() "
                                 f"{schedule.tilts()}, got {tilts!r}")
            for deg, controller in by_tilt.items():
                rows = np.flatnonzero((tilts == deg) & ~done)
                if rows.size:
                    action[rows], state[rows] = controller.predict(obs[rows], state[rows])
            return action, state

        return act

    env_kwargs.setdefault("imu", False)
    return fly_vec(env_id, seeds, seed, "adaptive", scenario=scenario, policy_for=policy_for,
                   **env_kwargs)


#: the schedules the CLI flies by default
DEFAULT_SCHEDULES = (Fixed(30), Fixed(32.5), Fixed(35), Fixed(36), Fixed(37.5), Fixed(40),
                     ErrorGated(35, 30, 0.5), ErrorGated(35, 30, 2.0), ErrorGated(37.5, 30, 1.0),
                     ErrorGated(40, 30, 1.0))


def main(argv: list[str] | None = None) -> None:
    ap = argparse.ArgumentParser(prog="python -m evaluate.tilt_schedule",
                                 description=__doc__.split("\n\n")[0])
    ap.add_argument("--scenario", default="figure8-uncertain")
    ap.add_argument("--env-id", default="quad_env/Figure8-v0")
    ap.add_argument("--seeds", type=int, default=10)
    ap.add_argument("--seed", type=int, default=0)
    args = ap.parse_args(argv)
    base = None
    print(f"{args.scenario}, {args.seeds} seeds, total position MSE over t >= 10 s (m^2):",
          flush=True)
    for sch in DEFAULT_SCHEDULES:
        r = fly_schedule(sch, env_id=args.env_id, scenario=args.scenario, seeds=args.seeds,
                         seed=args.seed)
        mse = r["mse_total_mean"]
        if base is None:
            base = mse
        rel = f"{100.0 * (mse / base - 1.0):+.1f} %" if math.isfinite(mse) else "-"
        first = np.nanmin(r["crash_times"]) if r["crashes"] else math.nan
        crash = f", first at {first:.1f} s" if r["crashes"] else ""
        print(f"  {str(sch):42s} crashes {r['crashes']}/{args.seeds}{crash:18s} "
              f"MSE {mse:.4f} ({rel} against the first row)", flush=True)


if __name__ == "__main__":
    main()
