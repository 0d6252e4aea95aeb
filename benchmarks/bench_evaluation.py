"""Time the evaluation of 20 estimates (one run's trials of one estimator) on Grid16.

    python benchmarks/bench_evaluation.py [--repeats 10]

Prints one JSON line per measurement: the Evaluator's set-up (Q*, pi*, J(pi*),
J(pi_unif)), one batched evaluate() of 20 random linear rewards, and the same 20
evaluated one at a time.
"""

from __future__ import annotations

import argparse
import json
import time

import numpy as np

from irl_bench import make_mdp
from irl_bench.evaluation import Evaluator


def best_of(repeats: int, fn) -> float:  # type: ignore[no-untyped-def]
    times = []
    for _ in range(repeats):
        start = time.perf_counter()
        fn()
        times.append(time.perf_counter() - start)
    return min(times)


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--repeats", type=int, default=10)
    parser.add_argument("--env", default="Grid16-seed140")
    args = parser.parse_args()
    mdp = make_mdp(args.env)
    rng = np.random.default_rng(0)
    starts = rng.integers(mdp.n_states, size=10)
    rewards = rng.standard_normal((20, mdp.features.shape[1])) @ mdp.features.T
    evaluator = Evaluator(mdp, starts)
    setup = best_of(args.repeats, lambda: Evaluator(mdp, starts))
    batched = best_of(args.repeats, lambda: evaluator.evaluate(rewards))
    single = best_of(args.repeats, lambda: [evaluator.evaluate(r) for r in rewards])
    for name, seconds in (
        ("evaluator_setup", setup),
        ("evaluate_20_batched", batched),
        ("evaluate_20_one_at_a_time", single),
    ):
        print(
            json.dumps(
                {
                    "bench": name,
                    "env": mdp.name,
                    "seconds": round(seconds, 5),
                    "per_estimate_ms": round(1000 * seconds / 20, 3)
                    if name != "evaluator_setup"
                    else None,
                }
            )
        )
    # A sweep scores about 180 runs x 5 estimators x 20 trials = 18,000 estimates.
    print(
        json.dumps(
            {
                "bench": "sweep_evaluation_estimate",
                "estimates": 18_000,
                "seconds_one_core": round(900 * batched + 180 * setup, 2),
            }
        )
    )


if __name__ == "__main__":
    main()
