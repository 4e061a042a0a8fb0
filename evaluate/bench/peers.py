"""Peer simulators on the same workloads as ``evaluate.bench``'s, measured alternately with ours.

``python -m evaluate bench [which] --peers`` runs, after our own sections, each pair below:
a warm-up call of both, then ``repeats`` rounds of (ours, peer), each timed for ``min_time``
seconds, so both sides see the same machine load; the ratio ours/peer is printed round by
round and its median reported.

Peers (``benchmarks/requirements-peers.txt``; PyFlyt needs numpy < 2, so they live in a
separate virtual environment with this project installed beside them):

- RotorPy 3.0.0: its ``Multirotor`` (scipy ``solve_ivp`` RK45 over each control period) +
  ``SE3Control`` loop with a ``ThreeDCircularTraj`` reference, the loop of its ``simulate`` without
  IMU, motion capture and estimator; ``SE3Control.update`` alone; ``Multirotor.step`` alone; its
  batched torch ``QuadrotorEnv`` (an SB3 ``VecEnv``, ``cmd_ctbm`` actions, RK4) and its batched
  ``BatchedMultirotor`` + ``BatchedSE3Control`` loop. Rates: control 200 Hz as ours; RotorPy's
  batched classes take one RK4 step per control period (physics 200 Hz: their API has no
  substeps) and ``Multirotor`` an adaptive RK45 step, where ours takes 5 RK4 substeps (1 kHz).
- PyFlyt 0.29.0 (PyBullet): ``PyFlyt/QuadX-Hover-v4`` through ``gym.make``; its physics runs at
  240 Hz (fixed) and the agent rate must divide 120 Hz, so it runs at ``agent_hz=120``, the
  closest to our 200 Hz. PyFlyt has no batched environment.

Torch runs RotorPy's batched classes on one intra-op thread (``QUAD_BENCH_TORCH_THREADS``
changes it): its tensors are N x 3, below torch's parallel grain size, and its thread pool
slows down 25-50x when another process holds one of the two cores.

Our side always uses our default 200 Hz control / 1 kHz physics. Figures per second are
steps (or calls) of each side's own control period; ``sim_s_per_s`` compares simulated time.
When a peer is missing, its pairs are skipped with a message naming what to install.
"""

from __future__ import annotations

import importlib
import os
from copy import deepcopy

import numpy as np

from evaluate.bench.measure import CTRL_DT, CpuMeter, fmt, settings, stats, timed
from evaluate.bench.workloads import (Workload, cycling, loop_single_workload,
                                      loop_vector_workload, plant_workload, policy_workload,
                                      random_actions, single_env_workload, vector_env_workload)

REQUIREMENTS = "benchmarks/requirements-peers.txt"


# ---- availability --------------------------------------------------------------------------
def _probe(modules: list[str]) -> tuple[bool, str]:
    for m in modules:
        try:
            importlib.import_module(m)
        except Exception as exc:  # noqa: BLE001 (ImportError, or a broken binary dependency)
            return False, f"{m} not importable ({type(exc).__name__}: {exc})"
    return True, ""


def _version(dist: str) -> str | None:
    try:
        from importlib.metadata import version

        return version(dist)
    except Exception:  # noqa: BLE001
        return None


PEERS = {
    "rotorpy": ["rotorpy.vehicles.multirotor", "rotorpy.controllers.quadrotor_control"],
    "rotorpy-batched": ["torch", "torchdiffeq", "roma", "rotorpy.vehicles.multirotor"],
    "rotorpy-env": ["torch", "torchdiffeq", "roma", "stable_baselines3",
                    "rotorpy.learning.quadrotor_environments"],
    "pyflyt": ["pybullet", "PyFlyt.gym_envs"],
}


def availability() -> dict:
    out = {}
    for name, mods in PEERS.items():
        ok, why = _probe(mods)
        out[name] = {"available": ok, "reason": why or None}
    out["versions"] = {d: _version(d) for d in ("rotorpy", "PyFlyt", "pybullet", "torch",
                                                "torchdiffeq", "roma", "stable_baselines3",
                                                "numpy", "gymnasium")}
    return out


# ---- RotorPy workloads -----------------------------------------------------------------------
def _rotorpy_params() -> dict:
    from rotorpy.vehicles.crazyflie_params import quad_params

    return quad_params


def _rotorpy_hover_speed(p: dict) -> float:
    return float(np.sqrt(p["mass"] * 9.81 / (p["num_rotors"] * p["k_eta"])))


