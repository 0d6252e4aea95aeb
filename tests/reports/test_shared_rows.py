"""The leaderboard reports a protocol that shares another's cells with that protocol's
estimators on them (irl_bench.reports.shared), and says in its tables what each
estimator received (access, budget)."""

from __future__ import annotations

import json

import pandas as pd

from irl_bench.experiment.cells import cell_seed
from irl_bench.reports.access import access_cells, with_access
from irl_bench.reports.shared import sharing_protocols, with_shared_rows

MINE = "digiovanni2020-interactive"
THEIRS = "digiovanni2020"


def _row(protocol: str, seed_of: str, run: str, algo: str, value: float, **extra) -> dict:
    return {
        "protocol": protocol,
        "run_id": f"{protocol}/{run}",
        "seed": cell_seed(f"{seed_of}/{run}"),
        "algo": algo,
        "trial": 0,
        "paper_total": value,
        "config": json.dumps(extra.get("config", {})),
        "env_steps": extra.get("env_steps", 0),
    }


def _rows() -> pd.DataFrame:
    shared, other = "myopic/defaults/seed140", "myopic/defaults/seed180"
    return pd.DataFrame(
        [
            _row(MINE, THEIRS, shared, "airl", 1.0, config={"budget": 100}, env_steps=96),
            _row(MINE, THEIRS, shared, "true-theta", 9.0),
            _row(THEIRS, THEIRS, shared, "true-theta", 9.0),
            _row(THEIRS, THEIRS, shared, "meirl-em", 5.0),
            _row(THEIRS, THEIRS, shared, "ml-irl", 7.0),
            _row(THEIRS, THEIRS, "myopic/N=20/seed140", "meirl-em", 3.0),  # not a shared cell
            # A cell of the sharing protocol whose seed is not the other's: never paired.
            _row(MINE, MINE, other, "airl", 2.0, config={"budget": 100}, env_steps=96),
            _row(THEIRS, THEIRS, other, "meirl-em", 4.0),
        ]
    )


def test_the_other_protocols_estimators_join_the_shared_cells() -> None:
    assert sharing_protocols([MINE, THEIRS, "adhoc"]) == {MINE: THEIRS}
    rows = _rows()
    merged = with_shared_rows(rows)
    added = merged.iloc[len(rows) :]
    assert len(added) == 2
    assert set(added["protocol"]) == {MINE}
    assert set(added["run_id"]) == {f"{MINE}/myopic/defaults/seed140"}
    assert dict(zip(added["algo"], added["paper_total"], strict=True)) == {
        "meirl-em": 5.0,
        "ml-irl": 7.0,
    }
    # the original rows are untouched, and the other protocol gains nothing
    pd.testing.assert_frame_equal(merged.iloc[: len(rows)], rows)
    assert set(merged[merged["protocol"] == THEIRS]["algo"]) == {"true-theta", "meirl-em", "ml-irl"}


def test_rows_without_a_sharing_protocol_are_returned_as_they_are() -> None:
    rows = _rows()
    rows = rows[rows["protocol"] == THEIRS]
    assert with_shared_rows(rows) is rows


def test_the_tables_say_which_estimators_learned_from_interaction() -> None:
    rows = with_shared_rows(_rows())
    summary = pd.DataFrame(
        [{"protocol": MINE, "algo": a} for a in ("airl", "meirl-em", "true-theta")]
        + [{"protocol": THEIRS, "algo": "meirl-em"}]
    )
    summary = with_access(summary, rows)
    mine = summary[summary["protocol"] == MINE].set_index("algo")
    assert mine.loc["airl", "access"] == "interaction" and mine.loc["airl", "budget"] == 100
    assert mine.loc["meirl-em", "access"] == "model" and mine.loc["meirl-em", "budget"] == 0
    assert access_cells(summary, MINE, ["meirl-em", "airl"]) == ["model", "100 steps"]
    assert access_cells(summary, THEIRS, ["meirl-em"]) is None
