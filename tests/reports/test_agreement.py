"""Copies of one row in several results files: same measurement, re-measurement, and a
rerun of committed cells merged with the committed rows (docs/protocol.md section 8).

The synthetic cases (a re-measured row, a defining column that differs) are in
tests/reports/test_merge.py; here the relative differences themselves and real reruns.
"""

from __future__ import annotations

import io
import json
import os
import subprocess
import sys
from pathlib import Path

import numpy as np
import pandas as pd
import pytest

from irl_bench.evaluation import policy_metrics
from irl_bench.experiment.protocol import load_protocol
from irl_bench.experiment.sweep import run_cell
from irl_bench.numerics import (
    CROSS_MACHINE_RTOL,
    POLICY_METRIC_RTOL,
    lower_cpu_environment,
    relative_difference,
)
from irl_bench.reports.access import with_access
from irl_bench.reports.agreement import measured_columns, relative_differences, tolerance
from irl_bench.reports.outputs import csv_bytes
from irl_bench.reports.rows import merge_results
from irl_bench.reports.tables import summarize
from irl_bench.results import HEADER_LINE, format_rows

LEADERBOARD = Path(__file__).resolve().parents[2] / "leaderboard"
COMMITTED = LEADERBOARD / "runs" / "digiovanni2020.csv.gz"
#: A cell of the committed MEIRL file (3 estimators and the 2 baselines, 20 trials each).
CELL = "digiovanni2020/myopic/defaults/seed140"
#: Summary columns that are wall times, which no rerun repeats.
WALL_TIME = {"mean_fit_seconds"}

needs_committed = pytest.mark.skipif(not COMMITTED.is_file(), reason="no committed reproduction")


# --------------------------------------------------------------------------- differences


def test_relative_differences_are_what_the_tolerances_bound() -> None:
    kept = pd.Series([1700.0, 0.5, np.nan, np.nan, 0.0])
    other = pd.Series([1700.0 + 1.7e-9, 0.5 + 1e-12, np.nan, 1.0, 0.0])
    gaps = relative_differences(kept, other, "paper_total")
    # relative above 1, absolute below; NaN on both sides is one value; NaN on one, infinite
    np.testing.assert_allclose(gaps[:2], [1e-12, 1e-12], rtol=1e-3)
    assert gaps[2] == 0 and gaps[3] == np.inf and gaps[4] == 0
    vectors = relative_differences(
        pd.Series(["[2.0, -4.0]", "[0.1]", "", "[1.0]"]),
        pd.Series(["[2.0, -4.000000004]", "[0.1000002]", "[1.0]", "[1.0, 2.0]"]),
        "theta",
    )
    np.testing.assert_allclose(vectors[:2], [1e-9, 2e-7], rtol=1e-6)
    assert np.isnan(vectors[2])  # a reward stored as theta alone is not recorded: not compared
    assert vectors[3] == np.inf  # another shape
    assert relative_difference([1.0, 2.0], [1.0, 2.0]) == 0


def test_each_measured_column_has_its_documented_tolerance() -> None:
    assert set(measured_columns()) >= {"paper_total", "epic", "reward_corr", "theta", "reward"}
    for column in measured_columns():
        expected = POLICY_METRIC_RTOL if column in policy_metrics() else CROSS_MACHINE_RTOL
        assert tolerance(column) == expected, column
    assert tolerance("epic") == tolerance("theta") == CROSS_MACHINE_RTOL == 1e-9


# --------------------------------------------------------------------------- reruns


def write_rows(path: Path, rows: list[dict]) -> Path:
    path.write_text(HEADER_LINE + format_rows(rows), encoding="ascii")
    return path


def printed(frame: pd.DataFrame) -> pd.DataFrame:
    """A summary as summary.csv prints it (6 significant digits), wall times left out."""
    table = pd.read_csv(io.BytesIO(csv_bytes(frame)), dtype=str, keep_default_na=False)
    return table.drop(columns=sorted(WALL_TIME & set(table.columns)))


