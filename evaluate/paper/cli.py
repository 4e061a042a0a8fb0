"""The command line of ``python -m evaluate paper`` (``evaluate.__main__`` adds these arguments
to its ``paper`` subcommand; ``main`` is the stand-alone parser)."""

from __future__ import annotations

import argparse
import sys
from pathlib import Path

from evaluate.paper.driver import run_paper


def add_arguments(p: argparse.ArgumentParser) -> None:
    p.add_argument("--out", default="results/paper", help="output folder (default results/paper)")
    p.add_argument("--seed", type=int, default=0, help="noise seed (default 0)")
    p.add_argument("--quick", action="store_true",
                   help="shortened scenarios (CI, < 60 s); checks the same claims")
    p.add_argument("--no-cache", action="store_true",
                   help="fly every run again (ignore and do not write DIR/.cache)")
    p.add_argument("--no-figures", action="store_true", help="skip the PNG figures")
    p.add_argument("--no-learned", action="store_true",
                   help="skip the extra rows of the shipped learned and residual policies")


def main_from_args(args: argparse.Namespace) -> int:
    try:
        res = run_paper(args.out, seed=args.seed, quick=args.quick,
                        figures=not args.no_figures, use_cache=not args.no_cache,
                        learned=not args.no_learned)
    except KeyboardInterrupt:
        print(f"\n[paper] interrupted: no output file is half-written; finished runs are cached "
              f"in {Path(args.out) / '.cache'}, run the same command again to resume",
              file=sys.stderr, flush=True)
        return 130
    if args.quick and not all(c["passed"] for c in res["claims"]):
        return 1  # --quick is the CI check of the claims
    return 0


def main(argv: list[str] | None = None) -> int:
    from evaluate import paper

    p = argparse.ArgumentParser(prog="python -m evaluate paper", description=paper.__doc__,
                                formatter_class=argparse.RawDescriptionHelpFormatter)
    add_arguments(p)
    return main_from_args(p.parse_args(argv))
