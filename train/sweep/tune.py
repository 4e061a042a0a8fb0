"""The driver of ``python -m train sweep``: the Tune search space and configuration from the
sweep file, and the command line (``main``: run or resume the experiment, then the summary).
Ray is imported here only, inside the functions."""

from __future__ import annotations

import argparse
import os
import sys
from pathlib import Path
from typing import Any

from train.sweep.spec import SweepSpec, _nested, load_spec
from train.sweep.summary import write_summary
from train.sweep.trial import build_trial_config, run_trial


def _search_space(spec: SweepSpec) -> dict:
    from ray import tune

    space: dict[str, Any] = {k: tune.grid_search(list(v)) for k, v in spec.grid.items()}
    for k, dist in spec.search.items():
        kind, arg = next(iter(dist.items()))
        if kind == "choice":
            space[k] = tune.choice(list(arg))
        elif kind == "uniform":
            space[k] = tune.uniform(float(arg[0]), float(arg[1]))
        elif kind == "loguniform":
            space[k] = tune.loguniform(float(arg[0]), float(arg[1]))
        else:  # randint: both ends included
            space[k] = tune.randint(int(arg[0]), int(arg[1]) + 1)
    return space


def _tune_config(spec: SweepSpec, config_file: str | None = None):
    from ray import tune

    kw: dict[str, Any] = {"num_samples": int(spec.num_samples), "reuse_actors": True}
    if spec.max_concurrent:
        kw["max_concurrent_trials"] = int(spec.max_concurrent)
    if spec.metric:
        kw.update(metric=spec.metric, mode=spec.mode)
    if spec.search_alg == "optuna":
        try:
            from ray.tune.search.optuna import OptunaSearch
        except ImportError:
            raise SystemExit('search_alg optuna needs optuna: pip install -e ".[sweep]"') from None
        kw["search_alg"] = OptunaSearch(seed=int(spec.search_seed))
    else:
        from ray.tune.search.basic_variant import BasicVariantGenerator

        kw["search_alg"] = BasicVariantGenerator(random_state=int(spec.search_seed))
    if spec.scheduler:
        from ray.tune.schedulers import ASHAScheduler

        a = {k: int(float(v)) if k != "reduction_factor" else float(v)
             for k, v in (spec.scheduler["asha"] or {}).items()}
        a.setdefault("max_t", int(build_trial_config(spec.base, {}, "unused", config_file).timesteps))
        # ASHA's rungs in env steps; a trial that reaches max_t is not stopped there by ASHA
        # (stop_last_trials False): it ends by itself, after its final evaluation
        kw["scheduler"] = ASHAScheduler(time_attr="num_timesteps", stop_last_trials=False, **a)
    return tune.TuneConfig(**kw)


def build_parser() -> argparse.ArgumentParser:
    from train import sweep

    p = argparse.ArgumentParser(prog="python -m train sweep", description=sweep.__doc__.split("\n\n")[0],
                                formatter_class=argparse.RawDescriptionHelpFormatter,
                                epilog="See train/sweep/__init__.py and docs/SWEEPS.md for the sweep file.")
    p.add_argument("--config", default=None, help="sweep YAML file (with --resume: default the folder's sweep.yml)")
    p.add_argument("--out", default=None, help="sweep folder (default runs/sweeps/<name>)")
    p.add_argument("--address", default=None, metavar="ADDR",
                   help="join the Ray cluster at ADDR (HOST:6379 of `ray start --head`, or auto); "
                        "default: a local Ray started for this command")
    p.add_argument("--resume", action="store_true",
                   help="continue the sweep in --out: done trials are skipped, the others continue their checkpoints")
    p.add_argument("--num-cpus", type=int, default=None, help="CPUs of the local Ray (default: all)")
    p.add_argument("--ray-temp-dir", default=None, help="session folder of the local Ray (default /tmp/ray)")
    p.add_argument("--no-ship", action="store_true",
                   help="with --address: do not ship the project folder (every node has this checkout at the same path)")
    p.add_argument("--no-plot", action="store_true", help="skip summary.png")
    return p


