"""What refreshing the whole board costs: seconds per algorithm and protocol, and in all.

For every committed protocol (``benchmarks/protocols/*.toml`` but ``smoke``) and every
built-in algorithm (the protocol's own list with ``--listed``), the cost of its fits on
all the protocol's cells at the protocol's trial count, from one of two sources:

- ``--source rows`` (default, costs nothing): the mean ``fit_seconds`` of the committed
  rows (``leaderboard/runs/<protocol>*.csv.gz``) times the fits a full refresh makes.
  Fits only: data generation and scoring are not in ``fit_seconds``; an algorithm
  without committed rows on a protocol is printed as ``-``.
- ``--source sample``: ``--cells`` cells of each protocol (spread over its cell list)
  run here, in full (the protocol's trials, data generation and scoring included), the
  CPU seconds of each estimator measured (``time.process_time``: what the wall time is on
  an idle core) and extrapolated to every cell; ``prepare`` is the data of a cell.

Then the total on one core, and the refresh on ``--cores`` (default 2) cores (cells
spread evenly: the total over the cores).  Load (``os.getloadavg``) is printed before
and after: rows' ``fit_seconds`` are wall times of their sweep, so a loaded machine
wrote larger ones.  ``--json`` prints one JSON line per (protocol, algorithm) instead.

    python benchmarks/bench_board.py [--source rows|sample] [--cells 1] [--protocol P ...]
        [--listed | --committed]

``--committed`` prices only the estimators the committed board holds on each protocol
(its own files under ``leaderboard/runs/``): what refreshing ``leaderboard/`` costs.

Target (issue 20): every committed protocol with every built-in at full trials in under
20 minutes on 2 idle cores.
"""

from __future__ import annotations

import argparse
import dataclasses
import json
import os
import time
from collections.abc import Sequence
from pathlib import Path
from typing import Any

import numpy as np

from irl_bench.algorithms.registry import BUILTINS
from irl_bench.experiment.cells import Cell, Protocol
from irl_bench.experiment.protocol import available_protocols, load_protocol, protocol_of_file
from irl_bench.experiment.runner import execute_run, prepare
from irl_bench.results import read_results

ROOT = Path(__file__).resolve().parents[1]
RUNS = ROOT / "leaderboard" / "runs"
TARGET_SECONDS = 20 * 60
BASELINES_AND_PREPARE = ("prepare", "true-theta", "random-theta")


def board_protocols(names: Sequence[str] | None) -> list[Protocol]:
    return [load_protocol(n) for n in (names or [p for p in available_protocols() if p != "smoke"])]


def algorithms_of(protocol: Protocol, listed: bool) -> list[str]:
    """The estimators a refresh fits on ``protocol``: its own list (``listed``) or every
    built-in, the baselines first."""
    baselines = ["true-theta", "random-theta"]
    others = protocol.algos if listed else [a for a in BUILTINS if a not in baselines]
    return list(dict.fromkeys([*baselines, *others]))


def from_rows(protocol: Protocol, algos: Sequence[str], runs: Path) -> dict[str, float | None]:
    """Mean ``fit_seconds`` per fit of each algorithm in the committed rows (None: none)."""
    files = sorted(runs.glob(f"{protocol.name}.csv.gz")) + sorted(
        runs.glob(f"{protocol.name}-*.csv.gz")
    )
    seconds: dict[str, list[float]] = {a: [] for a in algos}
    for path in files:
        frame = read_results(path)
        for algo, group in frame.groupby("algo"):
            if algo in seconds:
                seconds[str(algo)].extend(group["fit_seconds"].astype(float).tolist())
    return {a: (float(np.mean(v)) if v else None) for a, v in seconds.items()}


def committed_algorithms(protocol: Protocol, runs: Path) -> set[str]:
    """The estimators with committed rows on ``protocol``'s cells: its own files
    (``<protocol>.csv.gz``, ``<protocol>-<algos>.csv.gz``; not those of a protocol whose
    name only starts like it, such as digiovanni2020-interactive)."""
    found: set[str] = set()
    for path in sorted(runs.glob(f"{protocol.name}*.csv.gz")):
        if protocol_of_file(path) != protocol.name:
            continue
        frame = read_results(path)
        found |= set(frame["algo"].astype(str))
    return found


def sample_cells(protocol: Protocol, n: int) -> list[Cell]:
    cells = protocol.cells()
    picks = np.unique(np.linspace(0, len(cells) - 1, num=min(n, len(cells))).round().astype(int))
    return [cells[i] for i in picks]