def _rotorpy_state(p: dict, x0=(0.0, 0.0, 0.0)) -> dict:
    w = _rotorpy_hover_speed(p)
    return {"x": np.array(x0, dtype=float), "v": np.zeros(3), "q": np.array([0.0, 0.0, 0.0, 1.0]),
            "w": np.zeros(3), "wind": np.zeros(3), "rotor_speeds": np.full(4, w)}


def _rotorpy_traj():
    from rotorpy.trajectories.circular_traj import ThreeDCircularTraj

    # a horizontal circle of 1 m radius, 10 s per lap (like our helix's horizontal part)
    return ThreeDCircularTraj(center=np.zeros(3), radius=np.array([1.0, 1.0, 0.0]),
                              freq=np.array([0.1, 0.1, 0.0]))


def rotorpy_plant_workload(dt: float = CTRL_DT) -> Workload:
    from rotorpy.vehicles.multirotor import Multirotor

    p = _rotorpy_params()
    s0 = _rotorpy_state(p)
    veh = Multirotor(p, initial_state=deepcopy(s0))
    ctrl = {"cmd_motor_speeds": np.full(4, _rotorpy_hover_speed(p))}
    holder = {"s": deepcopy(s0)}

    def run():
        s = holder["s"]
        for _ in range(20):
            s = veh.step(s, ctrl, dt)
        holder["s"] = s
        return 20

    return Workload(run, 1, dt)


def rotorpy_controller_workload() -> Workload:
    from rotorpy.controllers.quadrotor_control import SE3Control

    p = _rotorpy_params()
    ctl = SE3Control(p)
    traj = _rotorpy_traj()
    s = _rotorpy_state(p, traj.update(0.0)["x"])
    flat = traj.update(1.0)

    def run():
        for _ in range(100):
            ctl.update(1.0, s, flat)
        return 100

    return Workload(run, 1, CTRL_DT)


def rotorpy_loop_workload(dt: float = CTRL_DT, episode: float = 20.0) -> Workload:
    """RotorPy's own loop (``rotorpy.simulate`` without sensors/estimator): reference, SE3
    controller, ``Multirotor.step``; restarts after ``episode`` seconds."""
    from rotorpy.controllers.quadrotor_control import SE3Control
    from rotorpy.vehicles.multirotor import Multirotor

    p = _rotorpy_params()
    traj = _rotorpy_traj()
    s0 = _rotorpy_state(p, traj.update(0.0)["x"])
    veh = Multirotor(p, initial_state=deepcopy(s0))
    ctl = SE3Control(p)
    holder = {"s": deepcopy(s0), "t": 0.0}

    def run():
        s, t = holder["s"], holder["t"]
        for _ in range(20):
            flat = traj.update(t)
            u = ctl.update(t, s, flat)
            s = veh.step(s, u, dt)
            t += dt
            if t >= episode:
                s, t = deepcopy(s0), 0.0
        holder.update(s=s, t=t)
        return 20

    return Workload(run, 1, dt)


def _rotorpy_batched(n: int):
    import torch
    from rotorpy.vehicles.multirotor import BatchedMultirotor, BatchedMultirotorParams

    p = _rotorpy_params()
    dev = torch.device("cpu")
    params = BatchedMultirotorParams([p for _ in range(n)], n, dev)
    w = _rotorpy_hover_speed(p)
    x0 = {"x": torch.zeros(n, 3, dtype=torch.double), "v": torch.zeros(n, 3, dtype=torch.double),
          "q": torch.tensor([0.0, 0.0, 0.0, 1.0], dtype=torch.double).repeat(n, 1),
          "w": torch.zeros(n, 3, dtype=torch.double), "wind": torch.zeros(n, 3, dtype=torch.double),
          "rotor_speeds": torch.full((n, 4), w, dtype=torch.double)}
    veh = BatchedMultirotor(params, n, deepcopy(x0), dev, control_abstraction="cmd_motor_speeds",
                            integrator="rk4")
    return params, x0, veh, dev


def _all_idxs(n: int):
    """All vehicles as an index tensor: RotorPy's default ``idxs=None`` builds a Python list
    per call, which costs it 2-3x; a tensor is the faster form of its own API."""
    import torch

    return torch.arange(n)


