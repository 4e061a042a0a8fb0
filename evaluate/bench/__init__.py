"""Throughput benchmarks: ``python -m evaluate bench [plant|env|policy|loop|jit|memory|all]
[--quick] [--json FILE] [--peers]``.

Every rate is the median of at least 3 timed repeats after a warm-up call, reported with the
minimum and maximum. Throughput is in vehicle control steps per second: one step is one
control period (200 Hz by default) with all its physics substeps (5 at 1 kHz). Each row also
gives the simulated time per wall second (``sim_s_per_s``: vehicle-seconds of simulated flight
per second of wall time, the fair figure across control rates) and, for batches, the wall time
per simulated second of the whole batch (``wall_per_sim_s``), and ``foreign_cores``: the CPU
other processes used meanwhile (in cores; on this 2-core machine, numba's parallel kernels
slow down many times over when it is above 0).

Sections:

- ``plant``: ``Plant.step_wrench`` for N = 1, 64, 1024, 4096, 16384 (no env, no Python
  wrappers beyond the plant's own).
- ``env``: ``gym.make("quad_env/Helix-v0")`` with its default wrappers, one row per action
  type, random actions, resets included; ``gym.make_vec`` for N = 64 ... 16384 with IMU noise and
  randomization on and off (random actions, autoreset included), and at N = 4096 with
  near-hover actions (the rotors rarely saturate).
- ``policy``: each registered controller through ``predict`` (us per call at N = 1,
  vehicle-evaluations/s at N = 4096; the adaptive one at every N).
- ``loop``: the adaptive controller driving ``gym.make`` (N = 1) and ``gym.make_vec``
  (``predict`` + ``step``, ``episode_start`` handled as SB3 does).
- ``aero``: the plant (N = 1, 1024) and ``gym.make_vec`` (N = 1024, near-hover actions, no
  position or ground termination) with the Mambo's
  aerodynamics in the ``"storm"`` wind (Dryden turbulence, gusts, sinusoid) against the same
  without them, measured alternately (one repeat of each in turn) so that the machine's load
  hits both alike; the ``ratio`` row is the median of the per-repeat ratios (target >= 0.8).
- ``jit``: first-call times (import, first ``reset``/``step``/``predict``) in fresh
  subprocesses, on an empty JIT cache (cold; skipped with ``--quick``) and a filled one (warm).
- ``memory``: peak resident memory per vehicle of the vector env (and with the controller), in
  fresh subprocesses.
- ``load``: the vector env at N = 64 and 4096 beside a second process stepping its own vector
  env (N = 1024), which the benchmark starts and stops, against the same workload alone on one
  thread, measured alternately (target: >= 0.5x, see ``quad_env.threads``).

``--peers`` adds the same workloads on RotorPy and PyFlyt, measured alternately with ours
(``evaluate.bench.peers``). With ``--json FILE`` the results go to FILE (atomically) and a
log-log scaling plot to FILE with the suffix ``.png``.

The package: ``measure`` (timing, rows, the section registry), ``workloads`` (what is timed,
shared with ``peers``), ``sections`` (plant, env, aero, policy, loop), ``probes`` (jit, memory,
load: in fresh interpreters), ``report`` (targets, tables, plot), ``run`` (``run_bench``).
"""

# the sections register themselves in this order (the order of ``bench all``)
from evaluate.bench import sections as _sections  # noqa: E402,F401  plant, env, aero, policy, loop
from evaluate.bench import probes as _probes  # noqa: E402,F401  jit, memory, load
from evaluate.bench.measure import SECTIONS  # noqa: E402
from evaluate.bench.report import markdown  # noqa: E402
from evaluate.bench.run import run_bench  # noqa: E402

__all__ = ["SECTIONS", "run_bench", "markdown"]
