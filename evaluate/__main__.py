"""Command line: ``python -m evaluate {paper,bench,compare,learning} ...``."""

from __future__ import annotations

import sys


def main(argv: list[str] | None = None) -> int:
    from train.cli import OneLineParser, choice_message, fail

    parser = OneLineParser(prog="python -m evaluate", description=__doc__)
    sub = parser.add_subparsers(dest="command", required=True)

    b = sub.add_parser("bench", help="throughput benchmarks")
    b.add_argument("which", nargs="?", default="all", help="a section (plant, env, policy, loop, jit, memory, ...) or all")
    b.add_argument("--quick", action="store_true", help="small sizes and short repeats (CI)")
    b.add_argument("--json", dest="json_path", default=None, help="write the results as JSON here")
    b.add_argument("--peers", action="store_true", help="also run peer simulators when installed")

    from evaluate import compare as _compare
    from evaluate import paper as _paper

    _paper.add_arguments(sub.add_parser("paper", help="the paper's Table 2 and Figures 2-5"))
    _compare.add_arguments(
        sub.add_parser("compare", help="controllers against learned and residual policies")
    )

    from evaluate import learning as _learning

    _learning.add_arguments(
        sub.add_parser("learning", help="learned policies against their base over training seeds (issue 14)")
    )

    args = parser.parse_args(argv)
    if args.command == "learning":
        return _learning.main(args)
    if args.command == "paper":
        return _paper.main_from_args(args)
    if args.command == "compare":
        return _compare.main(args)
    if args.command == "bench":
        from evaluate import bench

        if args.which != "all" and args.which not in bench.SECTIONS:
            fail("python -m evaluate bench",
                 choice_message("which", args.which, [*bench.SECTIONS, "all"], "benchmark section"))
        bench.run_bench(args.which, quick=args.quick, json_path=args.json_path, peers=args.peers)
        return 0
    return 1


if __name__ == "__main__":
    sys.exit(main())
