"""Train learned and residual policies with stable-baselines3.

    python -m train --algo {ppo,sac} --env ID [--residual BASE] [--timesteps N] [--n-envs N]
                    [--seed S] [--config FILE] [--out DIR] [--resume] ...

Hyperparameters come from ``train/configs/<algo>.yml`` (rl-zoo3's format, one entry per env id
and mode; ``--config`` names another file, ``--hp key=value`` overrides one entry). The run folder
(``--out``, default ``runs/<algo>-<env>-<mode>-s<seed>``) gets the model, its VecNormalize
statistics, checkpoints every ``--checkpoint-freq`` steps and on SIGINT/SIGTERM, evaluations on
the paper tracks, TensorBoard logs (``tensorboard --logdir DIR/tb``) and ``run.json``.
``--resume`` continues the newest intact checkpoint of ``--out`` (model, normalization, step
count and, for SAC, the replay buffer) up to ``--timesteps`` in total; checkpoints carry a
SHA-256 manifest, and a damaged one is skipped with a message naming it. The run folder also
gets ``policy.safetensors`` + ``policy.json`` (the policy without pickles, for ``evaluate compare
--run`` and ``train.export``). One run writes a folder at a time (``train.lock``: a second run
exits at once naming the holder; the lock of a killed run is taken over). ``--timesteps`` is
rounded up to whole PPO rollouts (``n_envs x n_steps``), and the rounding is printed first.

Every bad argument stops before anything is written, with one line on stderr naming it (and
the valid choices) and exit status 2. Needs the ``train`` extra: ``pip install 'quad_env[train]'``.

Examples::

    python -m train --algo ppo --env quad_env/RandomTrack-v0 --timesteps 2000000
    python -m train --algo ppo --env quad_env/RandomTrack-v0 --residual adaptive --seed 1
    python -m train --out runs/ppo-randomtrack-scratch-s0 --resume

Sweeps (seeds x configurations as Ray Tune trials, the ``sweep`` extra)::

    python -m train sweep --config train/configs/sweeps/shipped.yml [--address ADDR] [--resume]
"""

from __future__ import annotations

import argparse
import shlex
import sys

from train.cli import OneLineParser, choice_message, fail, nonnegative_int, positive_float, positive_int

PROG = "python -m train"
ALGOS = ("ppo", "sac")

#: modules the train extra provides (import name -> distribution)
TRAIN_EXTRA = {"torch": "torch", "stable_baselines3": "stable-baselines3", "yaml": "pyyaml",
               "tqdm": "tqdm", "rich": "rich", "tensorboard": "tensorboard"}


def _require_train_extra() -> None:
    import importlib.util

    missing = []
    for mod, dist in TRAIN_EXTRA.items():
        try:
            found = importlib.util.find_spec(mod) is not None
        except (ImportError, ValueError):
            found = False
        if not found or sys.modules.get(mod, True) is None:
            missing.append(dist)
    if missing:
        print(f"{PROG}: error: needs the 'train' extra (missing: {', '.join(missing)}): "
              "pip install 'quad_env[train]'", file=sys.stderr, flush=True)
        raise SystemExit(2)


def _value(text: str):
    import yaml

    return yaml.safe_load(text)


def _scale(text: str) -> float | list[float]:
    try:
        parts = [float(x) for x in text.split(",")]
    except ValueError:
        raise argparse.ArgumentTypeError(f"expected a number or comma-separated numbers, got {text!r}") from None
    return parts[0] if len(parts) == 1 else parts


def _seed(text: str) -> int:
    v = nonnegative_int(text)
    if v >= 2**32:
        raise argparse.ArgumentTypeError(f"must be < 2**32 (numpy's seed range), got {text!r}")
    return v


