"""``python -m evaluate paper``: the paper's Table 2 and Figures 2-5, regenerated from scratch.

Runs every scenario of ``../shared/equations.md`` section 10 with every controller it concerns,
through the closed-loop runner ``policies.simulate.fly`` (real plant: mixer with saturation
priority, rotor limits, the scenario's motor lag and IMU), and writes into ``--out`` (default
``results/paper``), each file atomically (``quad_env.atomic``):

* ``table2.md``: our Table 2 beside the paper's numbers (position MSE per axis on the helix over
  the tracking phase ``t >= 10 s`` of the 60 s run starting at rest at (0, 0, -5)), the rows the
  paper omits (every controller under every uncertainty) marked as extra, "diverged at t=..."
  where a run left the 100 m bounding region or went non-finite, the figure-8 and flip
  summaries, and a ``claims`` section (PASS / FAIL with the measured numbers);
* ``table2.csv``: the same rows, fixed float formatting, no timestamps (byte-identical across
  runs with the same seed);
* ``results.json``: every number (per-run summaries, gains, claims, Fig. 2 bounds), the git
  revision, the seed, the versions of numpy, numba, gymnasium, the wall time;
* ``fig2_jl_inv_bounds.png``, ``fig3_flip.png``, ``fig4_helix.png``, ``fig5_figure8.png``.

Extra section (``run_learned``, ``--no-learned`` to skip): the shipped learned and residual
policies (``policies.load_pretrained``) and the adaptive controller as their reference, flown
through the Gymnasium environment on the helix and the figure-8, nominal and with the paper's
uncertainties; the models run in numpy from their code-free files (no torch needed).

Runs (``plan``):

* flip (the adaptive controller), 22 s;
* helix: 4 controllers x 4 uncertainties (``none, m, J, mJ``); the paper's seven rows are
  [16], [17], ours with none; [17], ours with m, J; [22] with m and with J;
* figure-8: the 4 controllers on ``figure8-nominal``, on ``figure8-uncertain`` (the mass and
  inertia jumps, the paper's IMU, 20 ms motor lag) and, as an extra, on ``figure8-uncertain``
  with the complementary attitude filter in the loop (the only configuration in which the IMU's
  accelerometer *noise* reaches the controller: with the true attitude the controller reads only
  the gyro, whose paper noise PSD is zero) on ``CF_SEEDS`` noise seeds batched as vehicles of
  one ``fly`` call.

``--quick`` (CI) shortens the helix to 40 s and the figure-8 to 30 s (the averaging window is
then ``10 s <= t <= 40 s`` / ``30 s``, and the table says so) and checks the same qualitative
claims. Finished runs are cached in ``DIR/.cache/<key>.npz``, the key hashing the run's
configuration (scenario, controller, duration, seed, packed gains) and the source of
``quad_env``, ``policies`` and this module; an interrupted run resumes from there, and
``--no-cache`` ignores it.

The compiled kernels run with one numba thread here: the runs fly one to four vehicles, and the
per-step fork/join of the ``parallel=True`` kernels (the IMU's) cost up to ~8 ms per control
step on a loaded 2-core machine (about 100x the serial cost). Results do not depend on the
thread count (docs/DESIGN.md).
"""

from __future__ import annotations

import dataclasses

import argparse
import hashlib
import json
import math
import platform
import subprocess
import sys
import time
from dataclasses import asdict, dataclass
from pathlib import Path
from typing import Any, Callable

import numpy as np

from quad_env.atomic import atomic_write, write_json, write_text

__all__ = [
    "CONTROLLERS", "METHOD", "PAPER_TABLE2", "PAPER_ROWS", "RunSpec", "plan", "run_paper",
    "check_claims", "add_arguments", "main_from_args", "main", "T_START",
]

CONTROLLERS = ("adaptive", "lee", "lee-adaptive", "logmap")
#: the paper's reference labels
METHOD = {"lee": "[16]", "lee-adaptive": "[17]", "logmap": "[22]", "adaptive": "ours"}
METHOD_LONG = {
    "lee": "[16] Lee et al. 2010, geometric SE(3)",
    "lee-adaptive": "[17] Lee 2011, adaptive inertia (+ adaptive-mass backstepping)",
    "logmap": "[22] log-map geometric, nominal model",
    "adaptive": "ours (the paper's): backstepping + log map, adaptive m and J",
}
UNCERTAINTIES = ("none", "m", "J", "mJ")
UNC_LABEL = {"none": "none", "m": "m", "J": "J", "mJ": "m, J"}
HELIX_SCENARIO = {"none": "helix-nominal", "m": "helix-m", "J": "helix-J", "mJ": "helix-mJ"}
FIG8_CONDITIONS = ("nominal", "uncertain", "uncertain+cf")
FIG8_SCENARIO = {"nominal": "figure8-nominal", "uncertain": "figure8-uncertain",
                 "uncertain+cf": "figure8-uncertain"}
FIG8_LABEL = {"nominal": "nominal",
              "uncertain": "m, J + IMU + 20 ms motor lag (the paper's 6.4)",
              "uncertain+cf": "as above + complementary attitude filter (accelerometer noise in "
                              "the loop; extra)"}

#: The paper's Table 2 (equations.md section 10): (controller, uncertainty, X, Y, Z) in m^2.
PAPER_TABLE2 = (
    ("lee", "none", 0.0007, 0.0019, 0.0009),
    ("lee-adaptive", "none", 0.0008, 0.0018, 0.0009),
    ("adaptive", "none", 0.0009, 0.0018, 0.0009),
    ("lee-adaptive", "mJ", 0.0122, 0.0322, 0.0035),
    ("logmap", "m", 0.0027, 0.0137, 4.1671),
    ("logmap", "J", 190.6881, 100.2325, 11.6748),
    ("adaptive", "mJ", 0.0043, 0.0099, 0.0237),
)
PAPER_ROWS = tuple((c, u) for c, u, *_ in PAPER_TABLE2)

#: start of the averaging window (s): the tracking phase of the helix and the figure-8
T_START = 10.0
#: scenario lengths (s)
FULL_DURATIONS = {"flip": 22.0, "helix": 60.0, "figure8": 50.0}
QUICK_DURATIONS = {"flip": 22.0, "helix": 40.0, "figure8": 30.0}
#: noise seeds batched in the complementary-filter figure-8 runs
CF_SEEDS = 4
#: time-series decimation kept for the figures (samples at 200 Hz)
SERIES_EVERY = {"flip": 1, "helix": 2, "figure8": 2}
#: the paper's mass after the jump (kg)
MASS_AFTER = 0.093
#: claim thresholds
NOMINAL_FACTOR = 3.0
UNSTABLE_MSE = 1.0          # m^2: "unstable" = diverged or an MSE above this on some axis
LARGE_Z_MSE = 0.1           # m^2: "large altitude error" (RMS ~0.32 m) ...
LARGE_Z_RATIO = 10.0        # ... and 10x ours under m, J on that axis
EXT_SUFFIX = "+ext"         # run names of the saturation-aware extension
MASS_TOL = 0.05             # relative: final |m_hat - 0.093| <= 5 % of 0.093

CSV_FMT = ".6e"

#: Extra section: the shipped learned policies (``policies.load_pretrained``) beside the adaptive
#: controller, all flown through the Gymnasium environment (``evaluate.compare.evaluate_one``)
#: on the paper's tracks; ``(train.tracks name, condition)``.
LEARNED_CASES = (("helix", "nominal"), ("helix", "uncertain"),
                 ("figure8", "nominal"), ("figure8", "uncertain"))