def committed_summary(algos: set[str]) -> pd.DataFrame:
    """The committed leaderboard/summary.csv, the digiovanni2020 groups of ``algos``."""
    table = pd.read_csv(LEADERBOARD / "summary.csv", dtype=str, keep_default_na=False)
    table = table[(table["protocol"] == "digiovanni2020") & table["algo"].isin(algos)]
    return table.drop(columns=sorted(WALL_TIME)).reset_index(drop=True)


def assert_merges_and_leaves_the_figures(fresh: Path) -> pd.DataFrame:
    """``fresh`` (a rerun of committed cells) merges with the committed rows, and with its
    copies taking precedence the committed summary figures come out the same."""
    merged = merge_results([COMMITTED, fresh])
    assert merged.dropped == 100 and len(merged.rows) == 18000
    agreement = merged.agreement
    assert set(agreement["algo"]) == {"meirl-det", "meirl-unif", "meirl-em"} | {
        "true-theta",
        "random-theta",
    }
    assert (agreement["shared"] == 20).all()
    mine = merge_results([fresh, COMMITTED])  # the rerun's copies are kept
    summary = printed(with_access(summarize(mine.rows), mine.rows))
    summary = summary[summary["protocol"] == "digiovanni2020"].reset_index(drop=True)
    pd.testing.assert_frame_equal(summary, committed_summary(set(mine.rows["algo"])))
    return agreement


@pytest.mark.slow
@needs_committed
def test_a_rerun_of_a_committed_cell_merges_and_leaves_the_committed_figures(
    tmp_path: Path,
) -> None:
    (cell,) = [c for c in load_protocol("digiovanni2020").cells() if c.id == CELL]
    outcome = run_cell(cell.id, cell.spec)
    assert outcome.error is None, outcome.details
    fresh = write_rows(tmp_path / "mine.csv", outcome.rows)
    agreement = assert_merges_and_leaves_the_figures(fresh)
    # This CPU or the committed rows' one: every copy within the tolerances.
    assert (agreement["differ"] == 0).all(), agreement[agreement["differ"] > 0]


@needs_committed
@pytest.mark.slow
def test_a_rerun_on_another_cpu_emulated_merges_and_leaves_the_committed_figures(
    tmp_path: Path,
) -> None:
    """The same cell rerun with numpy's widest SIMD kernels and OpenBLAS's widest kernel
    switched off (a CPU without them)."""
    env = lower_cpu_environment()
    if not env:
        pytest.skip("this CPU has no SIMD group above numpy's baseline to switch off")
    out = tmp_path / "rows.json"
    script = (
        "import json\n"
        "from irl_bench.experiment.protocol import load_protocol\n"
        "from irl_bench.experiment.sweep import run_cell\n"
        "from irl_bench.numerics import numerics_info\n"
        f"(cell,) = [c for c in load_protocol('digiovanni2020').cells() if c.id == {CELL!r}]\n"
        "outcome = run_cell(cell.id, cell.spec)\n"
        "assert outcome.error is None, outcome.details\n"
        "data = {'rows': outcome.rows, 'features': numerics_info()['cpu_features']}\n"
        f"json.dump(data, open({str(out)!r}, 'w'))\n"
    )
    subprocess.run(
        [sys.executable, "-c", script], env={**os.environ, **env}, check=True, timeout=600
    )
    data = json.loads(out.read_text())
    assert not set(env["NPY_DISABLE_CPU_FEATURES"].split()) & set(data["features"])
    fresh = write_rows(tmp_path / "mine.csv", data["rows"])
    agreement = assert_merges_and_leaves_the_figures(fresh)
    # The emulated CPU computed other bits (else this proves nothing), within the tolerances.
    theta = agreement[agreement["metric"] == "theta"].set_index("algo")
    assert theta.loc["meirl-det", "max_rel_diff"] > 0
    assert (agreement["differ"] == 0).all(), agreement[agreement["differ"] > 0]