def from_sample(protocol: Protocol, algos: Sequence[str], n_cells: int) -> dict[str, float]:
    """CPU seconds per cell of each estimator (and ``prepare``), measured on ``n_cells``
    cells of ``protocol`` with all of ``algos`` (the protocol's trials)."""
    fitted = [a for a in algos if a not in ("true-theta", "random-theta")]
    full = dataclasses.replace(protocol.with_algorithms(fitted), baselines=True)
    per_cell: dict[str, list[float]] = {}
    for cell in sample_cells(full, n_cells):
        start = time.process_time()
        prepared = prepare(cell.spec)
        per_cell.setdefault("prepare", []).append(time.process_time() - start)
        mark = [time.process_time()]

        def on_rows(rows: list[dict[str, Any]], mark: list[float] = mark) -> None:
            now = time.process_time()
            per_cell.setdefault(str(rows[0]["algo"]), []).append(now - mark[0])
            mark[0] = now

        execute_run(prepared, on_rows=on_rows)
    return {name: float(np.mean(values)) for name, values in per_cell.items()}


def main() -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--source", choices=["rows", "sample"], default="rows")
    parser.add_argument("--cells", type=int, default=1, help="cells per protocol (sample)")
    parser.add_argument("--protocol", action="append", help="only these protocols")
    parser.add_argument("--listed", action="store_true", help="only the protocol's algorithms")
    parser.add_argument(
        "--committed",
        action="store_true",
        help="only the estimators the committed board holds (what refreshing it costs)",
    )
    parser.add_argument("--runs", type=Path, default=RUNS, help="committed rows (rows source)")
    parser.add_argument("--cores", type=int, default=2)
    parser.add_argument("--json", action="store_true")
    args = parser.parse_args()

    load_before = os.getloadavg()
    lines: list[dict[str, Any]] = []
    for protocol in board_protocols(args.protocol):
        algos = algorithms_of(protocol, args.listed)
        if args.committed:
            held = committed_algorithms(protocol, args.runs)
            algos = [a for a in algos if a in held]
        n_cells = len(protocol.cells())
        if args.source == "rows":
            per_fit = from_rows(protocol, algos, args.runs)
            for algo in algos:
                seconds = per_fit[algo]
                fits = n_cells * protocol.trials
                lines.append({
                    "protocol": protocol.name, "algo": algo, "cells": n_cells,
                    "trials": protocol.trials, "in_protocol": algo in protocol.algos,
                    "seconds_per_fit": seconds,
                    "total_seconds": None if seconds is None else seconds * fits,
                })  # fmt: skip
        else:
            per_cell = from_sample(protocol, algos, args.cells)
            for algo in ["prepare", *algos]:
                seconds = per_cell.get(algo)
                lines.append({
                    "protocol": protocol.name, "algo": algo, "cells": n_cells,
                    "trials": protocol.trials, "in_protocol": algo in protocol.algos,
                    "seconds_per_fit": None if seconds is None else seconds / protocol.trials,
                    "total_seconds": None if seconds is None else seconds * n_cells,
                })  # fmt: skip
    load_after = os.getloadavg()
    known = [line["total_seconds"] for line in lines if line["total_seconds"] is not None]
    total = float(sum(known))
    summary = {
        "source": args.source,
        "total_seconds_one_core": round(total, 1),
        f"refresh_seconds_{args.cores}_cores": round(total / args.cores, 1),
        "target_seconds": TARGET_SECONDS,
        "load_average_1min": [round(load_before[0], 2), round(load_after[0], 2)],
        "cpu_count": os.cpu_count(),
    }
    if args.json:
        for line in lines:
            print(json.dumps(line))
        print(json.dumps(summary))
        return 0
    print(f"{'protocol':<16}{'algorithm':<16}{'cells':>6}{'J':>4}  {'s/fit':>9}  {'total s':>9}")
    for protocol in dict.fromkeys(line["protocol"] for line in lines):
        subtotal = 0.0
        for line in (x for x in lines if x["protocol"] == protocol):
            per, tot = line["seconds_per_fit"], line["total_seconds"]
            extra = not line["in_protocol"] and line["algo"] not in BASELINES_AND_PREPARE
            mark = " *" if extra else ""
            per_text = "-" if per is None else f"{per:.3f}"
            tot_text = "-" if tot is None else f"{tot:.0f}"
            print(
                f"{protocol:<16}{line['algo'] + mark:<16}{line['cells']:>6}{line['trials']:>4}  "
                f"{per_text:>9}  {tot_text:>9}"
            )
            subtotal += tot or 0.0
        print(f"{protocol:<16}{'(all)':<16}{'':>10}  {'':>9}  {subtotal:>9.0f}")
    print("* not in the protocol's list: what adding it to the board costs")
    print(json.dumps(summary))
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