#: the controller flown through the same environment path, as the reference of that section
LEARNED_REFERENCE = "adaptive"


# ------------------------------------------------------------------------------------------
# run plan
# ------------------------------------------------------------------------------------------
@dataclass(frozen=True)
class RunSpec:
    """One ``fly`` call. ``condition``: the helix uncertainty or the figure-8 condition."""

    group: str            # "flip" | "helix" | "figure8"
    scenario: str         # quad_env.scenarios name
    controller: str
    condition: str
    duration: float
    estimator: str | None = None
    num_vehicles: int = 1
    series: bool = False  # keep time series (figures)
    law: str = "paper"    # "paper": saturation_aware=False; "extension": the one configuration

    @property
    def name(self) -> str:
        suffix = EXT_SUFFIX if self.law == "extension" else ""
        return f"{self.group}/{self.controller}/{self.condition}{suffix}"


def plan(quick: bool = False) -> list[RunSpec]:
    """The runs of one ``paper`` invocation, in execution order."""
    d = QUICK_DURATIONS if quick else FULL_DURATIONS
    runs = [RunSpec("flip", "flip", "adaptive", "none", d["flip"], series=True)]
    for u in UNCERTAINTIES:
        for c in CONTROLLERS:
            runs.append(RunSpec("helix", HELIX_SCENARIO[u], c, u, d["helix"],
                                series=(c, u) in PAPER_ROWS))
    for cond in FIG8_CONDITIONS:
        for c in CONTROLLERS:
            cf = cond == "uncertain+cf"
            runs.append(RunSpec("figure8", FIG8_SCENARIO[cond], c, cond, d["figure8"],
                                estimator="complementary" if cf else None,
                                num_vehicles=CF_SEEDS if cf else 1,
                                series=(cond == "uncertain")))
    # the same helix and figure-8 runs with the saturation-aware extension (issue 12)
    for r in list(runs):
        if r.group in ("helix", "figure8"):
            runs.append(dataclasses.replace(
                r, law="extension",
                series=r.group == "figure8" and r.condition == "uncertain"))
    return runs


# ------------------------------------------------------------------------------------------
# cache key, provenance
# ------------------------------------------------------------------------------------------
def _root() -> Path:
    return Path(__file__).resolve().parents[1]


#: the modules a ``fly`` run executes (their sources key the cache)
FINGERPRINT_MODULES = (
    "quad_env.params", "quad_env.so3", "quad_env.rng", "quad_env.dynamics", "quad_env.sensors",
    "quad_env.trajectories", "quad_env.scenarios", "policies.allocation", "policies.core",
    "policies.gains", "policies.simulate",
)


def code_fingerprint() -> str:
    """Hash of the sources a run depends on (``FINGERPRINT_MODULES``, not the environments,
    training or pretrained-policy code), this module, and the numpy / numba versions."""
    import importlib

    import numba

    h = hashlib.sha256()
    for name in FINGERPRINT_MODULES:
        f = Path(importlib.import_module(name).__file__)
        h.update(name.encode())
        h.update(f.read_bytes())
    h.update(Path(__file__).read_bytes())
    h.update(np.__version__.encode())
    h.update(numba.__version__.encode())
    return h.hexdigest()


def _gains_for(spec: RunSpec):
    """The airframe's one configuration (``GeometricGains.for_airframe``), with the paper's
    law exactly (``saturation_aware=False``) unless the run is an extension run."""
    from quad_env import scenarios
    from policies.gains import GeometricGains

    return GeometricGains.for_airframe(scenarios.get(spec.scenario).params,
                                       saturation_aware=spec.law == "extension")


def run_key(spec: RunSpec, seed: int, fingerprint: str) -> str:
    from policies.simulate import law_code

    gains = _gains_for(spec).pack(law_code(spec.controller))
    cfg = dict(asdict(spec), seed=int(seed), gains=[float(x).hex() for x in gains],
               code=fingerprint, t_start=T_START)
    return hashlib.sha256(json.dumps(cfg, sort_keys=True).encode()).hexdigest()[:24]


def git_revision() -> dict:
    root = _root()

    def git(*args):
        try:
            r = subprocess.run(["git", *args], cwd=root, capture_output=True, text=True,
                               timeout=10)
            return r.stdout.strip() if r.returncode == 0 else None
        except (OSError, subprocess.SubprocessError):
            return None

    rev = git("rev-parse", "HEAD")
    status = git("status", "--porcelain", "--untracked-files=no")
    return {"revision": rev, "dirty": bool(status) if status is not None else None}


