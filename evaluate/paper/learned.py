"""The extra section of ``python -m evaluate paper``: the shipped learned and residual policies
(``policies.load_pretrained``) and the adaptive controller as their reference, flown through the
Gymnasium environment on the paper's tracks (``run_learned``), each row cached as JSON."""

from __future__ import annotations

import hashlib
import json
import math
import time
from pathlib import Path
from typing import Callable

import numpy as np

from quad_env.atomic import write_json
from evaluate.paper.plan import LEARNED_CASES, LEARNED_REFERENCE, _root
from evaluate.paper.tables import json_safe


def learned_fingerprint(names: list[str]) -> str:
    """Hash of what a learned-section run depends on: every source file of ``quad_env``,
    ``policies`` and ``train`` (the env, the residual wrapper, the track definitions),
    ``evaluate/compare.py`` (the episode runner and its metrics), the shipped model files of
    ``names`` (weights and JSON), this module and the plan, and the versions of numpy, numba and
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
    for f in (Path(__file__), Path(__file__).with_name("plan.py")):
        h.update(f.read_bytes())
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
            row = _learned_cache_load(path) if path is not None else None
            hit = row is not None
            if row is None:
                try:
                    row = evaluate_one(factory, track_name, cond, episodes=1, seed=int(seed),
                                       duration=dur)
                    row = dict(policy=name, **{k: v for k, v in row.items()
                                                if k != "per_episode_mse"})
                    if path is not None:
                        write_json(path, json_safe(row))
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
