"""Issue 12 acceptance: the adaptive controller through the public API, one configuration.

``python -m evaluate.acceptance [--seeds 10] [--random-seeds 100] [--quick] [--json PATH]``

Every run is ``gym.make_vec(id, num_envs=seeds, ...)`` + ``policies.make("adaptive", envs)``
(sub-env i is the single env seeded ``seed + i``): Hover, Helix, Figure8 under uncertainty
none / m / J / mJ, ``scenario="figure8-uncertain"`` (IMU, 20 ms motor lag) with each
estimator, Flip under J / mJ (reported, no criterion), RandomTrack-v0 (crash rate). Reports
per case the crash count (an episode that terminated, i.e. not truncated at its time limit),
the total position MSE over ``t >= 10 s`` (mean over seeds), and the final ``m_hat``.
Output: a Markdown table on stdout (and JSON with ``--json``, written atomically).
"""

from __future__ import annotations

import argparse
import math
import sys
import time

import numpy as np


def fly_vec(env_id: str, n: int, seed: int, controller: str = "adaptive", gains=None,
            policy_for=None, **env_kwargs) -> dict:
    """Fly ``n`` vehicles of ``gym.make_vec(env_id, **env_kwargs)`` (seeds ``seed``,
    ``seed + 1``, ...) with ``controller`` (``gains``: its configuration, default the airframe's)
    until every episode ended; a vehicle that crashed is not flown on (its env restarts, its
    rows are left out of the figures).

    ``policy_for(envs, ctrl)`` (``ctrl``: the controller built here), when given, returns
    ``act(obs, state, position_error, done) -> (action, state)`` that replaces
    ``ctrl.predict(obs, state)`` (``state`` starts as None;
    ``position_error`` (n, 3) m, of the last step, at first of the reset); ``state`` must keep the
    controller's layout (the final ``m_hat`` is read from it).

    Returns ``n``, ``crashes``, ``reasons``, ``first_crash_time`` and ``crash_times`` (s),
    ``mse_total`` (n,) (m^2, over ``t >= 10 s``), ``mse_total_mean`` / ``mse_total_max`` over the
    vehicles that did not crash (nan when all did) and ``m_hat_final`` (kg)."""
    import gymnasium as gym

    import policies
    import quad_env  # noqa: F401

    envs = gym.make_vec(env_id, num_envs=n, vectorization_mode="vector_entry_point", **env_kwargs)
    try:
        ctrl = policies.make(controller, envs) if gains is None else \
            policies.REGISTRY[controller].for_env(envs, gains=gains)
        act = (policy_for(envs, ctrl) if policy_for is not None
               else lambda obs, state, position_error, done: ctrl.predict(obs, state))
        obs, info = envs.reset(seed=seed)
        dt = float(envs.unwrapped.ctrl_dt) if hasattr(envs.unwrapped, "ctrl_dt") else 0.005
        state = None
        pe = np.asarray(info.get("position_error", np.zeros((n, 3))), dtype=np.float64)
        done = np.zeros(n, dtype=bool)
        crashed = np.zeros(n, dtype=bool)
        reasons: list[str] = []
        crash_t = np.full(n, np.nan)
        sq = np.zeros(n)
        cnt = np.zeros(n)
        k = 0
        m_hat = np.full(n, np.nan)
        while not done.all():
            action, state = act(obs, state, pe, done)
            obs, r, term, trunc, info = envs.step(action)
            k += 1
            t = k * dt
            pe = np.asarray(info["position_error"])
            live = ~done
            if t >= 10.0 - 1e-9:
                sq[live] += np.sum(pe[live] ** 2, axis=1)
                cnt[live] += 1
            ended = (term | trunc) & live
            newly_crashed = term & live
            crashed |= newly_crashed
            crash_t[newly_crashed] = t
            if newly_crashed.any():
                reasons += [str(x) for x in np.asarray(info["termination"])[newly_crashed]]
            m_hat[ended] = ctrl.diagnostics(state)["m_hat"][ended]
            done |= ended
    finally:
        envs.close()
    mse = np.where(cnt > 0, sq / np.maximum(cnt, 1), np.nan)
    return dict(n=n, crashes=int(crashed.sum()), reasons=sorted(set(reasons)),
                first_crash_time=float(np.nanmin(crash_t)) if crashed.any() else math.nan,
                crash_times=crash_t, mse_total=mse,
                mse_total_mean=float(np.nanmean(np.where(crashed, np.nan, mse)))
                if (~crashed).any() else math.nan,
                mse_total_max=float(np.nanmax(np.where(crashed, np.nan, mse)))
                if (~crashed).any() else math.nan,
                m_hat_final=float(np.nanmean(m_hat)))


def cases(seeds: int, random_seeds: int):
    for track in ("Hover", "Helix", "Figure8"):
        for u in ("none", "m", "J", "mJ"):
            yield f"{track} {u}", f"quad_env/{track}-v0", seeds, dict(uncertainty=u)
    yield "figure8-uncertain perfect state (no IMU)", "quad_env/Figure8-v0", seeds, dict(
        scenario="figure8-uncertain", imu=False)
    for est in ("none", "complementary", "pose"):
        yield f"figure8-uncertain est={est}", "quad_env/Figure8-v0", seeds, dict(
            scenario="figure8-uncertain", estimator=est)
    for u in ("J", "mJ"):
        yield f"Flip {u}", "quad_env/Flip-v0", seeds, dict(uncertainty=u)
    yield "RandomTrack", "quad_env/RandomTrack-v0", random_seeds, {}


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(prog="python -m evaluate.acceptance", description=__doc__)
    ap.add_argument("--seeds", type=int, default=10)
    ap.add_argument("--random-seeds", type=int, default=100)
    ap.add_argument("--seed", type=int, default=0)
    ap.add_argument("--only", default=None, help="comma-separated substrings of case names")
    ap.add_argument("--paper-law", action="store_true",
                    help="fly the paper's law exactly (saturation_aware=False)")
    ap.add_argument("--json", dest="json_path", default=None)
    args = ap.parse_args(argv)
    rows = []
    print("| case | seeds | crashes | total MSE t>=10 s (mean / max over seeds, m^2) | m_hat final |")
    print("|---|---|---|---|---|")
    for name, env_id, n, kw in cases(args.seeds, args.random_seeds):
        if args.only and not any(s in name for s in args.only.split(",")):
            continue
        gains = None
        if args.paper_law:
            from quad_env.params import QuadrotorParams
            from policies.gains import GeometricGains
            gains = GeometricGains.for_airframe(QuadrotorParams.mambo(), saturation_aware=False)
        t0 = time.time()
        try:
            res = fly_vec(env_id, n, args.seed, gains=gains, **kw)
        except ValueError as exc:  # e.g. an estimator this checkout does not have
            print(f"| {name} | {n} | error: {exc} | | |", flush=True)
            continue
        res.update(case=name, wall_s=time.time() - t0)
        rows.append(res)
        why = (f" ({', '.join(res['reasons'])} from t = {res['first_crash_time']:.2f} s)"
               if res["crashes"] else "")
        print(f"| {name} | {n} | {res['crashes']}{why} | {res['mse_total_mean']:.4g} / "
              f"{res['mse_total_max']:.4g} | {res['m_hat_final']:.4f} |", flush=True)
    if args.json_path:
        from quad_env.atomic import write_json

        write_json(args.json_path, rows)
    return 0


if __name__ == "__main__":
    sys.exit(main())