def main(argv: list[str] | None = None) -> int:
    args = build_parser().parse_args(argv)
    import yaml

    from quad_env.atomic import write_text

    if args.config is None and not (args.resume and args.out):
        raise SystemExit("--config SWEEP.yml is needed (or --out DIR --resume to continue a sweep)")
    stored_path = Path(args.out) / "sweep.yml" if args.out else None
    if args.config is None:
        if not stored_path.exists():
            raise SystemExit(f"--resume: no sweep in {args.out} (no sweep.yml)")
        spec = load_spec(stored_path)
    else:
        spec = load_spec(args.config)
    out = Path(args.out or Path("runs") / "sweeps" / spec.name).resolve()
    stored_path = out / "sweep.yml"
    exp_dir = out / "tune"
    if stored_path.exists() and args.config is not None:
        stored = load_spec(stored_path).to_dict()
        if stored != spec.to_dict():
            diff = sorted(k for k in stored if stored[k] != spec.to_dict()[k])
            raise SystemExit(f"{out} holds another sweep ({', '.join(diff)} differ); use another --out")
    if not args.resume and ((out / "runs").exists() and any((out / "runs").iterdir())):
        raise SystemExit(f"{out} already holds this sweep's trials: pass --resume to continue it, "
                         f"or choose another --out")
    if args.resume and not stored_path.exists() and args.config is None:
        raise SystemExit(f"--resume: nothing to resume in {out}")

    config_text, config_path = None, None
    cf = _nested(spec.base).get("config_file")
    out.mkdir(parents=True, exist_ok=True)
    if cf is not None:  # relative to the working directory, else to the sweep file; kept in --out
        cfp = Path(cf)
        if not cfp.exists() and args.config is not None and (Path(args.config).parent / cf).exists():
            cfp = Path(args.config).parent / cf
        if args.resume and (out / "hyperparams.yml").exists():  # the file the sweep started with
            cfp = out / "hyperparams.yml"
        if not cfp.exists():
            raise SystemExit(f"base.config_file {cf!r} not found")
        config_text, config_path = cfp.read_text(encoding="utf-8"), str(out / "hyperparams.yml")
        write_text(out / "hyperparams.yml", config_text)
    write_text(stored_path, yaml.safe_dump(spec.to_dict(), sort_keys=False))

    from evaluate import cluster

    cluster.require_ray()
    # Metrics arrive in stages (training-time evaluations, then the final one): Tune must not
    # reject a result for lacking the metric that only a later stage reports.
    os.environ.setdefault("TUNE_DISABLE_STRICT_METRIC_CHECKING", "1")
    from ray import tune

    cpus = int(spec.cpus_per_trial)
    cluster.init_ray(args.address, num_cpus=args.num_cpus, temp_dir=args.ray_temp_dir,
                     ship=False if args.no_ship else None,
                     worker_env={"NUMBA_NUM_THREADS": str(cpus), "OMP_NUM_THREADS": str(cpus)})
    try:
        static = {"out": str(out), "base": spec.base, "config_text": config_text,
                  "evaluate": spec.evaluation(), "cpus_per_trial": cpus}
        trainable = tune.with_resources(tune.with_parameters(run_trial, sweep=static), {"cpu": cpus})
        tuner = None
        if args.resume and tune.Tuner.can_restore(str(exp_dir)):
            print(f"[sweep] resuming {exp_dir}", flush=True)
            try:
                tuner = tune.Tuner.restore(str(exp_dir), trainable, resume_unfinished=True,
                                           resume_errored=True)
            except Exception as e:  # noqa: BLE001 - e.g. a state file cut short by a kill
                print(f"[sweep] cannot restore Tune's state ({type(e).__name__}: {e})", flush=True)
        if tuner is None:
            if args.resume:
                print(f"[sweep] no usable Tune state in {exp_dir}: starting the trials again "
                      f"(each continues its run folder)", flush=True)
            tuner = tune.Tuner(trainable, param_space=_search_space(spec), tune_config=_tune_config(spec, config_path),
                               run_config=tune.RunConfig(
                                   name=exp_dir.name, storage_path=str(out),
                                   failure_config=tune.FailureConfig(max_failures=int(spec.max_failures)),
                                   verbose=1))
        grid = tuner.fit()
        errors = [r.error for r in grid if r.error is not None]
    finally:
        cluster.shutdown()
    res = write_summary(out, spec, plot=not args.no_plot)
    n_done = sum(t["status"] == "done" for t in res["trials"])
    print(f"[sweep] {n_done}/{len(res['trials'])} trials done; wrote {out}/summary.{{md,csv,json"
          f"{'' if args.no_plot else ',png'}}} and trials.csv", flush=True)
    for e in errors:
        print(f"[sweep] trial error: {e}", file=sys.stderr)
    return 1 if errors else 0

