"""A metric that is better when lower (regret, EPIC): the best is the lowest mean, P(X > Y)
reads "X better than Y", and the leaderboard's tables mark the lowest."""

from __future__ import annotations

import numpy as np
import pandas as pd
import pytest

from irl_bench import evaluation, stats
from irl_bench.reports.tables import marks_of, paper_statistics, table_metrics

from .test_holm_family import ladder


def regret_rows(n_runs: int = 8) -> pd.DataFrame:
    """Two IRL estimators and the oracle: ``good`` has 0.2 less regret than ``bad`` on
    every run; ``true-theta`` has none."""
    values = {"bad": ladder(n_runs, 0.2), "good": ladder(n_runs, 0.0), "true-theta": [0.0] * n_runs}
    records = [
        {
            "protocol": "p",
            "run_id": f"p/a/s/seed{r:02d}",
            "data_policy": "a",
            "setting": "s",
            "layout_seed": r,
            "algo": algo,
            "trial": 0,
            "regret": scores[r],
            "normalized_return": 1.0 - scores[r],
            "paper_total": 100.0 * (1.0 - scores[r]),
        }
        for algo, scores in values.items()
        for r in range(n_runs)
    ]
    return pd.DataFrame.from_records(records)


def test_the_registry_knows_which_metrics_are_better_when_lower() -> None:
    assert not evaluation.higher_is_better("regret")
    assert not evaluation.higher_is_better("epic")
    assert evaluation.higher_is_better("normalized_return")
    assert evaluation.higher_is_better("paper_total")
    assert {"regret", "epic"} <= set(table_metrics())
    with pytest.raises(ValueError, match="higher_is_better"):
        evaluation.Metric("x", 9, True, True, "d", lambda b: b, higher_is_better="no")  # type: ignore[arg-type]


def test_compare_marks_the_lowest_and_reads_improvement_as_better() -> None:
    rows = regret_rows()
    candidates = ["bad", "good"]
    low = stats.compare(rows, "regret", candidates=candidates, higher_is_better=False, n_boot=200)
    assert low.reference == "good"
    marks = low.marks.set_index("algo")["mark"]
    assert marks["good"] == "best" and marks["bad"] == ""  # 8 runs, every one 0.2 apart
    pair = low.improvement.set_index(["algo_x", "algo_y"]).loc[("good", "bad"), "prob"]
    assert pair == pytest.approx(1.0)  # good has less regret on every run
    # read as higher-is-better, the same rows crown the other estimator
    high = stats.compare(rows, "regret", candidates=candidates, n_boot=200)
    assert high.reference == "bad"
    pair = high.improvement.set_index(["algo_x", "algo_y"]).loc[("good", "bad"), "prob"]
    assert pair == pytest.approx(0.0)
    # the aggregates are the metric as it is in both
    means = low.aggregates.set_index("algo")["mean"]
    np.testing.assert_allclose(means["bad"] - means["good"], 0.2)


def test_the_leaderboard_statistics_mark_the_lowest_regret() -> None:
    table = paper_statistics(
        regret_rows(), n_boot=200, metrics=("regret", "normalized_return")
    ).table
    assert marks_of(table, "p", "regret", "a", "s") == {"good": "best", "bad": "", "true-theta": ""}
    assert marks_of(table, "p", "normalized_return", "a", "s")["good"] == "best"