def rotorpy_batched_loop_workload(n: int, dt: float = CTRL_DT,
                                  episode: float = 20.0) -> Workload:
    """``BatchedMultirotor`` (RK4, one step per period) + ``BatchedSE3Control`` +
    ``BatchedThreeDCircularTraj`` for n vehicles."""
    from rotorpy.controllers.quadrotor_control import BatchedSE3Control
    from rotorpy.trajectories.circular_traj import BatchedThreeDCircularTraj

    params, x0, veh, dev = _rotorpy_batched(n)
    ctl = BatchedSE3Control(params, n, dev)
    traj = BatchedThreeDCircularTraj([[0.0, 0.0, 0.0]] * n, [[1.0, 1.0, 0.0]] * n,
                                     [[0.1, 0.1, 0.0]] * n, [False] * n)
    holder = {"s": deepcopy(x0), "t": 0.0}
    steps = max(1, 2000 // n)
    idxs = _all_idxs(n)

    def run():
        s, t = holder["s"], holder["t"]
        for _ in range(steps):
            flat = traj.update(t)
            u = ctl.update(t, s, flat, idxs)
            s = veh.step(s, u, dt, idxs)
            t += dt
            if t >= episode:
                s, t = deepcopy(x0), 0.0
        holder.update(s=s, t=t)
        return steps * n

    return Workload(run, n, dt)


def rotorpy_batched_controller_workload(n: int) -> Workload:
    from rotorpy.controllers.quadrotor_control import BatchedSE3Control
    from rotorpy.trajectories.circular_traj import BatchedThreeDCircularTraj

    params, x0, veh, dev = _rotorpy_batched(n)
    ctl = BatchedSE3Control(params, n, dev)
    traj = BatchedThreeDCircularTraj([[0.0, 0.0, 0.0]] * n, [[1.0, 1.0, 0.0]] * n,
                                     [[0.1, 0.1, 0.0]] * n, [False] * n)
    flat = traj.update(1.0)
    calls = max(1, 2000 // n)
    idxs = _all_idxs(n)

    def run():
        for _ in range(calls):
            ctl.update(1.0, x0, flat, idxs)
        return calls * n

    return Workload(run, n, CTRL_DT)


def rotorpy_env_workload(n: int, sim_rate: float = 1.0 / CTRL_DT) -> Workload:
    """RotorPy's batched Gymnasium/SB3 ``QuadrotorEnv`` (torch), ``cmd_ctbm`` (collective thrust
    and body moments, as our ``thrust_torque``), random actions, its own autoreset."""
    import torch
    from rotorpy.learning.quadrotor_environments import QuadrotorEnv

    p = _rotorpy_params()
    w = _rotorpy_hover_speed(p)
    x0 = {"x": torch.zeros(n, 3, dtype=torch.double), "v": torch.zeros(n, 3, dtype=torch.double),
          "q": torch.tensor([0.0, 0.0, 0.0, 1.0], dtype=torch.double).repeat(n, 1),
          "w": torch.zeros(n, 3, dtype=torch.double), "wind": torch.zeros(n, 3, dtype=torch.double),
          "rotor_speeds": torch.full((n, 4), w, dtype=torch.double)}
    env = QuadrotorEnv(n, initial_states=x0, control_mode="cmd_ctbm", quad_params=p,
                       max_time=20, sim_rate=int(sim_rate))
    env.seed(0)
    env.reset()
    return Workload(cycling(env.step, random_actions(n), max(1, 200 // n), n), n, 1.0 / sim_rate,
                    env.close)


class _quiet_stdout:
    """Send file descriptor 1 to /dev/null (C libraries print there) inside the block."""

    def __enter__(self):
        import os
        import sys

        sys.stdout.flush()
        self._saved = os.dup(1)
        self._null = os.open(os.devnull, os.O_WRONLY)
        os.dup2(self._null, 1)
        return self

    def __exit__(self, *exc):
        import os

        os.dup2(self._saved, 1)
        os.close(self._saved)
        os.close(self._null)
        return False


# ---- PyFlyt ----------------------------------------------------------------------------------
def pyflyt_env_workload(agent_hz: int = 120) -> Workload:
    """``gym.make("PyFlyt/QuadX-Hover-v4", agent_hz=120)``, random actions in its box, resets."""
    import gymnasium as gym
    import PyFlyt.gym_envs  # noqa: F401

    import warnings

    warnings.filterwarnings("ignore", module="gymnasium.utils.passive_env_checker")
    env = gym.make("PyFlyt/QuadX-Hover-v4", agent_hz=agent_hz)
    with _quiet_stdout():
        env.reset(seed=0)
    lo, hi = env.action_space.low, env.action_space.high
    acts = np.random.default_rng(0).uniform(lo, hi, (4096, lo.size)).astype(env.action_space.dtype)
    holder = {"i": 0}

    def run():
        i = holder["i"]
        for _ in range(50):
            _, _, term, trunc, _ = env.step(acts[i])
            i = (i + 1) & 4095
            if term or trunc:
                with _quiet_stdout():  # PyBullet prints on every reconnect
                    env.reset()
        holder["i"] = i
        return 50

    return Workload(run, 1, 1.0 / agent_hz, env.close)


# ---- pairs -----------------------------------------------------------------------------------
def measure_pair(name: str, peer: str, ours: Workload, theirs: Workload, *, unit: str,
                 quick: bool, n: int, plot: str | None = None, target_ratio: float | None = None,
                 note: str = "") -> dict:
    """Alternate ours and the peer ``repeats`` times (after one warm-up call of each) and
    return both rates and the ratio per round."""
    st = settings(quick)
    repeats = max(3, st["repeats"])
    min_time = st["min_time"] if quick else max(st["min_time"], 0.5)
    meter = CpuMeter()
    ours.run()
    theirs.run()
    a, b, ratio = [], [], []
    print(f"[peers] {name}: ours vs {peer}", flush=True)
    for k in range(repeats):
        ra = timed(ours.run, min_time)
        rb = timed(theirs.run, min_time)
        a.append(ra)
        b.append(rb)
        ratio.append(ra / rb)
        print(f"[peers]   round {k + 1}: ours {fmt(ra)}  {peer} {fmt(rb)}  {unit}  "
              f"ratio {ratio[-1]:.1f}x", flush=True)
    ours.close()
    theirs.close()
    sa, sb, sr = stats(a), stats(b), stats(ratio)
    row = {"name": name, "peer": peer, "n": n, "unit": unit, "note": note,
           "ours_median": sa["median"], "ours_min": sa["min"], "ours_max": sa["max"],
           "peer_median": sb["median"], "peer_min": sb["min"], "peer_max": sb["max"],
           "ours_rates": sa["rates"], "peer_rates": sb["rates"], "ratios": sr["rates"],
           "ratio_median": sr["median"], "ratio_min": sr["min"], "ratio_max": sr["max"],
           "ours_dt": ours.dt, "peer_dt": theirs.dt, "plot": plot, "target_ratio": target_ratio,
           "ours_sim_s_per_s": sa["median"] * ours.dt, "peer_sim_s_per_s": sb["median"] * theirs.dt,
           "foreign_cores": meter.foreign_cores()}
    print(f"[peers]   median ratio {sr['median']:.1f}x (min {sr['min']:.1f}, max {sr['max']:.1f}); "
          f"simulated s per wall s: ours {fmt(row['ours_sim_s_per_s'])}, {peer} "
          f"{fmt(row['peer_sim_s_per_s'])}", flush=True)
    return row


def _pairs(section: str, quick: bool) -> list[tuple[str, dict]]:
    """(peer key, measure_pair kwargs with workload factories) for one of our sections."""
    out: list[tuple[str, dict]] = []
    batch_sizes = (64,) if quick else (64, 1024, 4096)
    if section == "plant":
        out.append(("rotorpy", dict(
            name="plant N=1 (200 Hz step)", peer="RotorPy Multirotor.step",
            ours=lambda: plant_workload(1), theirs=rotorpy_plant_workload,
            unit="steps/s", n=1,
            note="ours: 5 RK4 substeps (1 kHz); RotorPy: scipy solve_ivp RK45 over 5 ms")))
    elif section == "policy":
        out.append(("rotorpy", dict(
            name="controller N=1", peer="RotorPy SE3Control.update",
            ours=lambda: policy_workload("adaptive", 1), theirs=rotorpy_controller_workload,
            unit="calls/s", n=1, note="ours: adaptive predict (obs -> normalized action)")))
        big = 1024 if quick else 4096
        out.append(("rotorpy-batched", dict(
            name=f"controller N={big}", peer="RotorPy BatchedSE3Control.update",
            ours=lambda: policy_workload("adaptive", big),
            theirs=lambda: rotorpy_batched_controller_workload(big),
            unit="vehicle-evals/s", n=big, note="RotorPy: torch, CPU")))
    elif section == "env":
        out.append(("rotorpy-env", dict(
            name="single env, random actions", peer="RotorPy QuadrotorEnv N=1",
            ours=lambda: single_env_workload(), theirs=lambda: rotorpy_env_workload(1),
            unit="env-steps/s", n=1, plot="RotorPy QuadrotorEnv (torch)",
            note="ours: gym.make Helix-v0, 200 Hz / 1 kHz; RotorPy: 200 Hz, one RK4 step per step")))
        out.append(("pyflyt", dict(
            name="single env, random actions", peer="PyFlyt QuadX-Hover-v4",
            ours=lambda: single_env_workload(), theirs=pyflyt_env_workload,
            unit="env-steps/s", n=1, plot="PyFlyt QuadX-Hover (PyBullet)",
            note="PyFlyt: agent 120 Hz (its maximum), physics 240 Hz (fixed)")))
        for n in batch_sizes:
            out.append(("rotorpy-env", dict(
                name=f"vector env N={n}, random actions", peer=f"RotorPy QuadrotorEnv N={n}",
                ours=lambda n=n: vector_env_workload(n, imu=False, randomize=False),
                theirs=lambda n=n: rotorpy_env_workload(n),
                unit="env-steps/s", n=n, plot="RotorPy QuadrotorEnv (torch)",
                note="ours: gym.make_vec, IMU and randomization off (RotorPy has neither)")))
    elif section == "loop":
        out.append(("rotorpy", dict(
            name="single-env closed loop 200 Hz", peer="RotorPy Multirotor+SE3Control",
            ours=lambda: loop_single_workload(), theirs=rotorpy_loop_workload,
            unit="steps/s", n=1, plot="RotorPy Multirotor+SE3Control", target_ratio=30.0,
            note="ours: adaptive predict + gym.make Helix-v0 step; RotorPy: traj.update + "
                 "SE3Control.update + Multirotor.step")))
        for n in batch_sizes:
            out.append(("rotorpy-batched", dict(
                name=f"batched closed loop N={n}", peer=f"RotorPy batched SE3 loop N={n}",
                ours=lambda n=n: loop_vector_workload(n),
                theirs=lambda n=n: rotorpy_batched_loop_workload(n),
                unit="env-steps/s", n=n, plot="RotorPy batched Multirotor+SE3Control (torch)",
                note="ours: adaptive + gym.make_vec; RotorPy: BatchedMultirotor (RK4, 200 Hz) + "
                     "BatchedSE3Control + BatchedThreeDCircularTraj")))
    return out


def run_peers(sections: list[str], quick: bool) -> dict:
    """The peer pairs of ``sections``; skipped with a message when a peer is missing."""
    avail = availability()
    result: dict = {"availability": avail, "pairs": [], "skipped": []}
    missing = [k for k in PEERS if not avail[k]["available"]]
    for k in missing:
        print(f"[peers] skipping {k} pairs: {avail[k]['reason']}", flush=True)
    if missing:
        print(f"[peers] to run them: `pip install -r {REQUIREMENTS}` in a separate venv (PyFlyt "
              f"needs numpy<2) with this project installed there (`pip install --no-deps -e .`); "
              f"see the comments in that file", flush=True)
    try:
        import torch

        # RotorPy's per-step tensors are small (N x 3): torch runs them on one thread anyway
        # below its grain size, and its OpenMP pool collapses (25-50x slower, measured) when
        # another process holds a core; one thread is the fair setting for the peer here.
        torch.set_num_threads(int(os.environ.get("QUAD_BENCH_TORCH_THREADS", "1")))
        result["torch_threads"] = torch.get_num_threads()
        print(f"[peers] torch intra-op threads: {result['torch_threads']} "
              f"(QUAD_BENCH_TORCH_THREADS to change)", flush=True)
    except Exception:  # noqa: BLE001
        pass
    for sec in sections:
        for key, kw in _pairs(sec, quick):
            if not avail[key]["available"]:
                result["skipped"].append({"name": kw["name"], "peer": kw["peer"],
                                          "reason": avail[key]["reason"]})
                continue
            ours = kw.pop("ours")()
            try:
                theirs = kw.pop("theirs")()
            except Exception:
                ours.close()
                raise
            result["pairs"].append(measure_pair(ours=ours, theirs=theirs, quick=quick, **kw))
    if result["pairs"]:
        print(format_pairs(result["pairs"]), flush=True)
    elif not missing:
        print("[peers] no peer workload for these sections", flush=True)
    return result


def format_pairs(pairs: list[dict]) -> str:
    lines = [f"{'pair':<36} {'peer':<34} {'ours':>12} {'peer':>12} {'ratio':>8}  {'unit':<16} others"]
    for p in pairs:
        fc = p.get("foreign_cores")
        lines.append(f"{p['name']:<36} {p['peer']:<34} {fmt(p['ours_median']):>12} "
                     f"{fmt(p['peer_median']):>12} {p['ratio_median']:>7.1f}x  {p['unit']:<16} "
                     f"{'' if fc is None else f'{fc:.2f}'}")
    return "\n".join(lines)

