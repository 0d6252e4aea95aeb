"""Time per estimate of the -opt variants against the paper-exact estimators (issue 14).

Grid16-seed140, N = 100, the defaults (``mu0 = 0``) and ``mu0 = -1`` (myopic data).  The
paper-exact estimators fit J = 20 trials in one vectorised ``fit_trials`` call (time per
estimate = wall time / J); the -opt variants fit one trial at a time (``fit_trials`` loops
over ``fit``).  Medians over ``--repeats`` calls, wall and CPU milliseconds (CPU time shows
what the wall time would be on an idle machine); the budget is 10x the paper-exact time.

    python benchmarks/bench_meirl_opt.py [--repeats 3] [--trials 20] [--numpy]

``--numpy`` evaluates the -opt objectives by their NumPy statements instead of the compiled
passes (``_MEIRLOpt.compiled = False``): what the compiled passes gain.
"""

from __future__ import annotations

import argparse
import json
import os
import statistics
import time

import numpy as np

from irl_bench.algorithms import meirl_opt
from irl_bench.algorithms.meirl import MEIRLEM, MEIRLDet, MEIRLUnif
from irl_bench.algorithms.meirl_opt import MEIRLDetOpt, MEIRLEMOpt, MEIRLUnifOpt
from irl_bench.envs import make_mdp
from irl_bench.experts.sampling import generate_demonstrations
from irl_bench.numerics import one_blas_thread

PAIRS = {
    "meirl-det": (MEIRLDet, MEIRLDetOpt),
    "meirl-unif": (MEIRLUnif, MEIRLUnifOpt),
    "meirl-em": (MEIRLEM, MEIRLEMOpt),
}


def time_fit(algo, mdp, demos, n_trials: int, seed: int) -> tuple[float, float]:
    rngs = [np.random.default_rng([seed, j]) for j in range(n_trials)]
    start, start_cpu = time.perf_counter(), time.process_time()
    algo.fit_trials(mdp, demos, rngs)
    wall, cpu = time.perf_counter() - start, time.process_time() - start_cpu
    return wall * 1e3 / n_trials, cpu * 1e3 / n_trials


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--repeats", type=int, default=3)
    parser.add_argument("--trials", type=int, default=20, help="J of the paper-exact calls")
    parser.add_argument("--opt-trials", type=int, default=5, help="fits per -opt call")
    parser.add_argument("--numpy", action="store_true", help="the NumPy objectives")
    args = parser.parse_args()
    meirl_opt._MEIRLOpt.compiled = not args.numpy
    mdp = make_mdp("Grid16-seed140")
    for mu0 in (0.0, -1.0):
        demos = generate_demonstrations(mdp, "myopic", 100, mu0=mu0, rng=np.random.default_rng(140))
        for name, (paper_cls, opt_cls) in PAIRS.items():
            paper, opt = paper_cls(), opt_cls()
            with one_blas_thread():
                time_fit(paper, mdp, demos, 2, seed=0)  # warm-up
                time_fit(opt, mdp, demos, 1, seed=0)
                p = [time_fit(paper, mdp, demos, args.trials, r + 1) for r in range(args.repeats)]
                o = [time_fit(opt, mdp, demos, args.opt_trials, r + 1) for r in range(args.repeats)]
            paper_ms = statistics.median(w for w, _ in p)
            opt_ms = statistics.median(w for w, _ in o)
            print(
                json.dumps(
                    {
                        "algo": name,
                        "mu0": mu0,
                        "paper_ms_per_estimate": round(paper_ms, 2),
                        "paper_cpu_ms": round(statistics.median(c for _, c in p), 2),
                        "opt_ms_per_estimate": round(opt_ms, 2),
                        "opt_cpu_ms": round(statistics.median(c for _, c in o), 2),
                        "ratio": round(opt_ms / paper_ms, 1),
                        "opt_objectives": "numpy" if args.numpy else "compiled",
                        "within_10x": opt_ms <= 10 * paper_ms,
                        "load_average_1min": round(os.getloadavg()[0], 2),
                    }
                ),
                flush=True,
            )


if __name__ == "__main__":
    main()
