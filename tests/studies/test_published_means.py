"""The DiGiovanni (2020) study: the published means it ships, and the reproduction table
that sets ours beside them, checked by hand on the leaderboard fixture.

The fixture (``tests/data/leaderboard_fixture.csv``, described in
tests/reports/test_leaderboard.py) has the paper's protocol at the defaults and
``mu0=-1``, both data kinds, layouts 20, 40, 60: run means of meirl-det on myopic data at
the defaults are 1205, 1305, 1405.
"""

from __future__ import annotations

import math
from pathlib import Path

import pandas as pd
import pytest

from irl_bench.reports.leaderboard import write_leaderboard
from irl_bench.studies.digiovanni2020.report import published_summary

HERE = Path(__file__).resolve().parents[1]
FIXTURE = HERE / "data" / "leaderboard_fixture.csv"
PUBLISHED = HERE.parent / "irl_bench" / "data" / "published_means.csv"


def test_published_means_reproduce_protocol_section_4():
    published = published_summary()

    def means(setting, data):
        part = published[(published["setting"] == setting) & (published["data_policy"] == data)]
        by_algo = part.set_index("algo")["published_mean"]
        order = ["true-theta", "meirl-det", "meirl-unif", "meirl-em", "random-theta"]
        return [round(by_algo[a]) for a in order]

    # docs/protocol.md section 4, seed-balanced published means at the defaults.
    assert means("defaults", "myopic") == [1730, 1560, 1575, 1305, 1146]
    assert means("defaults", "boltzmann") == [1730, 1680, 1675, 1563, 1176]
    defaults = published[published["setting"] == "defaults"]
    assert set(defaults["n_published_runs"]) == {30} and set(defaults["n_seeds"]) == {10}
    assert len(published) == (18 + 1) * 5

    # The copied file holds all 220 published runs; their plain mean is the "all rows"
    # figure of docs/protocol.md section 4.
    wide = pd.read_csv(PUBLISHED)
    assert len(wide) == 220
    columns = ["true_total", "det_mean", "unif_mean", "em_mean", "random_mean"]
    assert [round(wide[c].mean()) for c in columns] == [1732, 1530, 1504, 1335, 1151]


@pytest.mark.slow  # over a second: the default suite stays under 90 s
def test_reproduction_against_published_by_hand(tmp_path):
    written = write_leaderboard([FIXTURE], tmp_path, plots=False)
    repro = written.reproduction
    # Only the 2 x 2 groups of the fixture, and no "all" row (the fixture does not
    # cover every published setting).
    assert len(repro) == 2 * 2 * 3 and "all" not in set(repro["setting"])
    row = repro[
        (repro["setting"] == "defaults")
        & (repro["data_policy"] == "myopic")
        & (repro["algo"] == "meirl-det")
    ].iloc[0]
    wide = pd.read_csv(PUBLISHED)
    at_defaults = wide[
        (wide["data_policy"] == "myopic")
        & (wide["n_demos"] == 100)
        & (wide["omega"] == 0.01)
        & (wide["sigma2"] == 0.1)
        & (wide["mu0"] == 0.0)
    ]
    per_seed = at_defaults.groupby("layout_seed")["det_mean"].mean()
    se_published = per_seed.std(ddof=1) / math.sqrt(10)
    se_ours = 100 / math.sqrt(3)
    assert row["mean_ours"] == pytest.approx(1305.0)
    assert row["mean_published"] == pytest.approx(at_defaults["det_mean"].mean())
    assert row["se_published"] == pytest.approx(se_published)
    assert row["se_ours"] == pytest.approx(se_ours)
    assert row["difference"] == pytest.approx(1305.0 - at_defaults["det_mean"].mean())
    tolerance = 2 * math.sqrt(se_ours**2 + se_published**2)
    assert row["tolerance"] == pytest.approx(tolerance)
    assert bool(row["within"]) == (abs(row["difference"]) <= tolerance)
    # Paired by layout seed: ours minus the published seed mean, for seeds 20, 40, 60.
    ours = pd.Series([1205.0, 1305.0, 1405.0], index=[20, 40, 60])
    d = ours - per_seed.loc[[20, 40, 60]]
    assert row["n_paired"] == 3
    assert row["paired_se2"] == pytest.approx(2 * d.std(ddof=1) / math.sqrt(3))
    assert bool(row["within_paired"]) == (abs(d.mean()) <= row["paired_se2"])
    assert not (tmp_path / "fig2a.png").exists()