def build_parser() -> argparse.ArgumentParser:
    p = OneLineParser(prog=PROG, description=__doc__.split("\n\n")[0],
                      formatter_class=argparse.RawDescriptionHelpFormatter,
                      epilog=__doc__.split("\n\n", 1)[1])
    p.add_argument("--algo", choices=ALGOS, default=None, help="algorithm (default ppo)")
    p.add_argument("--env", dest="env_id", default=None,
                   help="registered env id (default quad_env/RandomTrack-v0)")
    p.add_argument("--residual", metavar="BASE", default=None,
                   help="train a residual on this base controller (policies.make name, e.g. adaptive)")
    p.add_argument("--timesteps", type=positive_int, default=None,
                   help="total env steps, rounded up to whole rollouts (default: the config's n_timesteps)")
    p.add_argument("--n-envs", type=positive_int, default=None, help="vehicles in the vector env")
    p.add_argument("--seed", type=_seed, default=None, help="random seed (default 0)")
    p.add_argument("--config", dest="config_file", default=None, help="hyperparameter YAML file")
    p.add_argument("--entry", default=None,
                   help="YAML key to use (default: ENV:MODE, then ENV, then default:MODE), e.g. "
                        "quad_env/RandomTrack-v0:residual-command")
    p.add_argument("--numba-threads", type=nonnegative_int, default=None,
                   help="threads of the compiled env kernels (default 0: every core; each kernel "
                        "takes no more than the free cores)")
    p.add_argument("--out", default=None, help="run folder")
    p.add_argument("--resume", action="store_true", help="continue the newest intact checkpoint in --out")
    p.add_argument("--unsafe-allow-pickle", action="store_true",
                   help="UNSAFE: with --resume, also read the checkpoint's pickles (vecnormalize.pkl "
                        "of old checkpoints, SAC's replay_buffer.pkl); only for run folders you wrote")
    p.add_argument("--hp", action="append", default=[], metavar="KEY=VALUE",
                   help="override an algorithm hyperparameter (YAML value), repeatable")
    p.add_argument("--env-kwarg", action="append", default=[], metavar="KEY=VALUE",
                   help="override a training env keyword argument (YAML value), repeatable")
    p.add_argument("--residual-scale", type=_scale, default=None,
                   help="residual action scale: a number, or one per action component "
                        "(comma-separated, e.g. 0.3,1,1,0.3)")
    p.add_argument("--residual-gate", type=positive_float, nargs=2, default=None, metavar=("R_P", "R_V"),
                   help="fade the residual out near the reference: gate min(1, |p_err|/R_P + "
                        "|v_err|/R_V) (m, m/s)")
    p.add_argument("--include-estimates", action=argparse.BooleanOptionalAction, default=None,
                   help="append the base controller's mass/inertia estimates to the observation")
    p.add_argument("--checkpoint-freq", type=nonnegative_int, default=None,
                   help="checkpoint every K env steps (default: config, else 100000)")
    p.add_argument("--eval-freq", type=nonnegative_int, default=None,
                   help="evaluate every N env steps, 0 to disable (default: config, else 200000)")
    p.add_argument("--eval-tracks", default=None,
                   help="comma-separated tracks, e.g. validation,figure8-uncertain (\"validation\": "
                        "the training distribution on held-out seeds); best/ is chosen on the first")
    p.add_argument("--eval-episodes", type=positive_int, default=None,
                   help="episodes (seeds) per randomized evaluation track (default 4; 1 on the others)")
    p.add_argument("--max-wall-time", type=positive_float, default=None,
                   help="wall-clock budget in seconds, counted over resumes (checkpoint and stop when spent)")
    p.add_argument("--threads", type=nonnegative_int, default=None,
                   help="torch threads, fixed (default 0: chosen per phase, 1 in rollouts and the "
                        "process's cores in PPO's updates, kept by --resume; "
                        "train.callbacks.PhaseThreads)")
    p.add_argument("--update-threads", type=nonnegative_int, default=None,
                   help="torch threads of PPO's updates when --threads is 0 (default 0: the "
                        "process's cores, recorded in config.yml so that --resume keeps it)")
    p.add_argument("--device", default=None, help="torch device (default cpu)")
    p.add_argument("--no-progress", action="store_true", help="no progress bar")
    p.add_argument("--verbose", type=nonnegative_int, default=None)
    return p


def _kv(items: list[str], flag: str) -> dict:
    out = {}
    for item in items:
        if "=" not in item or not item.split("=", 1)[0].strip():
            fail(PROG, f"argument {flag}: expected KEY=VALUE, got {item!r}")
        k, v = item.split("=", 1)
        try:
            out[k.strip()] = _value(v)
        except Exception as e:  # noqa: BLE001 - yaml's errors
            fail(PROG, f"argument {flag}: cannot parse the value of {k.strip()!r} ({type(e).__name__})")
    return out


