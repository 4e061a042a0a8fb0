"""One run of ``python -m evaluate paper``: fly it (``execute``, the one place that calls the
closed-loop simulator), summarize it, keep the figures' time series, and cache it
(``fly_all``: every run of the plan, each from ``DIR/.cache/<run_key>.npz`` when there)."""

from __future__ import annotations

import json
import math
import time
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any, Callable

import numpy as np

from quad_env.atomic import atomic_write
from evaluate.paper.plan import T_START, RunSpec, gains_for, run_key
from evaluate.paper.tables import fmt3, mse_row

#: time-series decimation kept for the figures (samples at 200 Hz)
SERIES_EVERY = {"flip": 1, "helix": 2, "figure8": 2}


# ------------------------------------------------------------------------------------------
# one run: fly, summarize, keep series
# ------------------------------------------------------------------------------------------
def _nan_after(x: np.ndarray, t: np.ndarray, t_div: float) -> np.ndarray:
    x = np.array(x, dtype=np.float64)
    if math.isfinite(t_div):
        x[t > t_div + 1e-9] = np.nan
    return x


def _rotor_rpm(applied_wrench: np.ndarray, params) -> np.ndarray:
    """Rotor speeds (rpm) from the applied wrench ``[f, tau]`` (T, 4): ``f_i = A^-1 w``,
    ``n_i = sqrt(f_i / k_f)`` (exact: the plant reports the wrench of its rotor speeds)."""
    f = applied_wrench @ np.asarray(params.allocation_inverse).T
    n = np.sqrt(np.maximum(f, 0.0) / params.k_f)
    return n * 60.0 / (2.0 * math.pi)


def _summarize(spec: RunSpec, res: dict, sc) -> dict:
    from quad_env import so3
    from evaluate.rollout import tracking_mse

    t = res["t"]
    n = spec.num_vehicles
    div = np.asarray(res["diverged"], dtype=bool)
    tdiv = np.asarray(res["diverged_time"], dtype=np.float64)
    t_end = float(t[-1])
    mse = tracking_mse(res, T_START)
    pre = mse.copy()
    for i in np.flatnonzero(div):  # tracking_mse gives inf here; the MSE up to divergence:
        sel = (t >= T_START - 1e-9) & (t < tdiv[i] - 1e-9)
        pre[i] = (np.mean(res["position_error"][sel, i] ** 2, axis=0) if sel.any()
                  else np.full(3, np.nan))
    S: dict[str, Any] = dict(
        name=spec.name, group=spec.group, scenario=spec.scenario, controller=spec.controller,
        condition=spec.condition, num_vehicles=n, duration=spec.duration,
        window=[T_START, t_end],
        mse=mse.tolist(), mse_before_divergence=pre.tolist(),
        mse_after_transient=tracking_mse(res, T_START + 2.0).tolist(),  # t >= 12 s
        diverged=div.tolist(), diverged_time=tdiv.tolist(),
        clamp_mass=np.asarray(res["clamp_mass"]).tolist(),
        clamp_inertia=np.asarray(res["clamp_inertia"]).tolist(),
    )
    params = sc.base_params
    per: dict[str, list] = {k: [] for k in (
        "final_position_error", "max_position_error", "m_hat_final", "m_hat_min", "m_hat_max",
        "true_mass_final", "J_err_final", "J_err_max", "r_err_max", "r_err_rms",
        "saturated_fraction", "max_speed", "max_roll_deg", "max_pitch_deg", "rpm_min",
        "rpm_max", "thrust_max", "torque_max", "m_err_after_jump", "m_err_end")}
    win = t >= T_START - 1e-9
    for i in range(n):
        ok = t <= (tdiv[i] if div[i] else np.inf) + 1e-9
        w = win & ok
        pe = np.linalg.norm(res["position_error"][:, i], axis=1)
        per["final_position_error"].append(float(pe[-1]) if not div[i] else math.inf)
        per["max_position_error"].append(float(pe[w].max()) if w.any() else math.nan)
        mh = res["m_hat"][:, i]
        per["m_hat_final"].append(float(mh[ok][-1]))
        per["m_hat_min"].append(float(mh[ok].min()))
        per["m_hat_max"].append(float(mh[ok].max()))
        per["true_mass_final"].append(float(res["true_mass"][-1, i]))
        Je = np.linalg.norm(res["true_inertia"][:, i] - res["J_hat"][:, i], ord=2, axis=(1, 2))
        per["J_err_final"].append(float(Je[ok][-1]))
        per["J_err_max"].append(float(Je[ok].max()))
        re = np.linalg.norm(res["r_err"][:, i], axis=1)
        per["r_err_max"].append(float(re[w].max()) if w.any() else math.nan)
        per["r_err_rms"].append(float(np.sqrt(np.mean(re[w] ** 2))) if w.any() else math.nan)
        per["saturated_fraction"].append(float(np.mean(res["saturated"][w, i])) if w.any()
                                         else math.nan)
        sp = np.linalg.norm(res["velocity"][:, i], axis=1)
        per["max_speed"].append(float(sp[ok].max()))
        eul = so3.rotation_to_euler321(res["rotation"][ok, i])
        per["max_roll_deg"].append(float(np.degrees(np.abs(eul[:, 0]).max())))
        per["max_pitch_deg"].append(float(np.degrees(np.abs(eul[:, 1]).max())))
        rpm = _rotor_rpm(res["applied_wrench"][ok, i], params)
        per["rpm_min"].append(float(rpm.min()))
        per["rpm_max"].append(float(rpm.max()))
        per["thrust_max"].append(float(res["thrust_cmd"][ok, i].max()))
        per["torque_max"].append(float(np.linalg.norm(res["torque_cmd"][ok, i], axis=1).max()))
        # mass estimate vs the truth right after the mass jump and at the end
        merr = np.abs(mh - res["true_mass"][:, i])
        jump = (t >= 20.0 - 1e-9) & (t <= 25.0 + 1e-9) & ok
        end = (t >= t_end - 5.0 - 1e-9) & ok
        per["m_err_after_jump"].append(float(merr[jump].mean()) if jump.any() else math.nan)
        per["m_err_end"].append(float(merr[end].mean()) if end.any() else math.nan)
    S.update(per)
    if spec.group == "flip":
        S["flip"] = _flip_metrics(res, sc)
    return S


