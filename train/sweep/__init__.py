"""``python -m train sweep``: grids and searches of training runs as Ray Tune trials.

    python -m train sweep --config SWEEP.yml [--out DIR] [--address ADDR] [--resume]

Each trial is one ordinary training run (``train.run.train``, the ``python -m train`` run folder
with its checkpoints), followed by an evaluation of its final model on the paper's tracks
(``evaluate.compare.evaluate_one``). The sweep file names the run every trial starts from and
what varies::

    name: lr-seeds
    base:                              # training keys (as python -m train; see below)
      algo: ppo
      env_id: quad_env/RandomTrack-v0
      timesteps: 2000000
    grid:                              # every combination (Tune grid_search)
      seed: [0, 1, 2]
      hp.learning_rate: [3.0e-4, 1.0e-4]
    search:                            # sampled, num_samples times per grid combination
      hp.ent_coef: {loguniform: [1.0e-4, 1.0e-2]}   # or uniform, randint: [lo, hi], choice: [...]
    num_samples: 1
    search_alg: random                 # or optuna (Tune's OptunaSearch; no grid then)
    scheduler: {asha: {grace_period: 200000, max_t: 2000000, reduction_factor: 2}}
    metric: train_hover_pos_mse        # what Optuna and ASHA minimize (mode: min)
    cpus_per_trial: 1
    evaluate: {tracks: [hover, helix, figure8], conditions: [nominal, uncertain, randomized],
               episodes: 10}

Training keys: the fields of ``train.config.TrainConfig`` (``algo``, ``env_id`` (or ``env``),
``residual``, ``config_file`` (or ``config``), ``timesteps``, ``n_envs``, ``seed``,
``residual_scale``, ``eval_tracks``, ...); ``hp.NAME`` (or ``hyperparams.NAME``) is an algorithm
hyperparameter, ``env_kwargs.A.B`` (and ``eval_env_kwargs.A.B``) a training env keyword, merged
into the hyperparameter file's entry. ``algo``, ``env_id`` and ``residual`` pick that entry
(``train/configs/<algo>.yml``, or ``config_file``), exactly as on the command line; ``entry``
names the key itself (``--entry``). A grid over ``variant`` pairs keys instead of crossing them:
each value is a mapping of training keys set together::

    grid:
      variant:
        - {entry: "quad_env/RandomTrack-v0:scratch-ctbr50"}
        - {entry: "quad_env/RandomTrack-v0:residual-command", residual: adaptive}
      seed: [0, 1, 2]                  # 2 variants x 3 seeds = 6 trials

Output folder (``--out``, default ``runs/sweeps/<name>``)::

    sweep.yml                  the sweep file (``--resume`` reads it back)
    hyperparams.yml            a copy of ``base.config_file``, if the sweep names one
    runs/<trial>/              each trial's run folder (python -m train's layout) plus
                               sweep_trial.json (its parameters) and sweep_result.json (its
                               evaluation, written atomically when the trial is done)
    tune/                      Ray Tune's experiment (state, per-trial result.json, progress.csv)
    trials.csv                 one row per trial: parameters, status, metrics
    summary.md, summary.csv    per configuration (the parameters other than the seed): mean +-
                               std over seeds of every evaluation metric
    summary.png                MSE per configuration and evaluation case, seeds as dots

Resuming: ``--resume`` (``--config`` may be left out) restores the Tune experiment, skips the
trials that are done and restarts the others, each continuing its run folder's latest
checkpoint (a trial whose run folder is complete is not trained again, even if Tune's own
record had not caught up when the driver died). Metrics reported to Tune while training:
``num_timesteps`` and ``train_<track>_{pos_mse,mean_reward,crash_rate}`` after each training-time
evaluation; at the end ``eval_<track>_<condition>_{mse,crash_rate,final_error}``.

Threads: every trial gets ``cpus_per_trial`` CPUs from Ray, and numba and torch use that many
threads inside it (PPO on more than one CPU: torch on one thread in rollouts, ``trial._fix_threads``). Where the trials run (a local Ray or a cluster) and what is shipped:
``evaluate.cluster`` and docs/SWEEPS.md.

The package: ``spec`` (the sweep file), ``trial`` (one trial), ``summary`` (the tables and the
plot), ``tune`` (Ray Tune and the command line).
"""

from train.sweep.spec import DEFAULT_EVALUATE, SweepSpec, canonical_key, load_spec
from train.sweep.summary import collect_trials, summarize_trials, write_summary
from train.sweep.trial import build_trial_config, config_label, run_trial, trial_key
from train.sweep.tune import main

__all__ = ["SweepSpec", "load_spec", "canonical_key", "trial_key", "build_trial_config", "run_trial",
           "collect_trials", "summarize_trials", "write_summary", "main", "DEFAULT_EVALUATE",
           "config_label"]
