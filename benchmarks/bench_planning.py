"""Time the planning primitives on Grid16; one JSON line per measurement.

    python benchmarks/bench_planning.py [--repeats 50] [--batch 100]

Measured: one value iteration (dense and sparse transition), a batch of rewards
solved at once (total and amortised per reward), and one 50-step exact
finite-horizon evaluation. Times are medians over repeats, in milliseconds.
"""

from __future__ import annotations

import argparse
import json
import os
import platform
import statistics
import time
from collections.abc import Callable

import numpy as np

from irl_bench import make_mdp
from irl_bench.planning import finite_horizon_values, greedy_policy, value_iteration


def median_ms(fn: Callable[[], object], repeats: int) -> tuple[float, float]:
    """Median and minimum wall time of ``fn()`` in milliseconds, after one warm-up call."""
    fn()
    times = []
    for _ in range(repeats):
        start = time.perf_counter()
        fn()
        times.append((time.perf_counter() - start) * 1e3)
    return statistics.median(times), min(times)


def emit(name: str, median: float, minimum: float, repeats: int, **extra: object) -> None:
    print(
        json.dumps(
            {
                "benchmark": name,
                "median_ms": round(median, 4),
                "min_ms": round(minimum, 4),
                "repeats": repeats,
                **extra,
            }
        ),
        flush=True,
    )


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--repeats", type=int, default=50, help="timed calls per measurement")
    parser.add_argument("--batch", type=int, default=100, help="rewards solved at once")
    parser.add_argument("--layout", default="Grid16-seed140")
    args = parser.parse_args()

    mdp = make_mdp(args.layout)
    dense, sparse = mdp.transition, mdp.sparse_transition
    rng = np.random.default_rng(0)
    # Rewards as the evaluation sees them: psi @ theta_hat for random estimates.
    rewards = mdp.features @ rng.normal(size=(args.batch, mdp.features.shape[1])).T  # [S, B]
    rewards = np.ascontiguousarray(rewards.T)  # [B, S]
    context = {
        "layout": mdp.name,
        "gamma": mdp.gamma,
        "tol": 1e-10,
        "python": platform.python_version(),
        "numpy": np.__version__,
        "cpus": os.cpu_count(),
    }
    sweeps = _sweeps(sparse, mdp.reward, mdp.gamma)

    for label, transition, repeats in (
        ("sparse", sparse, args.repeats),
        ("dense", dense, max(args.repeats // 5, 5)),
    ):
        med, low = median_ms(
            lambda t=transition: value_iteration(t, mdp.reward, mdp.gamma), repeats
        )
        emit(f"value_iteration_{label}", med, low, repeats, sweeps=sweeps, **context)

    batch_repeats = max(args.repeats // 10, 3)
    med, low = median_ms(lambda: value_iteration(sparse, rewards, mdp.gamma), batch_repeats)
    emit(
        "value_iteration_sparse_batched",
        med,
        low,
        batch_repeats,
        batch=args.batch,
        per_reward_ms=round(med / args.batch, 4),
        **context,
    )

    policy = greedy_policy(value_iteration(sparse, mdp.reward, mdp.gamma)[0])
    for label, transition in (("sparse", sparse), ("dense", dense)):
        med, low = median_ms(
            lambda t=transition: finite_horizon_values(t, mdp.reward, policy, mdp.horizon),
            args.repeats,
        )
        emit(
            f"finite_horizon_values_{label}", med, low, args.repeats, horizon=mdp.horizon, **context
        )


def _sweeps(transition: object, reward: np.ndarray, gamma: float) -> int:
    """Number of Bellman sweeps value iteration needs at tol 1e-10 (for context)."""
    from irl_bench.planning import expected_next

    v, n = np.zeros_like(reward), 0
    while True:
        n += 1
        v_new = expected_next(transition, reward + gamma * v).max(axis=-1)  # type: ignore[arg-type]
        if np.max(np.abs(v_new - v)) < 1e-10:
            return n
        v = v_new


if __name__ == "__main__":
    main()