def _flip_metrics(res: dict, sc) -> dict:
    traj = sc.trajectory
    t = res["t"]
    R = res["rotation"][:, 0]
    seg = (t >= traj.flip_start - 1e-9) & (t < traj.flip_end - 1e-9)
    pitch = np.unwrap(np.arctan2(R[:, 0, 2], R[:, 2, 2]))
    wy = float(res["body_rates"][seg, 0, 1].sum() * res["ctrl_dt"])
    re = np.linalg.norm(res["r_err"][:, 0], axis=1)
    after = t >= traj.flip_end - 1e-9
    final = np.asarray(traj.final_position)
    dist = np.linalg.norm(res["position"][:, 0] - final, axis=1)
    p_seg = res["position"][seg, 0]
    J = res["true_inertia"][:, 0]
    Je = np.linalg.norm(J - res["J_hat"][:, 0], ord=2, axis=(1, 2))
    Jn = float(np.linalg.norm(J[0], ord=2))
    mh = res["m_hat"][:, 0]
    tau_avail = np.asarray(sc.base_params.max_torque, dtype=np.float64)
    tau_ratio = np.abs(res["torque_cmd"][seg, 0]) / tau_avail
    return dict(
        J_err_max=float(Je.max()), J_err_final=float(Je[-1]), J_norm=Jn,
        m_hat_min=float(mh.min()), m_hat_max=float(mh.max()), m_hat_final=float(mh[-1]),
        saturated_fraction_segment=float(np.mean(res["saturated"][seg, 0])),
        torque_cmd_over_available_max=float(tau_ratio.max()),
        flip_start=float(traj.flip_start), flip_end=float(traj.flip_end),
        pitch_sweep_deg=float(np.degrees(np.ptp(pitch[seg]))),
        body_y_turn_deg=float(np.degrees(wy)),
        r_err_max_segment=float(re[seg].max()),
        r_err_max_after=float(re[after].max()),
        x_drift_max=float(np.abs(res["position"][t >= traj.flip_start - 1e-9, 0, 0]).max()),
        altitude_loss_segment=float(p_seg[:, 2].max() - p_seg[0, 2]),
        final_distance=float(dist[-1]),
        settle_distance_5s=float(dist[t >= traj.flip_end + 5.0 - 1e-9].max())
        if t[-1] >= traj.flip_end + 5.0 else math.nan,
    )


def _series(spec: RunSpec, res: dict, sc) -> dict[str, np.ndarray]:
    """Decimated vehicle-0 time series for the figures (NaN after a divergence)."""
    k = SERIES_EVERY[spec.group]
    t = res["t"][::k]
    td = float(res["diverged_time"][0])
    pick = lambda a: _nan_after(np.asarray(a)[::k, 0], t, td)  # noqa: E731
    Je = np.linalg.norm(res["true_inertia"][:, 0] - res["J_hat"][:, 0], ord=2, axis=(1, 2))
    rpm = _rotor_rpm(res["applied_wrench"][:, 0], sc.base_params)
    out = dict(
        t=t,
        position=pick(res["position"]), ref_position=np.asarray(res["ref_position"])[::k, 0],
        velocity=pick(res["velocity"]), rotation=pick(res["rotation"]).reshape(-1, 9),
        body_rates=pick(res["body_rates"]),
        r_err=pick(res["r_err"]), m_hat=pick(res["m_hat"]),
        true_mass=np.asarray(res["true_mass"])[::k, 0],
        J_err=_nan_after(Je[::k], t, td),
        thrust_cmd=pick(res["thrust_cmd"]), torque_cmd=pick(res["torque_cmd"]),
        applied_wrench=pick(res["applied_wrench"]),
        rotor_rpm=_nan_after(rpm[::k], t, td),
        attitude_mode=np.asarray(res["attitude_mode"])[::k, 0],
    )
    return {key: np.ascontiguousarray(v, dtype=np.float64) for key, v in out.items()}