def versions() -> dict:
    import matplotlib
    import numba

    out = {"python": platform.python_version(), "numpy": np.__version__,
           "numba": numba.__version__, "matplotlib": matplotlib.__version__}
    try:
        import gymnasium

        out["gymnasium"] = gymnasium.__version__
    except ImportError:  # pragma: no cover - a declared dependency
        out["gymnasium"] = None
    return out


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
    from policies.simulate import tracking_mse

    t = res["t"]
    dt = float(res["ctrl_dt"])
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
    """Fly one run; returns (summary, series)."""
    from quad_env import scenarios
    from policies.simulate import fly

    sc = scenarios.get(spec.scenario)
    res = fly(sc, spec.controller, gains=_gains_for(spec), num_vehicles=spec.num_vehicles,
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


# ------------------------------------------------------------------------------------------
# extra section: learned and residual policies through the environment
# ------------------------------------------------------------------------------------------
def learned_fingerprint(names: list[str]) -> str:
    """Hash of what a learned-section run depends on: every source file of ``quad_env``,
    ``policies`` and ``train`` (the env, the residual wrapper, the track definitions),
    ``evaluate/compare.py`` (the episode runner and its metrics), the shipped model files of
    ``names`` (weights and JSON), this module, and the versions of numpy, numba and
    gymnasium (the models run in numpy)."""
    import importlib

    from policies.pretrained import PRETRAINED_DIR

    h = hashlib.sha256()
    root = _root()
    files = [f for pkg in ("quad_env", "policies", "train") for f in (root / pkg).rglob("*.py")]
    for f in sorted(files) + [root / "evaluate" / "compare.py"]:
        h.update(str(f.relative_to(root)).encode())
        h.update(f.read_bytes())
    for mod in ("numpy", "numba", "gymnasium"):
        h.update(f"{mod}={getattr(importlib.import_module(mod), '__version__', '?')}".encode())
    for n in names:
        for f in sorted(Path(PRETRAINED_DIR).glob(f"{n}.*")):
            if f.suffix in (".safetensors", ".json"):
                h.update(f.name.encode())
                h.update(f.read_bytes())
    h.update(Path(__file__).read_bytes())
    h.update(np.__version__.encode())
    return h.hexdigest()


def run_learned(durations: dict, seed: int, cache_dir: Path | None, log: Callable[[str], None],
                names: list[str] | None = None, cases=LEARNED_CASES) -> dict:
    """The extra section's runs: ``LEARNED_REFERENCE`` and every shipped learned policy (or
    ``names``) on ``cases``, one episode each (env seed ``seed``), episodes capped at the run's
    helix / figure-8 durations. Returns ``{"rows": [...], "skipped": None or the reason}``
    (skipped when nothing is shipped); the shipped models run in numpy from their code-free
    files, so neither torch nor stable-baselines3 is needed. Each row is
    cached in ``cache_dir`` (keyed by ``learned_fingerprint``), so an interrupted run resumes."""
    from evaluate.compare import _policy_factories, evaluate_one
    from policies.pretrained import available

    names = list(available()) if names is None else list(names)
    if not names:
        return {"rows": [], "skipped": "no shipped learned policy (policies/pretrained is empty)"}
    factories = _policy_factories([LEARNED_REFERENCE] + names, {})
    fp = learned_fingerprint(names)
    rows = []
    total = len(cases) * len(factories)
    t0 = time.perf_counter()
    for track_name, cond in cases:
        dur = float(durations[track_name])
        for name, (factory, _att) in factories.items():
            key = hashlib.sha256(json.dumps(dict(policy=name, track=track_name, cond=cond,
                                                 seed=int(seed), duration=dur, code=fp),
                                            sort_keys=True).encode()).hexdigest()[:24]
            path = None if cache_dir is None else cache_dir / f"learned-{key}.json"
            row = None
            row = _learned_cache_load(path) if path is not None else None
            hit = row is not None
            if row is None:
                try:
                    row = evaluate_one(factory, track_name, cond, episodes=1, seed=int(seed),
                                       duration=dur)
                    row = dict(policy=name, **{k: v for k, v in row.items()
                                                if k != "per_episode_mse"})
                    if path is not None:
                        write_json(path, _json_safe(row))
                except Exception as e:  # noqa: BLE001 - one bad model must not sink the table
                    row = dict(policy=name, track=track_name, condition=cond,
                               error=f"{type(e).__name__}: {e}")
            row["cache_key"] = key
            row["cached"] = hit
            rows.append(row)
            status = (f"ERROR {row['error']}" if "error" in row else
                      "crashed" if row["crash_rate"] > 0 else
                      f"MSE {row['mse']:.4g} (x {row['mse_x']:.3g} y {row['mse_y']:.3g} "
                      f"z {row['mse_z']:.3g})")
            log(f"[paper] learned {len(rows):2d}/{total} {name:<13s} {track_name:<8s} {cond:<9s} "
                f"{'cached' if hit else 'flown '} {status}  [elapsed "
                f"{time.perf_counter() - t0:6.1f} s]")
    return {"rows": rows, "skipped": None}


_LEARNED_KEYS = ("policy", "track", "condition", "crash_rate", "mse", "mse_x", "mse_y", "mse_z",
                 "final_error", "steps")


def _learned_cache_load(path: Path) -> dict | None:
    """A cached learned row, or None when missing, damaged or incomplete. ``_json_safe`` writes
    NaN as null and +-inf as strings; both are turned back into floats."""
    try:
        raw = json.loads(path.read_text())
    except (OSError, ValueError):
        return None
    if not isinstance(raw, dict) or any(k not in raw for k in _LEARNED_KEYS):
        return None

    def num(v):
        if v is None:
            return math.nan
        if v in ("inf", "Infinity"):
            return math.inf
        if v in ("-inf", "-Infinity"):
            return -math.inf
        return v

    return {k: num(v) for k, v in raw.items()}


def format_learned(section: dict, durations: dict) -> str:
    """Markdown of the extra section (learned and residual policies)."""
    L = ["## Learned and residual policies (extra)", ""]
    if section.get("skipped"):
        L += [f"Skipped: {section['skipped']}.", ""]
        return "\n".join(L)
    L.append(f"Flown through the Gymnasium environment (`gym.make`, the policy's own observation "
             f"and action path; one episode, the helix {durations['helix']:g} s and the figure-8 "
             f"{durations['figure8']:g} s long, MSE over t >= {T_START:g} s). "
             f"`{LEARNED_REFERENCE}` is the adaptive controller on the same path, the reference "
             "for these rows. It follows the table above's `policies.simulate.fly` run to "
             "about 1e-9 m until the controller first saturates (the helix and figure-8 "
             "starts); from there the numbers differ, because the environment clips each "
             "component of the normalized action to [-1, 1] where `fly` hands the wrench to "
             "the mixer after its own yaw limit. The learned models are the shipped ones "
             "(`policies.load_pretrained`), trained on `quad_env/RandomTrack-v0`, never on these "
             "tracks; `python -m evaluate compare` has the same policies over 10 seeds and the "
             "randomized condition.")
    L.append("")
    L.append("| policy | track | condition | X | Y | Z | sum | vs adaptive | final error (m) | note |")
    L.append("|---|---|---|---|---|---|---|---|---|---|")
    ref = {(r["track"], r["condition"]): r for r in section["rows"]
           if r["policy"] == LEARNED_REFERENCE}
    for r in section["rows"]:
        if "error" in r:
            L.append(f"| {r['policy']} | {r['track']} | {r['condition']} | "
                     + " | ".join(["-"] * 6) + f" | error: {r['error']} |")
            continue
        crashed = r["crash_rate"] > 0
        cells = ["crashed"] * 3 + ["-"] if crashed else \
            [_fmt(r["mse_x"]), _fmt(r["mse_y"]), _fmt(r["mse_z"]), _fmt(r["mse"])]
        b = ref.get((r["track"], r["condition"]))
        rel = "-"
        if b is not None and r["policy"] != LEARNED_REFERENCE and not crashed \
                and "error" not in b and b["crash_rate"] == 0 and b["mse"] > 0:
            rel = f"{100.0 * (r['mse'] / b['mse'] - 1.0):+.1f} %"
        # one episode: the vector steps flown are the steps until it ended (200 Hz control)
        note = (f"crashed (terminated at t = {r['steps'] / 200.0:.2f} s)" if crashed else "")
        L.append(f"| {r['policy']} | {r['track']} | {r['condition']} | " + " | ".join(cells)
                 + f" | {rel} | {_fmt(r['final_error'])} | {note} |")
    L.append("")
    return "\n".join(L)


# ------------------------------------------------------------------------------------------
# tables and claims
# ------------------------------------------------------------------------------------------
def _mse_row(S: dict) -> tuple[np.ndarray, np.ndarray, float, float]:
    """(mean MSE (3,) over the non-diverged vehicles (inf when all diverged), std of the
    total over vehicles, diverged fraction, first divergence time)."""
    mse = np.asarray(S["mse"], dtype=np.float64)
    div = np.asarray(S["diverged"], dtype=bool)
    frac = float(div.mean())
    tdiv = float(np.nanmin(S["diverged_time"])) if div.any() else math.nan
    if div.all():
        return np.full(3, math.inf), math.nan, frac, tdiv
    good = mse[~div]
    std = float(np.std(good.sum(axis=1))) if good.shape[0] > 1 else math.nan
    return good.mean(axis=0), std, frac, tdiv


def _helix_rows(summ: dict[str, dict]) -> list[dict]:
    paper = {(c, u): (x, y, z) for c, u, x, y, z in PAPER_TABLE2}
    order = list(PAPER_ROWS) + [(c, u) for u in UNCERTAINTIES for c in CONTROLLERS
                                if (c, u) not in PAPER_ROWS]
    rows = []
    for c, u in order:
        S = summ[f"helix/{c}/{u}"]
        mse, _, frac, tdiv = _mse_row(S)
        rows.append(dict(
            group="helix", kind="paper" if (c, u) in paper else "extra", controller=c,
            method=METHOD[c], condition=u, num_vehicles=S["num_vehicles"],
            window=S["window"], mse=mse.tolist(), mse_sum=float(mse.sum()), mse_sum_std=math.nan,
            diverged_fraction=frac, diverged_time=tdiv,
            mse_before_divergence=S["mse_before_divergence"][0],
            paper=list(paper.get((c, u), (math.nan,) * 3)),
            m_hat_final=S["m_hat_final"][0],
        ))
    return rows


def _fig8_rows(summ: dict[str, dict]) -> list[dict]:
    rows = []
    for cond in FIG8_CONDITIONS:
        for c in CONTROLLERS:
            S = summ[f"figure8/{c}/{cond}"]
            mse, std, frac, tdiv = _mse_row(S)
            rows.append(dict(
                group="figure8", kind="extra" if cond == "uncertain+cf" else "paper",
                controller=c, method=METHOD[c], condition=cond, num_vehicles=S["num_vehicles"],
                window=S["window"], mse=mse.tolist(), mse_sum=float(mse.sum()), mse_sum_std=std,
                diverged_fraction=frac, diverged_time=tdiv,
                mse_before_divergence=S["mse_before_divergence"][0], paper=[math.nan] * 3,
                m_hat_final=float(np.mean(S["m_hat_final"])),
                max_speed=float(np.max(S["max_speed"])),
                max_roll_deg=float(np.max(S["max_roll_deg"])),
                saturated_fraction=float(np.mean(S["saturated_fraction"])),
                rpm_max=float(np.max(S["rpm_max"])),
            ))
    return rows


def check_claims(summ: dict[str, dict]) -> list[dict]:
    """The paper's qualitative claims (issue 5), each with its criterion, PASS/FAIL and the
    measured numbers."""
    def H(c, u):
        return summ[f"helix/{c}/{u}"]

    def total(S):
        m, _, _, _ = _mse_row(S)
        return float(m.sum())

    def fmt(x):
        return _fmt(x)

    claims = []
    # 1. nominal tracking of the three helix methods within a factor of 3
    tot = {c: total(H(c, "none")) for c in ("lee", "lee-adaptive", "adaptive")}
    fin = [v for v in tot.values() if math.isfinite(v)]
    ratio = (max(fin) / min(fin)) if len(fin) == 3 and min(fin) > 0 else math.inf
    claims.append(dict(
        id="nominal_within_3x",
        claim="nominal helix: [16], [17] and ours track within a factor of 3 of each other "
              "(total MSE)",
        criterion=f"max/min of the total MSE <= {NOMINAL_FACTOR:g}",
        passed=bool(ratio <= NOMINAL_FACTOR),
        measured=f"total MSE [16] {fmt(tot['lee'])}, [17] {fmt(tot['lee-adaptive'])}, "
                 f"ours {fmt(tot['adaptive'])} m^2; ratio {ratio:.2f}",
        values=dict(totals=tot, ratio=ratio),
    ))
    # 2. [22] unstable under J
    S = H("logmap", "J")
    m, _, frac, tdiv = _mse_row(S)
    unstable = frac > 0 or bool(np.any(m > UNSTABLE_MSE))
    claims.append(dict(
        id="logmap_unstable_J",
        claim="[22] is unstable under the inertia jump (J)",
        criterion=f"diverged (left the 100 m region / non-finite) or an axis MSE > "
                  f"{UNSTABLE_MSE:g} m^2",
        passed=bool(unstable),
        measured=(f"diverged at t={tdiv:.2f} s" if frac > 0 else
                  f"not diverged; MSE {_fmt3(m)} m^2"),
        values=dict(diverged_time=tdiv, mse=m.tolist(),
                    mse_before_divergence=S["mse_before_divergence"][0]),
    ))
    # 3. [22] with m: large altitude error
    m22, _, frac22, tdiv22 = _mse_row(H("logmap", "m"))
    mo, _, _, _ = _mse_row(H("adaptive", "mJ"))
    ok = (frac22 == 0 and m22[2] > LARGE_Z_MSE and m22[2] > LARGE_Z_RATIO * mo[2])
    claims.append(dict(
        id="logmap_m_altitude",
        claim="[22] under the mass jump (m) has a large altitude error",
        criterion=f"not diverged, Z MSE > {LARGE_Z_MSE:g} m^2 and > {LARGE_Z_RATIO:g}x ours "
                  "under m, J",
        passed=bool(ok),
        measured=(f"[22] m: MSE {_fmt3(m22)} m^2 (Z RMS {math.sqrt(m22[2]):.3f} m)"
                  if math.isfinite(m22[2]) else f"[22] m diverged at t={tdiv22:.2f} s")
                 + f"; ours m, J: Z {fmt(mo[2])} m^2",
        values=dict(mse=m22.tolist(), ours_mJ_z=float(mo[2])),
    ))
    # 4. ours under m, J: bounded, lowest total MSE among the uncertain rows
    So = H("adaptive", "mJ")
    mo_, _, fo, _ = _mse_row(So)
    ours_tot = float(mo_.sum())
    others = {f"{METHOD[c]} {UNC_LABEL[u]}": total(H(c, u))
              for c, u in PAPER_ROWS if u != "none" and c != "adaptive"}
    others_mJ = {f"{METHOD[c]} m, J (extra)": total(H(c, "mJ"))
                 for c in CONTROLLERS if c != "adaptive" and (c, "mJ") not in PAPER_ROWS}
    bounded = fo == 0 and So["clamp_mass"][0] == 0 and math.isfinite(ours_tot)
    lowest = all(ours_tot < v for v in others.values())
    claims.append(dict(
        id="ours_mJ_best",
        claim="ours under m, J stays bounded with the lowest total MSE among the uncertain "
              "rows of Table 2",
        criterion="not diverged, and total MSE below every other uncertain paper row "
                  "([17] m, J; [22] m; [22] J)",
        passed=bool(bounded and lowest),
        measured=f"ours m, J {fmt(ours_tot)} m^2 vs "
                 + ", ".join(f"{k} {fmt(v)}" for k, v in others.items())
                 + "; (extra rows, not part of the claim: "
                 + ", ".join(f"{k} {fmt(v)}" for k, v in others_mJ.items()) + ")",
        values=dict(ours=ours_tot, others=others, extra_mJ=others_mJ,
                    max_position_error=So["max_position_error"][0]),
    ))
    # 5. m_hat bounded and converging toward 0.093 kg
    items = []
    ok_all = True
    for c, u in (("adaptive", "mJ"), ("adaptive", "m")):
        S = H(c, u)
        mh = S["m_hat_final"][0]
        bounded = (S["clamp_mass"][0] == 0 and S["m_hat_min"][0] > 0
                   and not S["diverged"][0])
        conv = (abs(mh - MASS_AFTER) <= MASS_TOL * MASS_AFTER
                and S["m_err_end"][0] < S["m_err_after_jump"][0])
        ok_all &= bool(bounded and conv)
        items.append(f"ours {UNC_LABEL[u]}: m_hat in [{S['m_hat_min'][0]:.4f}, "
                     f"{S['m_hat_max'][0]:.4f}] kg, final {mh:.4f} kg, mean |m_hat - m| "
                     f"{S['m_err_after_jump'][0]:.4f} kg over 20-25 s -> "
                     f"{S['m_err_end'][0]:.5f} kg over the last 5 s, "
                     f"{int(S['clamp_mass'][0])} projection clamps")
    claims.append(dict(
        id="m_hat_converges",
        claim="m_hat stays bounded and converges toward 0.093 kg",
        criterion=f"no projection clamp, m_hat > 0, final |m_hat - 0.093| <= "
                  f"{MASS_TOL:.0%} of 0.093, and the mean error over the last 5 s below that "
                  "over the 5 s after the jump (ours under m, J and under m)",
        passed=ok_all,
        measured="; ".join(items),
        values={},
    ))
    return claims


# ------------------------------------------------------------------------------------------
# formatting
# ------------------------------------------------------------------------------------------
def _fmt(x) -> str:
    """Human format: 3 significant digits."""
    x = float(x)
    if math.isnan(x):
        return "-"
    if math.isinf(x):
        return "inf"
    if x == 0:
        return "0"
    if 1e-3 <= abs(x) < 1e4:
        return f"{x:.3g}" if abs(x) < 1 else f"{x:.4g}"
    return f"{x:.2e}"


def _fmt3(v) -> str:
    return "(" + ", ".join(_fmt(x) for x in v) + ")"


def _csv_num(x) -> str:
    x = float(x)
    if math.isnan(x):
        return "nan"
    if math.isinf(x):
        return "inf" if x > 0 else "-inf"
    return format(x, CSV_FMT)


CSV_COLUMNS = ("law", "group", "kind", "method", "controller", "condition", "num_vehicles",
               "window_start_s", "window_end_s", "mse_x", "mse_y", "mse_z", "mse_sum",
               "mse_sum_std", "diverged_fraction", "diverged_time_s", "pre_div_mse_x",
               "pre_div_mse_y", "pre_div_mse_z", "paper_x", "paper_y", "paper_z",
               "m_hat_final")


def format_csv(rows: list[dict]) -> str:
    lines = [",".join(CSV_COLUMNS)]
    for r in rows:
        vals = [r.get("law", "paper"), r["group"], r["kind"], r["method"], r["controller"],
                r["condition"],
                str(int(r["num_vehicles"])), _csv_num(r["window"][0]), _csv_num(r["window"][1]),
                *[_csv_num(x) for x in r["mse"]], _csv_num(r["mse_sum"]),
                _csv_num(r["mse_sum_std"]), _csv_num(r["diverged_fraction"]),
                _csv_num(r["diverged_time"]),
                *[_csv_num(x) for x in r["mse_before_divergence"]],
                *[_csv_num(x) for x in r["paper"]], _csv_num(r["m_hat_final"])]
        lines.append(",".join(vals))
    return "\n".join(lines) + "\n"


def _window_text(quick: bool, durations: dict) -> str:
    h = durations["helix"]
    base = (f"Averaging window: the tracking phase t >= {T_START:g} s of a {h:g} s run that "
            "starts at rest at (0, 0, -5) (equations.md section 10: the paper gives neither the "
            "window nor the run length), every 200 Hz control sample, MSE per axis in m^2.")
    if quick:
        base += (f" QUICK RUN: the helix is cut to {h:g} s (window {T_START:g}-{h:g} s), the "
                 f"figure-8 to {durations['figure8']:g} s; these numbers are not comparable "
                 "with the paper's 60 s run (use the full run).")
    return base


def format_extension(rows: list[dict], f8rows: list[dict], claims: list[dict]) -> str:
    """The section of the saturation-aware extension: every helix and figure-8 row flown again
    with ``saturation_aware=True`` (the same configuration otherwise), and the claims on it."""
    L = ["## With the saturation-aware extension (law: extension)", "",
         "The same runs with `GeometricGains.for_airframe(params)` as shipped "
         "(`saturation_aware=True`: thrust-vector bound, tilt governor, augmented-error mass law; "
         "policies/README.md). Applied to all four controllers (the same output stage).", "",
         "| track | method | condition | X | Y | Z | sum | m_hat final |",
         "|---|---|---|---|---|---|---|---|"]
    for r in rows + f8rows:
        if r["diverged_fraction"] > 0:
            cells = [f"diverged at t={r['diverged_time']:.2f} s"] + [""] * 3
        else:
            cells = [_fmt(x) for x in r["mse"]] + [_fmt(r["mse_sum"])]
        L.append(f"| {r['group']} | {r['method']} | {r['condition']} | " + " | ".join(cells)
                 + f" | {r['m_hat_final']:.4f} |")
    L += ["", "| claim (with the extension) | result | measured |", "|---|---|---|"]
    for c in claims:
        L.append(f"| {c['claim']} | **{'PASS' if c['passed'] else 'FAIL'}** | {c['measured']} |")
    L.append("")
    return "\n".join(L)


def format_markdown(rows: list[dict], f8rows: list[dict], flip: dict, claims: list[dict],
                    meta: dict, fig2: dict, learned: str = "", extension: str = "") -> str:
    quick = meta["quick"]
    d = meta["durations"]
    L: list[str] = []
    L.append("# Table 2: elliptical helix tracking, position MSE per axis (m^2)")
    L.append("")
    L.append("Law: every row of Table 2, the figure-8 rows and Figs. 3-4 fly the paper's law "
             "exactly (`GeometricGains.for_airframe(params, saturation_aware=False)`: one "
             "configuration for every track, no per-scenario preset); the section \"With the "
             "saturation-aware extension\" and Fig. 5 fly the same runs with the shipped "
             "configuration (`saturation_aware=True`).")
    L.append("")
    L.append(_window_text(quick, d))
    L.append("")
    L.append(f"Seed {meta['seed']}; git revision {meta['git']['revision'] or 'unknown'}"
             + (" (with uncommitted changes)" if meta["git"].get("dirty") else "")
             + f"; {'quick' if quick else 'full'} run. Regenerate with "
             f"`python -m evaluate paper{' --quick' if quick else ''} --seed {meta['seed']}`.")
    L.append("")
    L.append("| | method | uncertainty | ours X | ours Y | ours Z | ours sum | paper X | "
             "paper Y | paper Z | paper sum | note |")
    L.append("|---|---|---|---|---|---|---|---|---|---|---|---|")
    for r in rows:
        div = r["diverged_fraction"] > 0
        if div:
            ours = ["diverged"] * 3 + ["-"]
            pre = r["mse_before_divergence"]
            note = (f"diverged at t={r['diverged_time']:.2f} s; MSE over {T_START:g} s <= t < "
                    f"{r['diverged_time']:.2f} s: {_fmt3(pre)}")
        else:
            ours = [_fmt(x) for x in r["mse"]] + [_fmt(r["mse_sum"])]
            note = ""
        if r["kind"] == "paper":
            pap = [f"{x:.4f}" for x in r["paper"]] + [f"{sum(r['paper']):.4f}"]
        else:
            pap = ["-"] * 4
            note = ("extra (not in the paper)" + ("; " + note if note else ""))
        L.append(f"| {'paper row' if r['kind'] == 'paper' else 'extra'} | {r['method']} | "
                 f"{UNC_LABEL[r['condition']]} | " + " | ".join(ours) + " | "
                 + " | ".join(pap) + f" | {note} |")
    L.append("")
    L.append("Methods: " + "; ".join(f"{METHOD[c]} = {METHOD_LONG[c]}" for c in
                                     ("lee", "lee-adaptive", "logmap", "adaptive")) + ". "
             "Matched gains (equations.md section 7). \"diverged\": the position error "
             "exceeded 100 m or the command went non-finite (`policies.simulate.fly` then stops "
             "flying that vehicle); the paper's simulator kept integrating, hence its finite "
             "numbers for [22] under J.")
    L.append("")
    # ---- claims
    L.append("## Claims")
    L.append("")
    L.append("| claim | criterion | result | measured |")
    L.append("|---|---|---|---|")
    for c in claims:
        L.append(f"| {c['claim']} | {c['criterion']} | **{'PASS' if c['passed'] else 'FAIL'}** "
                 f"| {c['measured']} |")
    fails = [c for c in claims if not c["passed"]]
    L.append("")
    if fails:
        L.append("**Not reproduced:** " + "; ".join(c["claim"] for c in fails) + ". The "
                 "measured numbers are in the table above; every controller was flown under "
                 "every uncertainty (the extra rows) with the controllers' shipped gains "
                 "(`GeometricGains.for_airframe`), on the real plant (rotor saturation, motor "
                 "lag where the scenario has one).")
    else:
        L.append("All claims reproduce.")
    L.append("")
    # ---- figure-8
    L.append("## Figure-8 (paper section 6.4), position MSE per axis (m^2)")
    L.append("")
    L.append(f"Window t >= {T_START:g} s of a {d['figure8']:g} s run starting at rest at "
             "(8, 0, -4). The paper gives no numbers for this scenario. Rows with more than one "
             "vehicle are the mean over noise seeds (std of the sum beside it).")
    L.append("")
    L.append("| method | condition | X | Y | Z | sum | max speed (m/s) | max roll (deg) | "
             "saturated steps | max rotor rpm | m_hat end (kg) | note |")
    L.append("|---|---|---|---|---|---|---|---|---|---|---|---|")
    for r in f8rows:
        if r["diverged_fraction"] >= 1.0:
            cells = ["diverged"] * 3 + ["-"]
        else:
            cells = [_fmt(x) for x in r["mse"]] + [
                _fmt(r["mse_sum"]) + (f" +- {_fmt(r['mse_sum_std'])}"
                                      if math.isfinite(r["mse_sum_std"]) else "")]
        note = []
        if r["diverged_fraction"] > 0:
            note.append(f"diverged at t={r['diverged_time']:.2f} s "
                        f"({r['diverged_fraction']:.0%} of {r['num_vehicles']} seeds)")
        if r["num_vehicles"] > 1:
            note.append(f"{r['num_vehicles']} noise seeds")
        if r["kind"] == "extra":
            note.append("extra")
        L.append(f"| {r['method']} | {FIG8_LABEL[r['condition']]} | " + " | ".join(cells)
                 + f" | {r['max_speed']:.2f} | {r['max_roll_deg']:.1f} | "
                 f"{r['saturated_fraction']:.1%} | {r['rpm_max']:.0f} | {r['m_hat_final']:.4f} "
                 f"| {'; '.join(note)} |")
    L.append("")
    if extension:
        L.append(extension)
    if learned:
        L.append(learned)
    # ---- flip
    L.append("## 360 degree flip (paper section 6.2), ours")
    L.append("")
    L.append(f"Attitude-only turn about body y during {flip['flip_start']:g}-"
             f"{flip['flip_end']:g} s: pitch swept {flip['pitch_sweep_deg']:.1f} deg, body-y "
             f"rate integral {flip['body_y_turn_deg']:.1f} deg, max attitude error "
             f"{flip['r_err_max_segment']:.3f} rad during the turn and "
             f"{flip['r_err_max_after']:.3f} rad after it (the w_d step at its ends), max x "
             f"drift {flip['x_drift_max']:.3f} m, altitude lost during the turn "
             f"{flip['altitude_loss_segment']:.3f} m, final distance to (0, 0, -2) "
             f"{flip['final_distance']:.3f} m.")
    L.append("")
    L.append(f"Adaptation during the flip (no uncertainty: the true m and J are nominal): "
             f"max |J - J_hat|_2 = {flip['J_err_max']:.3g} kg m^2 "
             f"({flip['J_err_max'] / flip['J_norm']:.1f}x |J|), {flip['J_err_final']:.3g} at "
             f"the end; m_hat in [{flip['m_hat_min']:.4f}, {flip['m_hat_max']:.4f}] kg, final "
             f"{flip['m_hat_final']:.4f} kg (true 0.063); the mixer saturated in "
             f"{flip['saturated_fraction_segment']:.0%} of the turn's control steps, commanded "
             f"torque up to {flip['torque_cmd_over_available_max']:.1f}x what the rotors can "
             "give on an axis.")
    L.append("")
    L.append("## Fig. 2: bounds of |J_l(r)^-T|_F over |r| < pi")
    L.append("")
    L.append(f"Numerically over {fig2['samples']} samples of S: rho_m = {fig2['rho_m']:.6f} "
             f"(at r -> 0; sqrt(3) = {math.sqrt(3):.6f}), rho_M = {fig2['rho_M']:.6f} (as |r| -> "
             f"pi; sqrt(1 + pi^2/2) = {math.sqrt(1 + math.pi ** 2 / 2):.6f}); the norm depends on "
             f"|r| only (max spread over axes {fig2['axis_spread']:.1e}). Both bounds are "
             "positive, as the paper's Theorem 2 needs.")
    L.append("")
    L.append("## Gains")
    L.append("")
    L.append("Every run uses `GeometricGains.for_airframe(params)` (the airframe's one "
             "configuration), with `saturation_aware=False` (the paper's law) except the "
             "extension runs (`+ext`); the packed gains are part of each run's cache key.")
    L.append("")
    for desc, names in meta.get("gains", {}).items():
        L.append(f"- `{desc}`: {', '.join(names)}")
    L.append("")
    L.append("## Figures")
    L.append("")
    for f in meta.get("figures", []):
        L.append(f"- `{f}`")
    L.append("")
    L.append("## Why our numbers differ from the paper's")
    L.append("")
    L.append(meta["differences"])
    L.append("")
    return "\n".join(L)


def differences(summ: dict[str, dict], flip: dict) -> str:
    """The paragraph on where and why our numbers differ from the paper's (numbers from this
    run)."""
    from quad_env import scenarios
    from policies.gains import GeometricGains

    def S(name):
        return summ[name]

    def tot(name):
        return float(_mse_row(S(name))[0].sum())

    prm = scenarios.get("helix-nominal").params
    g = GeometricGains.for_airframe(scenarios.get("helix-nominal").params)
    kpv = float(g.K_v[2, 2] * g.K_p[2, 2] + 1.0)
    offset = prm.gravity * (MASS_AFTER - prm.mass) / prm.mass / kpv
    z22 = _mse_row(S("helix/logmap/m"))[0][2]
    tw_after = prm.max_thrust / (MASS_AFTER * prm.gravity)
    sat_h = S("helix/adaptive/mJ")["saturated_fraction"][0]
    sat_f = S("figure8/adaptive/uncertain")["saturated_fraction"][0]
    x_nom = _mse_row(S("helix/adaptive/none"))[0][0]
    x_nom12 = S("helix/adaptive/none")["mse_after_transient"][0][0]
    f8 = S("figure8/adaptive/uncertain")
    ours_mj, l17_mj = tot("helix/adaptive/mJ"), tot("helix/lee-adaptive/mJ")
    je = S("helix/adaptive/mJ")["J_err_final"][0] / float(np.linalg.norm(
        scenarios.PAPER_INERTIA_AFTER, ord=2))
    paper_tot = {(c, u): x + y + z for c, u, x, y, z in PAPER_TABLE2}
    p_ours, p_17 = paper_tot[("adaptive", "mJ")], paper_tot[("lee-adaptive", "mJ")]
    return (
        "Our plant is not MathWorks' Parrot Mambo simulator, and the same story comes out with "
        "different magnitudes. (1) Actuators: each rotor is limited to "
        f"[{prm.rotor_speed_min:.0f}, {prm.rotor_speed_max:.0f}] rad/s (thrust/weight "
        f"{prm.thrust_to_weight:.2f} nominal, {tw_after:.2f} after the mass jump) and the mixer "
        "keeps roll/pitch torque first, then yaw, then collective thrust; after the 51-fold "
        "inertia jump the 4.4 cm arms give 51 times less angular acceleration, so the mixer "
        f"saturates in {sat_h:.0%} of the helix tracking steps (ours, m, J) and {sat_f:.0%} of "
        f"the figure-8's, and in {flip['saturated_fraction_segment']:.0%} of the flip's "
        "(commanded torque up to "
        f"{flip['torque_cmd_over_available_max']:.0f}x the available). The figure-8 adds a "
        "20 ms motor lag; MathWorks' motor map is static. (2) Gains: ours are tuned on this "
        f"plant and matched across the four methods (K_p = {g.K_p[0, 0]:g}, "
        f"K_v = {g.K_v[0, 0]:g}, K_r = {g.K_r[0, 0] / g.nominal_inertia[0, 0]:g} J_nom, "
        f"K_w = {g.K_w[0, 0] / g.nominal_inertia[0, 0]:g} J_nom, gamma_m = {g.gamma_m:g}, "
        f"gamma_J = {g.gamma_J:g}; the figure-8 under uncertainty needs its own softer preset), "
        "not the paper's unpublished values. Several rows follow directly from them: [22] "
        "under m flies with a nominal-mass thrust and settles "
        f"g dm / (m (K_v K_p + 1)) = {offset:.2f} m low, hence its Z MSE of {_fmt(z22)} m^2 "
        + ("(the paper's 4.17 m^2 points to softer position gains); " if z22 < 4.1671 else
           "(the paper: 4.17 m^2); ")
        + "with our gains (stiff attitude gains, chosen to survive the jump) [17] and ours "
        f"under m, J come out {p_17 / l17_mj:.0f}x and {p_ours / ours_mj:.0f}x below the paper's totals "
        f"({_fmt(l17_mj)} and {_fmt(ours_mj)} m^2 against "
        f"{p_17:.4f} and {p_ours:.4f}), with a smaller gap between them "
        f"({1 - ours_mj / l17_mj:.0%} against the paper's {1 - p_ours / p_17:.0%}), since [17] "
        "uses the same adaptive-mass backstepping loop here (the paper does not say what its "
        "position loop is). (3) Window: the paper states neither the averaging window nor the "
        "run length; over t >= 10 s the transient after the helix reference's (1, pi/7, 0) m/s "
        f"velocity step at 10 s dominates the nominal X error ({_fmt(x_nom)} m^2 for ours, "
        f"against the paper's 0.0009; {_fmt(x_nom12)} m^2 over t >= 12 s). (4) Divergence: `fly` stops a vehicle once its position "
        "error passes 100 m and reports the time; the paper's simulator integrated on, hence its "
        "finite 190/100/12 m^2 for [22] under J. (5) Figure-8: our closed loop peaks at "
        f"{max(f8['max_speed']):.1f} m/s and {max(f8['max_roll_deg']):.0f} deg of roll after the "
        f"5.6 m/s reference velocity step (the paper: above 9 m/s and above 30 deg), rotor "
        f"speeds {min(f8['rpm_min']):.0f}-{max(f8['rpm_max']):.0f} rpm. (6) Inertia estimate: "
        f"bounded, but at the end of the helix |J - J_hat|_2 is still {je:.0%} of |J| (ours, "
        "m, J): the references excite the axes too little for J_hat to converge, which the "
        "paper's theory (boundedness) does not promise either."
    )


# ------------------------------------------------------------------------------------------
# driver
# ------------------------------------------------------------------------------------------
def _json_safe(o):
    if isinstance(o, dict):
        return {str(k): _json_safe(v) for k, v in o.items()}
    if isinstance(o, (list, tuple)):
        return [_json_safe(v) for v in o]
    if isinstance(o, np.ndarray):
        return _json_safe(o.tolist())
    if isinstance(o, (np.floating, float)):
        x = float(o)
        if math.isnan(x):
            return None
        if math.isinf(x):
            return "inf" if x > 0 else "-inf"
        return x
    if isinstance(o, np.integer):
        return int(o)
    if isinstance(o, np.bool_):
        return bool(o)
    return o


def run_paper(out: str | Path = "results/paper", seed: int = 0, quick: bool = False, *,
              figures: bool = True, use_cache: bool = True, learned: bool = True,
              log: Callable[[str], None] | None = None) -> dict:
    """Run everything and write the outputs into ``out``; returns the results dict (what
    ``results.json`` holds, non-finite floats as in Python). ``learned``: add the extra
    section of the shipped learned policies (``run_learned``; no torch needed)."""
    from quad_env.progress import Heartbeat, compile_notice

    if log is None:
        def log(msg: str) -> None:
            print(msg, flush=True)

    # a line at once, then one at least every 8 s (numba compiles for a minute or more on a
    # cold cache; a single long run can take longer than that)
    with Heartbeat("[paper]", log=log) as hb:
        hb.log(f"[paper] starting: {'quick' if quick else 'full'} run -> {out}")
        notice = compile_notice("[paper]")
        if notice:
            hb.log(notice)
        return _run_paper(out, seed, quick, figures=figures, use_cache=use_cache,
                          learned=learned, log=hb.log, stage=hb.stage)


def _run_paper(out, seed, quick, *, figures, use_cache, learned, log, stage) -> dict:
    import numba

    t0 = time.perf_counter()
    out = Path(out)
    out.mkdir(parents=True, exist_ok=True)
    cache_dir = out / ".cache"
    runs = plan(quick)
    durations = QUICK_DURATIONS if quick else FULL_DURATIONS
    fp = code_fingerprint()
    log(f"[paper] {'quick' if quick else 'full'} run, seed {seed}, {len(runs)} runs -> {out}")
    prev_threads = numba.get_num_threads()
    numba.set_num_threads(1)
    summaries: dict[str, dict] = {}
    series: dict[str, dict] = {}
    keys: dict[str, str] = {}
    cached: dict[str, bool] = {}
    try:
        for i, spec in enumerate(runs, 1):
            key = run_key(spec, seed, fp)
            keys[spec.name] = key
            path = cache_dir / f"{key}.npz"
            t1 = time.perf_counter()
            stage(f"flying {spec.name} ({i}/{len(runs)}, {spec.duration:.0f} s simulated)")
            hit = _cache_load(path) if use_cache and path.exists() else None
            if hit is not None:
                S, ser = hit
                cached[spec.name] = True
            else:
                S, ser = execute(spec, seed)
                cached[spec.name] = False
                if use_cache:
                    _cache_store(path, S, ser)
            summaries[spec.name] = S
            series[spec.name] = ser
            m, _, frac, tdiv = _mse_row(S)
            status = (f"diverged at t={tdiv:.2f} s" if frac >= 1 else
                      f"MSE {_fmt3(m)}" + (f", {frac:.0%} diverged" if frac > 0 else ""))
            if spec.group == "flip":
                status = (f"pitch swept {S['flip']['pitch_sweep_deg']:.0f} deg, final error "
                          f"{S['flip']['final_distance']:.3f} m")
            log(f"[paper] {i:2d}/{len(runs)} {spec.name:<30s} {spec.duration:4.0f} s x"
                f"{spec.num_vehicles} {'cached' if cached[spec.name] else 'flown'} "
                f"{time.perf_counter() - t1:5.2f} s  {status}  [elapsed "
                f"{time.perf_counter() - t0:6.1f} s]")
    finally:
        numba.set_num_threads(prev_threads)

    if learned:
        stage("the learned-policy rows")
        learned_section = run_learned(durations, seed, cache_dir if use_cache else None, log)
        if learned_section["skipped"]:
            log(f"[paper] learned-policy rows skipped: {learned_section['skipped']}")
    else:
        learned_section = {"rows": [], "skipped": "not requested (--no-learned)"}

    rows = _helix_rows(summaries)
    f8rows = _fig8_rows(summaries)
    claims = check_claims(summaries)
    ext_summ = dict(summaries)
    ext_summ.update({k[:-len(EXT_SUFFIX)]: v for k, v in summaries.items()
                     if k.endswith(EXT_SUFFIX)})
    ext_rows = _helix_rows(ext_summ)
    ext_f8rows = _fig8_rows(ext_summ)
    ext_claims = check_claims(ext_summ)
    for r in rows + f8rows:
        r["law"] = "paper"
    for r in ext_rows + ext_f8rows:
        r["law"] = "extension"
    flip = summaries["flip/adaptive/none"]["flip"]

    from evaluate import figures as figs

    t_fig = time.perf_counter()
    fig2 = figs.jl_inv_bounds()
    fig_files: list[str] = []
    if figures:
        from quad_env import scenarios

        plant = scenarios.get("helix-nominal").base_params
        log("[paper] figures ...")
        stage("drawing the figures")
        fig_files.append(figs.fig2(fig2, out / "fig2_jl_inv_bounds.png"))
        fig_files.append(figs.fig3(series["flip/adaptive/none"], out / "fig3_flip.png"))
        fig_files.append(figs.fig4({(c, u): series[f"helix/{c}/{u}"] for c, u in PAPER_ROWS},
                                   {(c, u): summaries[f"helix/{c}/{u}"] for c, u in PAPER_ROWS},
                                   out / "fig4_helix.png", max_thrust=plant.max_thrust))
        # the figure-8 under the paper's conditions with the extension: with the paper's law
        # and the one configuration every controller diverges there (Table 2's figure-8 rows)
        fig_files.append(figs.fig5(series["figure8/adaptive/uncertain" + EXT_SUFFIX],
                                   {c: series[f"figure8/{c}/uncertain{EXT_SUFFIX}"]
                                    for c in CONTROLLERS},
                                   out / "fig5_figure8.png",
                                   rpm_limits=(plant.rotor_speed_min, plant.rotor_speed_max)))
        fig_files = [Path(f).name for f in fig_files]
        log(f"[paper] figures done in {time.perf_counter() - t_fig:.1f} s")

    gains: dict[str, list[str]] = {}
    for name, S in summaries.items():
        gains.setdefault(S["gains"], []).append(name)
    meta = dict(quick=quick, seed=int(seed), durations=durations, git=git_revision(),
                figures=fig_files, gains=gains, differences=differences(summaries, flip))
    md = format_markdown(rows, f8rows, flip, claims, meta, fig2,
                         learned=format_learned(learned_section, durations),
                         extension=format_extension(ext_rows, ext_f8rows, ext_claims))
    csv_text = format_csv(rows + f8rows + ext_rows + ext_f8rows)
    wall = time.perf_counter() - t0
    results = dict(
        config=dict(quick=quick, seed=int(seed), durations=durations, t_start=T_START,
                    cf_seeds=CF_SEEDS, window_note=_window_text(quick, durations)),
        git=meta["git"], versions=versions(), code_fingerprint=fp,
        paper_table2=[dict(controller=c, method=METHOD[c], uncertainty=u, mse=[x, y, z])
                      for c, u, x, y, z in PAPER_TABLE2],
        table2=rows, figure8=f8rows, flip=flip, claims=claims, fig2=fig2,
        extension=dict(table2=ext_rows, figure8=ext_f8rows, claims=ext_claims),
        runs={k: dict(summary=v, cache_key=keys[k], cached=cached[k])
              for k, v in summaries.items()},
        figures=fig_files, wall_time_s=wall, differences=meta["differences"],
        learned=learned_section,
    )
    write_text(out / "table2.md", md)
    write_text(out / "table2.csv", csv_text)
    write_json(out / "results.json", _json_safe(results))
    if use_cache and cache_dir.is_dir():  # drop entries of older code / configurations
        live = set(keys.values()) | {f"learned-{r['cache_key']}" for r in learned_section["rows"]}
        # learned rows are pruned only when the section ran (--no-learned keeps them)
        stale = [*cache_dir.glob("*.npz")]
        if learned_section["skipped"] is None:
            stale += cache_dir.glob("learned-*.json")
        for f in stale:
            if f.stem not in live:
                try:
                    f.unlink()
                except OSError:
                    pass
    n_pass = sum(c["passed"] for c in claims)
    log("")
    log(_console_table(rows))
    log("")
    for c in claims:
        log(f"[paper] claim {'PASS' if c['passed'] else 'FAIL'}: {c['claim']} -- {c['measured']}")
    for c in ext_claims:
        log(f"[paper] with the extension: claim {'PASS' if c['passed'] else 'FAIL'}: "
            f"{c['claim']} -- {c['measured']}")
    log(f"[paper] {n_pass}/{len(claims)} claims pass with the paper's law, "
        f"{sum(c['passed'] for c in ext_claims)}/{len(ext_claims)} with the extension; wrote table2.md, table2.csv, "
        f"results.json{', ' + ', '.join(fig_files) if fig_files else ''} in {out}")
    log(f"[paper] wall time {wall:.1f} s ({sum(not v for v in cached.values())} runs flown, "
        f"{sum(cached.values())} from the cache)")
    return results


def _console_table(rows: list[dict]) -> str:
    L = [f"{'':6s} {'method':6s} {'unc.':5s} {'ours X':>9s} {'ours Y':>9s} {'ours Z':>9s} "
         f"{'paper X':>9s} {'paper Y':>9s} {'paper Z':>9s}"]
    for r in rows:
        if r["diverged_fraction"] > 0:
            ours = f"{'diverged at t=' + format(r['diverged_time'], '.2f') + ' s':>29s}"
        else:
            ours = " ".join(f"{_fmt(x):>9s}" for x in r["mse"])
        pap = (" ".join(f"{x:9.4f}" for x in r["paper"]) if r["kind"] == "paper"
               else f"{'(extra)':>9s}")
        L.append(f"{r['kind']:6s} {r['method']:6s} {UNC_LABEL[r['condition']]:5s} {ours} {pap}")
    return "\n".join(L)


# ------------------------------------------------------------------------------------------
# command line
# ------------------------------------------------------------------------------------------
def add_arguments(p: argparse.ArgumentParser) -> None:
    p.add_argument("--out", default="results/paper", help="output folder (default results/paper)")
    p.add_argument("--seed", type=int, default=0, help="noise seed (default 0)")
    p.add_argument("--quick", action="store_true",
                   help="shortened scenarios (CI, < 60 s); checks the same claims")
    p.add_argument("--no-cache", action="store_true",
                   help="fly every run again (ignore and do not write DIR/.cache)")
    p.add_argument("--no-figures", action="store_true", help="skip the PNG figures")
    p.add_argument("--no-learned", action="store_true",
                   help="skip the extra rows of the shipped learned and residual policies")


def main_from_args(args: argparse.Namespace) -> int:
    try:
        res = run_paper(args.out, seed=args.seed, quick=args.quick,
                        figures=not args.no_figures, use_cache=not args.no_cache,
                        learned=not args.no_learned)
    except KeyboardInterrupt:
        print(f"\n[paper] interrupted: no output file is half-written; finished runs are cached "
              f"in {Path(args.out) / '.cache'}, run the same command again to resume",
              file=sys.stderr, flush=True)
        return 130
    if args.quick and not all(c["passed"] for c in res["claims"]):
        return 1  # --quick is the CI check of the claims
    return 0


def main(argv: list[str] | None = None) -> int:
    p = argparse.ArgumentParser(prog="python -m evaluate paper", description=__doc__,
                                formatter_class=argparse.RawDescriptionHelpFormatter)
    add_arguments(p)
    return main_from_args(p.parse_args(argv))
