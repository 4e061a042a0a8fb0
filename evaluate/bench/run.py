"""``run_bench``: the sections asked for, the peers, the targets, the JSON and the plot."""

from __future__ import annotations

import os
import sys
import time
from pathlib import Path

from evaluate.bench.measure import SECTIONS, load_average
from evaluate.bench.report import (evaluate_targets, format_rows, format_targets, machine_info,
                                   plot_scaling)


def run_bench(which: str = "all", quick: bool = False, json_path: str | None = None,
              peers: bool = False) -> dict:
    names = list(SECTIONS) if which == "all" else [which]
    for n in names:
        if n not in SECTIONS:
            raise KeyError(f"unknown benchmark section {n!r}; known: {', '.join(SECTIONS)}, all")
    t0 = time.perf_counter()
    rows: list[dict] = []
    loads = {}
    load_start = load_average()
    print(f"[bench] load average {load_start} on {os.cpu_count()} CPUs", flush=True)
    for n in names:
        print(f"[bench] {n} ...", flush=True)
        la = load_average()
        got = SECTIONS[n](quick)
        loads[n] = {"before": la, "after": load_average()}
        rows.extend(got)
        print(format_rows(got), flush=True)
        print(f"[bench] {n}: load average {la} -> {loads[n]['after']}", flush=True)
    result = {"quick": quick, "sections": names, "rows": rows,
              "load_start": load_start, "load": loads,
              "command": "python -m evaluate " + " ".join(sys.argv[1:]) if sys.argv[1:2] == ["bench"]
              else None}
    if peers:
        from evaluate.bench import peers as bench_peers

        result["peers"] = bench_peers.run_peers(names, quick)
    result["machine"] = machine_info()
    result["targets"] = evaluate_targets(rows, result.get("peers"))
    result["load_end"] = load_average()
    result["wall_time_s"] = time.perf_counter() - t0
    if result["targets"]:
        print("[bench] targets:\n" + format_targets(result["targets"]), flush=True)
    print(f"[bench] load average at the end {result['load_end']}; {result['wall_time_s']:.0f} s")
    if json_path:
        from quad_env.atomic import write_json

        write_json(json_path, result)
        print(f"[bench] wrote {json_path}")
        png = Path(json_path).with_suffix(".png")
        try:
            if plot_scaling(result, png) is not None:
                print(f"[bench] wrote {png}")
        except ImportError as exc:  # matplotlib missing
            print(f"[bench] no scaling plot: {exc}")
    return result
