"""``python -m evaluate paper``: the paper's Table 2 and Figures 2-5, regenerated from scratch.

Runs every scenario of ``../shared/equations.md`` section 10 with every controller it concerns,
through the closed-loop rollout ``evaluate.rollout.fly`` (the environment's compiled core: real
plant, mixer with saturation priority, rotor limits, the scenario's motor lag and IMU), and writes into ``--out`` (default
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
``quad_env``, ``policies`` and this package's plan and run modules; an interrupted run resumes
from there, and ``--no-cache`` ignores it.

The compiled kernels run with one numba thread here: the runs fly one to four vehicles, and the
per-step fork/join of the ``parallel=True`` kernels (the IMU's) cost up to ~8 ms per control
step on a loaded 2-core machine (about 100x the serial cost). Results do not depend on the
thread count (docs/DESIGN.md).

The package, in the order of the data:

* ``plan``: what is flown (``RunSpec``, ``plan``), the paper's numbers, cache keys, provenance;
* ``run``: one run (``execute``: the one call of the closed-loop simulator), its summary and
  time series, the cache (``fly_all``);
* ``learned``: the extra section's env-flown rows (``run_learned``);
* ``tables``: rows from the summaries, ``table2.csv`` / ``table2.md`` / console text;
* ``claims``: the paper's claims and the differences paragraph;
* ``figures``: Figs. 2-5;
* ``driver``: ``run_paper``, which runs all of it and writes the files; ``cli``: the command line.
"""

from evaluate.paper.claims import check_claims, differences
from evaluate.paper.cli import add_arguments, main, main_from_args
from evaluate.paper.driver import run_paper
from evaluate.paper.learned import learned_fingerprint, run_learned
from evaluate.paper.plan import (CONTROLLERS, FULL_DURATIONS, LEARNED_CASES, LEARNED_REFERENCE,
                                 METHOD, PAPER_ROWS, PAPER_TABLE2, QUICK_DURATIONS, T_START,
                                 UNCERTAINTIES, RunSpec, code_fingerprint, plan, run_key)
from evaluate.paper.run import execute
from evaluate.paper.tables import format_csv, format_learned, format_markdown

__all__ = [
    "CONTROLLERS", "METHOD", "PAPER_TABLE2", "PAPER_ROWS", "RunSpec", "plan", "run_paper",
    "check_claims", "add_arguments", "main_from_args", "main", "T_START", "UNCERTAINTIES",
    "FULL_DURATIONS", "QUICK_DURATIONS", "LEARNED_CASES", "LEARNED_REFERENCE", "execute",
    "code_fingerprint", "run_key", "run_learned", "learned_fingerprint", "differences",
    "format_csv", "format_markdown", "format_learned",
]
