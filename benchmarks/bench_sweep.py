"""Wall time of a whole protocol sweep with the default executor.

    python benchmarks/bench_sweep.py [PROTOCOL] [--executor process] [--workers N]
        [--cells PATTERN] [--budget STEPS]

Runs the protocol (default digiovanni2020) into a fresh temporary results file and
prints one JSON line: wall seconds, cells, cells/s, rows, and the per-estimator fit
seconds summed over the sweep.  Target: digiovanni2020 within 300 s on 2 cores.
For a protocol of interactive algorithms (digiovanni2020-interactive) it also prices
each of them: seconds per fit, environment steps per fit and microseconds per step,
and the executor's overhead (wall x workers minus the fits' seconds, per cell), so
``--executor ray`` against ``--executor process`` on the same cells prices Ray.
``--budget`` replaces the protocol's step budget (a cheaper look at the same cells).
Other work on the machine distorts the figure; say so when reporting it.
"""

from __future__ import annotations

import argparse
import dataclasses
import json
import os
import sys
import tempfile
import time
from pathlib import Path

from irl_bench.experiment.executors import DEFAULT_EXECUTOR, EXECUTORS
from irl_bench.experiment.protocol import load_protocol
from irl_bench.experiment.sweep import run_sweep
from irl_bench.results import read_results


def _interactive_prices(rows) -> dict[str, dict[str, float]]:
    """Per interactive estimator (rows with environment steps): fits, seconds per fit,
    steps per fit and microseconds per step (a fit's seconds over its steps)."""
    if "env_steps" not in rows:
        return {}
    steps = rows["env_steps"].fillna(0)
    prices = {}
    for algo, group in rows[steps > 0].groupby("algo"):
        seconds, taken = group["fit_seconds"].sum(), group["env_steps"].sum()
        prices[str(algo)] = {
            "fits": int(len(group)),
            "seconds_per_fit": round(seconds / len(group), 2),
            "steps_per_fit": round(taken / len(group)),
            "microseconds_per_step": round(1e6 * seconds / taken, 1),
        }
    return prices


def main() -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("protocol", nargs="?", default="digiovanni2020")
    parser.add_argument("--executor", default=DEFAULT_EXECUTOR, choices=tuple(EXECUTORS))
    parser.add_argument("--workers", type=int, default=None)
    parser.add_argument("--keep", type=Path, default=None, help="write the results here")
    parser.add_argument("--cells", default=None, help="only cells matching this pattern")
    parser.add_argument("--budget", type=int, default=None, help="steps per interactive fit")
    args = parser.parse_args()

    protocol = load_protocol(args.protocol)
    if args.budget is not None:
        protocol = dataclasses.replace(protocol, budget=args.budget, budgets={})
    with tempfile.TemporaryDirectory() as tmp:
        results = args.keep or Path(tmp) / "runs.csv"
        start = time.perf_counter()
        report = run_sweep(
            protocol,
            results=results,
            executor=args.executor,
            workers=args.workers,
            pattern=args.cells,
            progress=False,
        )
        wall = time.perf_counter() - start
        rows = read_results(results)
        fit = rows.groupby("algo")["fit_seconds"].sum().round(2).to_dict()
        interactive = _interactive_prices(rows)
        size = results.stat().st_size
    record = {
        "benchmark": "sweep",
        "protocol": protocol.name,
        "executor": args.executor,
        "workers": report.workers,
        "cpu_count": os.cpu_count(),
        "cells": len(report.completed),
        "failed": len(report.failed),
        "rows": report.rows_written,
        "wall_seconds": round(wall, 2),
        "cells_per_second": round(len(report.completed) / wall, 3),
        "results_megabytes": round(size / 1e6, 1),
        "fit_seconds_by_algo": fit,
        "load_average_1min": round(os.getloadavg()[0], 2),
    }
    if interactive:
        cells = max(len(report.completed), 1)
        record["interactive"] = interactive
        record["overhead_seconds_per_cell"] = round(
            (wall * report.workers - sum(fit.values())) / cells, 2
        )
    print(json.dumps(record))
    return report.exit_code


if __name__ == "__main__":
    sys.exit(main())
