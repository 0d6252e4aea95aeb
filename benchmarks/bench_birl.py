"""Seconds per ``birl`` estimate at the paper's defaults, before and after a change.

What ``run``/``sweep`` fit for digiovanni2020: Grid16 (layout 140 by default), the
paper's four experts, N = 100 demonstrations of T = 20 steps, ``BIRLConfig()`` (2,500
PolicyWalk steps), one chain per estimate, one BLAS thread.  The compiled chain
(``current``, section 10.5 of docs/protocol.md) is timed beside the NumPy walker it is
tested against (``numpy``); the first fit of each, which may compile or load Numba's
cache, is made before the timing and not counted.  With ``--reference REV``
the ``birl`` module of that git revision (e.g. ``HEAD~1``) is timed too, interleaved
with the current one on the same chains, and both estimates are compared (the chain
must be the same: theta bit for bit).  One JSON line per (implementation, data kind) with
the median wall and CPU seconds, and the load (``os.getloadavg``) before and after.

    python benchmarks/bench_birl.py [--repeats 3] [--reference HEAD~1] [--layout 140]

Target (issue 20): at most 0.3 s per estimate on an idle core.
"""

from __future__ import annotations

import argparse
import importlib.util
import json
import os
import statistics
import subprocess
import sys
import tempfile
import time
from pathlib import Path
from types import ModuleType

import numpy as np

from irl_bench.algorithms.birl import BIRL
from irl_bench.envs import make_mdp
from irl_bench.experts.sampling import generate_demonstrations
from irl_bench.numerics import one_blas_thread

TARGET_SECONDS = 0.3


class NumpyBIRL(BIRL):
    """``birl`` on the NumPy walker (the compiled chain's reference)."""

    compiled = False


def reference_module(rev: str) -> ModuleType:
    """``irl_bench/algorithms/birl.py`` as of git revision ``rev``, imported beside the current."""
    root = Path(__file__).resolve().parents[1]
    source = subprocess.run(
        ["git", "show", f"{rev}:irl_bench/algorithms/birl.py"],
        cwd=root, check=True, capture_output=True, text=True,
    ).stdout  # fmt: skip
    path = Path(tempfile.mkdtemp()) / "birl_reference.py"
    path.write_text(source, encoding="utf-8")
    spec = importlib.util.spec_from_file_location("birl_reference", path)
    assert spec is not None and spec.loader is not None
    module = importlib.util.module_from_spec(spec)
    sys.modules["birl_reference"] = module
    spec.loader.exec_module(module)
    return module


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--repeats", type=int, default=3)
    parser.add_argument("--reference", metavar="REV", help="also time birl.py of this git revision")
    parser.add_argument("--layout", type=int, default=140)
    parser.add_argument("--kind", choices=["myopic", "boltzmann"], action="append")
    args = parser.parse_args()

    mdp = make_mdp(f"Grid16-seed{args.layout}")
    fits = {"current": BIRL(), "numpy": NumpyBIRL()}
    if args.reference:
        fits[f"reference {args.reference}"] = reference_module(args.reference).BIRL()
    with one_blas_thread():
        for kind in args.kind or ["myopic", "boltzmann"]:
            demos = generate_demonstrations(mdp, kind, 100, rng=np.random.default_rng(args.layout))
            walls: dict[str, list[float]] = {name: [] for name in fits}
            cpus: dict[str, list[float]] = {name: [] for name in fits}
            thetas: dict[str, list[np.ndarray]] = {name: [] for name in fits}
            for algo in fits.values():  # compile, or load the compiled chain
                algo.fit(mdp, demos, rng=np.random.default_rng(0))
            load_before = os.getloadavg()[0]
            for r in range(args.repeats):
                for name, algo in fits.items():
                    start, start_cpu = time.perf_counter(), time.process_time()
                    estimate = algo.fit(mdp, demos, rng=np.random.default_rng(r + 1))
                    walls[name].append(time.perf_counter() - start)
                    cpus[name].append(time.process_time() - start_cpu)
                    thetas[name].append(np.asarray(estimate.theta))
            load_after = os.getloadavg()[0]
            for name in fits:
                pairs = zip(thetas[name], thetas["current"], strict=True)
                same = all(np.array_equal(a, b) for a, b in pairs)
                line = {
                    "implementation": name,
                    "data": kind,
                    "repeats": args.repeats,
                    "seconds_per_estimate_median": round(statistics.median(walls[name]), 3),
                    "cpu_seconds_per_estimate_median": round(statistics.median(cpus[name]), 3),
                    "target_seconds": TARGET_SECONDS,
                    "theta_equal_to_current": same,
                    "load_average_1min": [round(load_before, 2), round(load_after, 2)],
                    "cpu_count": os.cpu_count(),
                }
                print(json.dumps(line), flush=True)


if __name__ == "__main__":
    main()