def _check_env_id(env_id: str) -> None:
    import gymnasium as gym

    from train.envs import register_envs

    register_envs(env_id)
    if env_id not in gym.registry:
        ns = env_id.split("/")[0] + "/" if "/" in env_id else ""
        ids = [k for k in gym.registry if ns and k.startswith(ns)] or list(gym.registry)
        fail(PROG, choice_message("--env", env_id, sorted(ids), "env id"))


def _check_tracks(specs: list, flag: str = "--eval-tracks") -> None:
    from train.tracks import CONDITIONS, TRACKS

    for spec in specs:
        if isinstance(spec, dict) or spec == "validation":
            continue
        name, _, cond = str(spec).partition("-")
        valid = ["validation"] + [t for t in TRACKS] + [f"{t}-{c}" for t in TRACKS for c in CONDITIONS if c != "nominal"
                                       and not (t == "flip" and c != "nominal")]
        if name not in TRACKS or (cond and cond not in CONDITIONS) or (name == "flip" and cond not in ("", "nominal")):
            fail(PROG, choice_message(flag, spec, valid, "track"))


def _check_hyperparams(algo: str, hp: dict, source: str) -> None:
    import inspect

    from train.run import algo_class

    params = {k for k in inspect.signature(algo_class(algo).__init__).parameters
              if not k.startswith("_")} - {"self", "env", "policy"}
    for k in hp:
        if k not in params:
            fail(PROG, choice_message(source, k, sorted(params), f"{algo.upper()} hyperparameter"))


def _checked_threads(cfg, update_threads_given: bool = False):
    """``cfg`` with its thread counts checked (they may come from a run folder's config.yml);
    ``--update-threads`` only where there is a per-phase split for it to set."""
    for name in ("threads", "numba_threads", "update_threads"):
        v = getattr(cfg, name)
        if isinstance(v, bool) or not isinstance(v, int) or v < 0:
            fail(PROG, f"{name} must be an integer >= 0 (0: chosen per phase), got {v!r}")
    if update_threads_given and cfg.update_threads > 0:
        from train.run import is_on_policy

        if cfg.threads != 0:
            fail(PROG, f"argument --update-threads: sets the updates' count of the per-phase "
                       f"split, which --threads {cfg.threads} replaces (use --threads 0)")
        if not is_on_policy(cfg.algo):
            fail(PROG, f"argument --update-threads: {cfg.algo} has no separate update phase "
                       "(it runs torch on one thread)")
    return cfg


