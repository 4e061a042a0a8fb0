"""The run plan of ``python -m evaluate paper``: what is flown (``RunSpec``, ``plan``), the
paper's reference numbers, and what keys a run in the cache (``run_key``, ``code_fingerprint``)
and records the provenance (``git_revision``, ``versions``)."""

from __future__ import annotations

import dataclasses
import hashlib
import json
import platform
import subprocess
from dataclasses import asdict, dataclass
from pathlib import Path

import numpy as np

from policies import core as policies_core
from policies import laws

#: the controllers of Table 2 and their labels: the law registry (``policies.laws``)
CONTROLLERS = tuple(law.name for law in laws.LAWS)
METHOD = {law.name: law.reference for law in laws.LAWS}
METHOD_LONG = {law.name: law.title for law in laws.LAWS}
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
#: run names of the saturation-aware extension end in this
EXT_SUFFIX = "+ext"
#: noise seeds batched in the complementary-filter figure-8 runs
CF_SEEDS = 4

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
    return Path(__file__).resolve().parents[2]


#: the modules a ``fly`` run executes (their sources key the cache)
FINGERPRINT_MODULES = (
    "quad_env.params", "quad_env.so3", "quad_env.rng", "quad_env.dynamics", "quad_env.sensors",
    "quad_env.trajectories", "quad_env.scenarios", "quad_env.records", "quad_env.airframe",
    "quad_env.wind", "quad_env.envs.task", "quad_env.envs.core", "quad_env.envs.vector_env",
    "quad_env.mixer", "quad_env.rigid_body", "quad_env.aero", "quad_env.plant",
    "quad_env.envs.reset_kernel", "quad_env.envs.observe_kernel", "quad_env.envs.settings",
    "policies.gains", "policies.geometric", *policies_core.KERNEL_MODULES,
    "evaluate.rollout", "evaluate.paper.plan", "evaluate.paper.run",
)


def code_fingerprint() -> str:
    """Hash of the sources a run depends on (``FINGERPRINT_MODULES``, not the environments,
    training or pretrained-policy code; this package's plan and run modules), and the numpy /
    numba versions."""
    import importlib

    import numba

    h = hashlib.sha256()
    for name in FINGERPRINT_MODULES:
        f = Path(importlib.import_module(name).__file__)
        h.update(name.encode())
        h.update(f.read_bytes())
    h.update(np.__version__.encode())
    h.update(numba.__version__.encode())
    return h.hexdigest()


def gains_for(spec: RunSpec):
    """The airframe's one configuration (``GeometricGains.for_airframe``), with the paper's
    law exactly (``saturation_aware=False``) unless the run is an extension run."""
    from quad_env import scenarios
    from policies.gains import GeometricGains

    return GeometricGains.for_airframe(scenarios.get(spec.scenario).params,
                                       saturation_aware=spec.law == "extension")


def run_key(spec: RunSpec, seed: int, fingerprint: str) -> str:
    gains = gains_for(spec).pack(laws.get(spec.controller).code)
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
