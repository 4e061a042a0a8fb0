"""The steady-rate sections of ``python -m evaluate bench``: plant, env, aero, policy, loop."""

from __future__ import annotations

from evaluate.bench.measure import (ENV_ID, CpuMeter, make_row, measure_alternately,
                                    measure_workload, section, settings, stats, us_row)
from evaluate.bench.workloads import (loop_single_workload, loop_vector_workload, plant_workload,
                                      policy_workload, single_env_workload, vector_env_workload)

PLANT_SIZES = (1, 64, 1024, 4096, 16384)
VEC_SIZES = (64, 1024, 4096, 16384)
LOOP_SIZES = (64, 1024, 4096, 16384)
POLICY_SIZES = (1, 64, 1024, 4096, 16384)
ACTION_TYPES = ("thrust_torque", "motor_speeds", "ctbr")


# ---- sections ------------------------------------------------------------------------------
@section("plant")
def bench_plant(quick: bool) -> list[dict]:
    rows = []
    for n in (1, 64, 1024) if quick else PLANT_SIZES:
        wl = plant_workload(n)
        r = measure_workload(wl, quick)
        rows.append(make_row("plant", f"plant.step_wrench N={n}", n, "vehicle-steps/s", r, dt=wl.dt,
                             series="plant"))
    return rows


@section("env")
def bench_env(quick: bool) -> list[dict]:
    rows = []
    for at in ACTION_TYPES:
        wl = single_env_workload(at)
        r = measure_workload(wl, quick)
        rows.append(make_row("env", f"gym.make {ENV_ID.split('/')[-1]} {at}", 1, "env-steps/s", r,
                             dt=wl.dt, series=f"env.single.{at}", action_type=at))
    for n in (64, 1024) if quick else VEC_SIZES:
        for on in (True, False):
            wl = vector_env_workload(n, imu=on, randomize=on)
            r = measure_workload(wl, quick)
            tag = "imu+rand" if on else "plain"
            rows.append(make_row("env", f"gym.make_vec N={n} {tag}", n, "env-steps/s", r, dt=wl.dt,
                                 series=f"env.vector.{tag}", imu=on, randomize=on))
    n = 1024 if quick else 4096
    wl = vector_env_workload(n, imu=True, randomize=True, actions="hover")
    r = measure_workload(wl, quick)
    rows.append(make_row("env", f"gym.make_vec N={n} imu+rand, hover actions", n, "env-steps/s", r,
                         dt=wl.dt, imu=True, randomize=True, actions="hover"))
    return rows


@section("aero")
def bench_aero(quick: bool) -> list[dict]:
    """Aerodynamics + Dryden wind ("storm") on vs off, alternately (see the module docstring)."""
    rows = []
    cases = [("plant.step_wrench", n, lambda n, on: plant_workload(
        n, aero=on, wind="storm" if on else None)) for n in ((1, 256) if quick else (1, 1024))]
    n_vec = 256 if quick else 1024
    # near-hover actions and no position/ground termination for both: the drifting vehicles
    # of the windy case then reset no more often than the others (kernel cost, not resets)
    cases.append(("gym.make_vec", n_vec, lambda n, on: vector_env_workload(
        n, imu=False, randomize=False, actions="hover", max_position_error=1e4,
        ground_altitude=None,
        **({"params": __import__("quad_env").QuadrotorParams.mambo(aero=True), "wind": "storm"}
           if on else {}))))
    for what, n, factory in cases:
        off, on = factory(n, False), factory(n, True)
        meter = CpuMeter()
        try:
            r = measure_alternately({"off": off.run, "on": on.run}, **settings(quick))
        finally:
            off.close()
            on.close()
        fc = meter.foreign_cores()
        unit = "vehicle-steps/s" if what.startswith("plant") else "env-steps/s"
        for k, label in (("off", "no aero, no wind"), ("on", "aero + storm wind (Dryden)")):
            rows.append(make_row("aero", f"{what} N={n} {label}", n, unit,
                                 {**r[k], "foreign_cores": fc}, dt=off.dt,
                                 series=f"aero.{what}.{k}"))
        ratios = [a / b for a, b in zip(r["on"]["rates"], r["off"]["rates"])]
        rows.append({"section": "aero", "name": f"{what} N={n} aero+wind / off", "n": n,
                     "unit": "x", **stats(ratios), "foreign_cores": fc, "series": "aero.ratio"})
    return rows


@section("policy")
def bench_policy(quick: bool) -> list[dict]:
    import policies

    rows = []
    big = 1024 if quick else 4096
    for name in policies.names():
        sizes = (1, big) if (quick or name != "adaptive") else POLICY_SIZES
        for n in sizes:
            wl = policy_workload(name, n)
            r = measure_workload(wl, quick)
            if n == 1:
                rows.append(us_row("policy", f"{name}.predict N=1", r, series=f"policy.{name}",
                                    policy=name))
            else:
                rows.append(make_row("policy", f"{name}.predict N={n}", n, "vehicle-evals/s", r,
                                     series=f"policy.{name}", policy=name))
    return rows


@section("loop")
def bench_loop(quick: bool) -> list[dict]:
    wl = loop_single_workload()
    r = measure_workload(wl, quick)
    rows = [make_row("loop", "adaptive + gym.make N=1", 1, "env-steps/s", r, dt=wl.dt,
                     series="loop")]
    for n in (64, 1024) if quick else LOOP_SIZES:
        wl = loop_vector_workload(n)
        r = measure_workload(wl, quick)
        rows.append(make_row("loop", f"adaptive + gym.make_vec N={n}", n, "env-steps/s", r,
                             dt=wl.dt, series="loop"))
    return rows