def resolve(args: argparse.Namespace):
    """The run's ``TrainConfig``, every argument checked (``SystemExit(2)`` with one line
    naming the bad one) before anything is written."""
    import os

    from train.config import build_config
    from train.run import read_config

    overrides = {
        "timesteps": args.timesteps, "n_envs": args.n_envs, "seed": args.seed, "out": args.out,
        "residual_scale": args.residual_scale, "include_estimates": args.include_estimates,
        "residual_gate": list(args.residual_gate) if args.residual_gate else None,
        "checkpoint_freq": args.checkpoint_freq, "eval_freq": args.eval_freq,
        "eval_episodes": args.eval_episodes, "max_wall_time": args.max_wall_time,
        "threads": args.threads, "numba_threads": args.numba_threads,
        "update_threads": args.update_threads, "device": args.device,
        "verbose": args.verbose,
        "eval_tracks": [t.strip() for t in args.eval_tracks.split(",") if t.strip()]
        if args.eval_tracks else None,
        "progress_bar": False if args.no_progress else None,
    }
    if args.resume:
        if not args.out:
            fail(PROG, "argument --resume: needs --out DIR (the run folder)")
        if not os.path.isfile(os.path.join(args.out, "config.yml")):
            fail(PROG, f"argument --out: {args.out} is not a run folder (no config.yml) to --resume")
        cfg = read_config(args.out)
        for k in ("timesteps", "max_wall_time", "threads", "numba_threads", "update_threads",
                  "device", "verbose", "progress_bar", "checkpoint_freq", "eval_freq"):
            if overrides.get(k) is not None:
                setattr(cfg, k, overrides[k])
        return _checked_threads(cfg, args.update_threads is not None)
    algo = args.algo or "ppo"
    env_id = args.env_id or "quad_env/RandomTrack-v0"
    _check_env_id(env_id)
    if args.residual is not None:
        import policies

        if args.residual not in policies.names():
            fail(PROG, choice_message("--residual", args.residual, policies.names(), "base controller"))
    if args.config_file is not None and not os.path.isfile(args.config_file):
        fail(PROG, f"argument --config: no such file {args.config_file!r}")
    if overrides["eval_tracks"] is not None:
        _check_tracks(overrides["eval_tracks"])
    hp = _kv(args.hp, "--hp")
    env_kwargs = _kv(args.env_kwarg, "--env-kwarg")
    try:
        cfg = build_config(algo=algo, env_id=env_id, residual=args.residual, config_file=args.config_file,
                           overrides={**overrides, "hyperparams": hp or None}, entry=args.entry)
    except (KeyError, ValueError) as e:
        flag = "--entry" if args.entry is not None else "--config"
        fail(PROG, f"argument {flag}: {e.args[0] if e.args else e}")
    _check_hyperparams(algo, hp, "--hp")
    _check_hyperparams(algo, cfg.hyperparams, f"--config ({cfg.config_file or 'train/configs/' + algo + '.yml'})")
    _check_tracks(cfg.eval_tracks, "--eval-tracks (config eval_tracks)")
    from train.run import _algo_kwargs

    try:  # values the trainer converts (schedules, policy_kwargs, integer sizes)
        _algo_kwargs(cfg)
    except Exception as e:  # noqa: BLE001 - any conversion error is a bad value
        fail(PROG, f"argument --hp: bad hyperparameter value ({type(e).__name__}: {e})")
    if env_kwargs:
        cfg.env_kwargs = {**cfg.env_kwargs, **env_kwargs}
    from train.envs import make_single

    try:  # the env accepts its keyword arguments (and the residual options), or say which
        make_single(cfg.env_id, cfg.env_kwargs, **cfg.residual_kwargs()).close()
    except Exception as e:  # noqa: BLE001 - any construction error is a bad argument
        flag = "--env-kwarg" if env_kwargs else "--env"
        if cfg.residual is not None and not isinstance(e, TypeError):
            flag = "--residual-scale/--residual-gate/--include-estimates (or the entry's residual settings)"
        fail(PROG, f"argument {flag}: {cfg.env_id} with {cfg.env_kwargs}: {type(e).__name__}: {e}")
    return _checked_threads(cfg, args.update_threads is not None)


def main(argv: list[str] | None = None) -> int:
    argv_list = sys.argv[1:] if argv is None else list(argv)
    if argv_list[:1] == ["sweep"]:  # python -m train sweep ...: Ray Tune (the sweep extra), imported only here
        from train.sweep import main as sweep_main

        return sweep_main(argv_list[1:])
    args = build_parser().parse_args(argv)
    _require_train_extra()
    from train.lock import RunLock, RunLockedError
    from train.run import UnsafeResumeError, train

    command = PROG + " " + " ".join(shlex.quote(a) for a in (sys.argv[1:] if argv is None else argv))
    if args.out:
        try:  # fail at once when another run holds the folder (train() takes the lock itself)
            RunLock.check_free(args.out)
        except RunLockedError as e:
            print(f"{PROG}: error: {e}", file=sys.stderr, flush=True)
            return 1
    cfg = resolve(args)
    try:
        summary = train(cfg, resume=args.resume, command=command,
                        unsafe_allow_pickle=args.unsafe_allow_pickle)
    except RunLockedError as e:
        print(f"{PROG}: error: {e}", file=sys.stderr, flush=True)
        return 1
    except UnsafeResumeError as e:
        print(f"{PROG}: error: {e}", file=sys.stderr, flush=True)
        return 2
    except FileNotFoundError as e:
        if not args.resume:
            raise
        print(f"{PROG}: error: {e}", file=sys.stderr, flush=True)
        return 1
    return 0 if summary["status"] == "completed" else (
        143 if "SIGTERM" in summary["status"] else 130 if "SIGINT" in summary["status"] else 0)


if __name__ == "__main__":
    sys.exit(main())