def execute(spec: RunSpec, seed: int) -> tuple[dict, dict]:
    """Fly one run; returns (summary, series). The one place the paper runs call the closed-loop
    rollout (``evaluate.rollout.fly``, the environment's core)."""
    from quad_env import scenarios
    from evaluate.rollout import fly

    sc = scenarios.get(spec.scenario)
    res = fly(sc, spec.controller, gains=gains_for(spec), num_vehicles=spec.num_vehicles,
              duration=spec.duration, estimator=spec.estimator, seed=int(seed))
    summary = _summarize(spec, res, sc)
    summary["gains"] = res["gains"].describe()
    series = _series(spec, res, sc) if spec.series else {}
    return summary, series


# ---- cache ---------------------------------------------------------------------------------
def _cache_load(path: Path) -> tuple[dict, dict] | None:
    try:
        with np.load(path, allow_pickle=False) as z:
            summary = json.loads(str(z["__summary__"]))
            series = {k: np.array(z[k]) for k in z.files if k != "__summary__"}
        return summary, series
    except Exception:  # a damaged or foreign file: run again
        return None


def _cache_store(path: Path, summary: dict, series: dict) -> None:
    def w(tmp: str) -> None:
        with open(tmp, "wb") as fh:
            np.savez_compressed(fh, __summary__=np.array(json.dumps(summary)), **series)

    atomic_write(path, w)


# ---- every run of the plan -----------------------------------------------------------------
@dataclass
class Flown:
    """What ``fly_all`` returns, by run name (``RunSpec.name``)."""

    summaries: dict[str, dict] = field(default_factory=dict)
    series: dict[str, dict] = field(default_factory=dict)
    keys: dict[str, str] = field(default_factory=dict)     #: cache key (``run_key``)
    cached: dict[str, bool] = field(default_factory=dict)  #: read from the cache, not flown


def fly_all(runs: list[RunSpec], seed: int, fingerprint: str, cache_dir: Path | None,
            log: Callable[[str], None], stage: Callable[[str], None], t0: float) -> Flown:
    """Fly ``runs`` in order through ``execute`` with one numba thread (module docstring of
    ``evaluate.paper``), each read from / written to ``cache_dir`` (None: no cache); one log
    line per run (``t0``: the start of the whole command, for the elapsed time)."""
    import numba

    prev_threads = numba.get_num_threads()
    numba.set_num_threads(1)
    flown = Flown()
    try:
        for i, spec in enumerate(runs, 1):
            key = run_key(spec, seed, fingerprint)
            flown.keys[spec.name] = key
            path = None if cache_dir is None else cache_dir / f"{key}.npz"
            t1 = time.perf_counter()
            stage(f"flying {spec.name} ({i}/{len(runs)}, {spec.duration:.0f} s simulated)")
            hit = _cache_load(path) if path is not None and path.exists() else None
            if hit is not None:
                S, ser = hit
            else:
                S, ser = execute(spec, seed)
                if path is not None:
                    _cache_store(path, S, ser)
            flown.cached[spec.name] = hit is not None
            flown.summaries[spec.name] = S
            flown.series[spec.name] = ser
            log(f"[paper] {i:2d}/{len(runs)} {spec.name:<30s} {spec.duration:4.0f} s x"
                f"{spec.num_vehicles} {'cached' if hit is not None else 'flown'} "
                f"{time.perf_counter() - t1:5.2f} s  {_status(spec, S)}  [elapsed "
                f"{time.perf_counter() - t0:6.1f} s]")
    finally:
        numba.set_num_threads(prev_threads)
    return flown


def _status(spec: RunSpec, S: dict) -> str:
    if spec.group == "flip":
        return (f"pitch swept {S['flip']['pitch_sweep_deg']:.0f} deg, final error "
                f"{S['flip']['final_distance']:.3f} m")
    m, _, frac, tdiv = mse_row(S)
    return (f"diverged at t={tdiv:.2f} s" if frac >= 1 else
            f"MSE {fmt3(m)}" + (f", {frac:.0%} diverged" if frac > 0 else ""))
