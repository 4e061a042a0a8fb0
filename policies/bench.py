"""Controller cost: ``python -m policies.bench`` (also ``policies.bench.benchmark()``).

Measures the adaptive controller through ``predict`` (the whole obs -> action path) at N = 1
(microseconds per call) and batched (vehicle-evaluations per second), and the bare compiled core.
The issue's targets: at most 10 us per call at N = 1, at least 5M vehicle-evaluations per second
at N = 4096 (this needs several cores: one core does about 1-2M/s).
"""

from __future__ import annotations

import time

import numpy as np

__all__ = ["benchmark", "main"]


def _obs(n: int) -> np.ndarray:
    from quad_env.records import OBS_DIM, OBS_LAYOUT

    rng = np.random.default_rng(0)
    obs = np.zeros((n, OBS_DIM), dtype=np.float32)
    obs[:, OBS_LAYOUT["rotation"]] = np.eye(3).ravel()
    obs[:, OBS_LAYOUT["att_ref_rotation"]] = np.eye(3).ravel()
    errors = 0.1 * rng.normal(size=(n, 6))
    obs[:, OBS_LAYOUT["position_error"]] = errors[:, :3]
    obs[:, OBS_LAYOUT["velocity_error"]] = errors[:, 3:]
    return obs


def _time(fn, min_time: float = 0.3) -> float:
    fn()
    reps = 1
    while True:
        t = time.perf_counter()
        for _ in range(reps):
            fn()
        dt = time.perf_counter() - t
        if dt >= min_time:
            return dt / reps
        reps *= 4


def benchmark(controller: str = "adaptive", batch_sizes=(1, 64, 4096)) -> dict:
    """``{N: {"predict_s": seconds per call, "predict_evals_per_s": ..., "core_evals_per_s":
    ...}}`` for the controller ``controller`` (thrust_torque actions, Mambo defaults)."""
    import numba

    import policies
    from policies import core

    pol = policies.make(controller)
    out = {"threads": numba.get_num_threads()}
    for n in batch_sizes:
        obs = _obs(n)
        _, st = pol.predict(obs)
        tp = _time(lambda: pol.predict(obs, st))
        inp = np.ascontiguousarray(obs[:, pol._idx].astype(np.float64))
        w = np.empty((n, 4))
        nst = np.empty_like(st)
        g = pol.packed_gains
        tc = _time(lambda: core.control_batch(inp, st, g, pol.ctrl_dt, w, nst))
        out[n] = dict(predict_s=tp, predict_evals_per_s=n / tp, core_s=tc, core_evals_per_s=n / tc)
    return out


def main() -> None:
    res = benchmark()
    print(f"numba threads: {res.pop('threads')}")
    for n, r in res.items():
        print(f"N={n:5d}  predict {r['predict_s'] * 1e6:9.2f} us/call  "
              f"{r['predict_evals_per_s'] / 1e6:7.2f} M evals/s   core {r['core_evals_per_s'] / 1e6:7.2f} M evals/s")


if __name__ == "__main__":
    main()
