"""Merging results files, the paper statistics in the leaderboard, and bad input.

Fixture: ``tests/data/leaderboard_fixture.csv`` (see tests/reports/test_leaderboard.py for
its values): protocol digiovanni2020, 2 settings x 2 data kinds x 3 layouts x 2 trials x
(true-theta, meirl-det, random-theta).
"""

from __future__ import annotations

import csv
import io
import json
from pathlib import Path

import numpy as np
import pandas as pd
import pytest

from irl_bench.cli.parser import main as cli_main
from irl_bench.numerics import CROSS_MACHINE_RTOL, POLICY_METRIC_RTOL
from irl_bench.reports.agreement import AGREEMENT_COLUMNS
from irl_bench.reports.leaderboard import write_leaderboard
from irl_bench.reports.rows import LeaderboardError, load_rows, merge_results
from irl_bench.reports.tables import label, summarize

HERE = Path(__file__).resolve().parents[1]
FIXTURE = HERE / "data" / "leaderboard_fixture.csv"
V1_SAMPLE = HERE / "data" / "results_v1_sample.csv"
COMMITTED = HERE.parent / "leaderboard" / "runs" / "digiovanni2020.csv.gz"
BOOT = 200  # resamples: enough to exercise the code, fast


@pytest.fixture(scope="module")
def paper_board(tmp_path_factory):
    """The leaderboard of the fixture alone (shared by the tests that compare with it)."""
    return write_leaderboard([FIXTURE], tmp_path_factory.mktemp("paper"), plots=False, n_boot=BOOT)


def fixture_rows() -> tuple[list[str], list[list[str]]]:
    with FIXTURE.open(newline="") as handle:
        reader = csv.reader(handle)
        header = next(reader)
        return header, list(reader)


def write_csv(path: Path, header: list[str], rows: list[list[str]]) -> Path:
    buffer = io.StringIO()
    writer = csv.writer(buffer, lineterminator="\n")
    writer.writerow(header)
    writer.writerows(rows)
    path.write_text(buffer.getvalue(), encoding="ascii")
    return path


def snapshot(directory: Path) -> dict[str, bytes]:
    if not directory.exists():
        return {}
    return {p.name: p.read_bytes() for p in sorted(directory.iterdir()) if p.is_file()}


# --------------------------------------------------------------------------- merging


def test_identical_copies_that_differ_only_in_provenance_are_merged(tmp_path: Path) -> None:
    header, rows = fixture_rows()
    column = {name: i for i, name in enumerate(header)}
    copy = [list(r) for r in rows]
    for r in copy:
        r[column["fit_seconds"]] = "9.5"
        r[column["git_sha"]] = "0123456789abcdef"
        r[column["irl_bench_version"]] = "9.9.9"
        r[column["timestamp"]] = "2030-01-01T00:00:00.000000+00:00"
    other = write_csv(tmp_path / "copy.csv", header, copy)
    merged, dropped = load_rows([FIXTURE, other])
    assert dropped == 72 and len(merged) == 72
    assert set(merged["fit_seconds"]) == {0.25, 0.5}  # the first file's copy is kept


@pytest.mark.slow  # over a second: the default suite stays under 90 s
def test_a_v1_file_and_the_committed_v2_file_hold_the_same_rows() -> None:
    # 12 rows of the first wave's sweep (schema 1: full reward, no data_settings) beside
    # the committed upgrade (schema 2: reward stored as theta): identical duplicates.
    merged, dropped = load_rows([COMMITTED, V1_SAMPLE])
    assert dropped == 12 and len(merged) == 18000


def as_v2(path: Path, header: list[str], rows: list[list[str]], settings: list[str]) -> Path:
    """The fixture's rows in schema version 2 (``data_settings`` from ``settings``)."""
    at = header.index("mu0") + 1
    header2 = ["schema_version", *header[:at], "data_settings", *header[at:]]
    rows2 = [["2", *r[:at], d, *r[at:]] for r, d in zip(rows, settings, strict=True)]
    return write_csv(path, header2, rows2)


def settings_of(header: list[str], row: list[str], horizon: int = 50) -> str:
    """A valid ``data_settings`` cell for a fixture row (its policy, N and expert model)."""
    cell = dict(zip(header, row, strict=True))
    settings: dict[str, object] = {
        "policy": cell["data_policy"],
        "n_demos": int(cell["n_demos"]),
        "horizon": horizon,
    }
    settings.update({k: float(cell[k]) for k in ("sigma2", "omega", "mu0") if cell[k] != ""})
    return json.dumps(settings, separators=(",", ":"))


DEFINING = [
    ("seed", "999"),
    ("config", '{"lr":0.5}'),
    ("n_demos", "50"),
    ("data_settings", "horizon=20"),
]


@pytest.mark.parametrize("column, value", DEFINING)
def test_copies_that_differ_in_what_defines_the_row_are_refused_and_nothing_is_written(
    tmp_path: Path, capsys, column: str, value: str
) -> None:
    header, rows = fixture_rows()
    copy = [list(r) for r in rows]
    first = FIXTURE
    if column == "data_settings":
        same = [settings_of(header, r) for r in rows]
        changed = settings_of(header, rows[1], horizon=int(value.split("=")[1]))
        first = as_v2(tmp_path / "first.csv", header, rows, same)
        other = as_v2(tmp_path / "mine.csv", header, copy, [*same[:1], changed, *same[2:]])
    else:
        copy[1][header.index(column)] = value  # digiovanni2020/myopic/defaults/seed20, det, 0
        other = write_csv(tmp_path / "mine.csv", header, copy)
    with pytest.raises(LeaderboardError, match=f"column {column} differs"):
        load_rows([first, other])
    out = tmp_path / "board"
    code = cli_main(["leaderboard", "--results", str(first), str(other), "--out", str(out)])
    err = capsys.readouterr().err
    assert code == 2
    assert len(err.strip().splitlines()) == 1 and "Traceback" not in err
    assert "contradictory rows for run digiovanni2020/myopic/defaults/seed20, meirl-det" in err
    assert "it defines the row" in err
    assert str(first) in err and str(other) in err
    assert not out.exists()


def re_measured(tmp_path: Path) -> Path:
    """The fixture as another machine measured it: every EPIC off by 8e-16 relative (the
    rounding of another CPU, within CROSS_MACHINE_RTOL) and one row's ``paper_total`` and
    ``theta`` elsewhere (an optimiser that ended elsewhere, beyond the tolerances)."""
    header, rows = fixture_rows()
    column = {name: i for i, name in enumerate(header)}
    copy = [list(r) for r in rows]
    for r in copy:
        r[column["epic"]] = repr(float(r[column["epic"]]) * (1 + 8e-16) + 8e-16)
        r[column["fit_seconds"]] = "3.5"
    copy[1][column["paper_total"]] = "1201.0"  # digiovanni2020/myopic/defaults/seed20, det, 0
    copy[1][column["theta"]] = "[0.5,0,0,0,0,0,0,0,0]"
    return write_csv(tmp_path / "mine.csv", header, copy)


@pytest.mark.slow  # seconds of CPU: the default suite stays under 90 s
def test_a_re_measured_row_is_the_first_inputs_copy_and_is_reported(
    tmp_path: Path, capsys, paper_board
) -> None:
    other = re_measured(tmp_path)
    key = (
        "(run_id == 'digiovanni2020/myopic/defaults/seed20') & (algo == 'meirl-det') & (trial == 0)"
    )
    merged = merge_results([FIXTURE, other])
    assert merged.dropped == 72 and len(merged.rows) == 72
    assert merged.rows.query(key)["paper_total"].tolist() == [1200.0]
    assert set(merged.rows["fit_seconds"]) == {0.25, 0.5}  # the first file's copies
    reversed_, _ = load_rows([other, FIXTURE])
    assert reversed_.query(key)["paper_total"].tolist() == [1201.0]

    table = merged.agreement.set_index(["algo", "metric"])
    det = table.loc[("meirl-det", "paper_total")]
    assert (det["shared"], det["agree"], det["differ"]) == (24, 23, 1)
    assert det["max_rel_diff"] == det["median_rel_diff_differing"] == pytest.approx(1 / 1200)
    assert det["rtol"] == POLICY_METRIC_RTOL
    epic = table.xs("epic", level="metric")
    assert (epic["differ"] == 0).all() and (epic["agree"] == epic["shared"]).all()
    assert 0 < epic["max_rel_diff"].max() < CROSS_MACHINE_RTOL
    assert epic["rtol"].eq(CROSS_MACHINE_RTOL).all()
    assert table.loc[("true-theta", "paper_total"), "differ"] == 0
    # theta: zeros in the kept copy against 0.5 in one entry, beyond the tolerance.
    assert table.loc[("meirl-det", "theta"), "differ"] == 1

    out = tmp_path / "board"
    code = cli_main(
        ["leaderboard", "--results", str(FIXTURE), str(other), "--out", str(out), "--no-plots"]
    )
    assert code == 0, capsys.readouterr().err
    written = pd.read_csv(out / "agreement.csv")
    assert list(written.columns) == list(AGREEMENT_COLUMNS)
    row = written[(written["algo"] == "meirl-det") & (written["metric"] == "paper_total")]
    assert row[["shared", "agree", "differ"]].values.tolist() == [[24, 23, 1]]
    assert set(written["protocol"]) == {"digiovanni2020"}
    # The tables are the first input's: those of the fixture alone.
    board = write_leaderboard([FIXTURE, other], tmp_path / "b", plots=False, n_boot=BOOT)
    for name in ("summary.csv", "statistics.csv", "reproduction.csv", "tables.tex"):
        assert (board.out / name).read_bytes() == (paper_board.out / name).read_bytes(), name
    # Without shared rows there is nothing to report, and no agreement.csv.
    assert not (paper_board.out / "agreement.csv").exists()


def test_the_help_says_which_copy_is_kept(capsys) -> None:
    with pytest.raises(SystemExit):
        cli_main(["leaderboard", "--help"])
    text = " ".join(capsys.readouterr().out.split())
    assert "the copy of the first file given is kept" in text
    assert "agreement.csv" in text


# --------------------------------------------------------------------------- order, coverage


@pytest.mark.slow  # over a second: the default suite stays under 90 s
def test_every_table_is_invariant_to_the_order_of_the_rows(tmp_path: Path, paper_board) -> None:
    header, rows = fixture_rows()
    shuffled = [rows[i] for i in np.random.default_rng(7).permutation(len(rows))]
    other = write_csv(tmp_path / "shuffled.csv", header, shuffled)
    a = paper_board
    b = write_leaderboard([other], tmp_path / "b", plots=False, n_boot=BOOT)
    for name in ("summary.csv", "statistics.csv", "improvement.csv", "reproduction.csv"):
        assert (a.out / name).read_bytes() == (b.out / name).read_bytes(), name
    # ... and the intervals are not all degenerate (else order could not matter anyway).
    summary = pd.read_csv(a.out / "summary.csv")
    assert (summary["ci_high"] > summary["ci_low"]).all()


def plugin_rows(tmp_path: Path, cells: set[str], name: str = "my-plugin") -> Path:
    """Rows of a new estimator on some cells of the fixture: meirl-det's values + 50."""
    header, rows = fixture_rows()
    column = {n: i for i, n in enumerate(header)}
    mine = []
    for r in rows:
        if r[column["algo"]] == "meirl-det" and r[column["run_id"]] in cells:
            r = list(r)
            r[column["algo"]] = name
            r[column["paper_total"]] = str(float(r[column["paper_total"]]) + 50)
            mine.append(r)
    return write_csv(tmp_path / "mine.csv", header, mine)


@pytest.mark.slow  # over a second: the default suite stays under 90 s
def test_estimators_are_compared_only_on_the_runs_they_share(tmp_path: Path, paper_board) -> None:
    # The plugin ran on myopic/defaults, layouts 20 and 40 only.
    cells = {f"digiovanni2020/myopic/defaults/seed{s}" for s in (20, 40)}
    mine = plugin_rows(tmp_path, cells)
    rows, _ = load_rows([FIXTURE, mine])
    summary = summarize(rows, n_boot=BOOT)

    def hit(setting, data, algo):
        part = summary[
            (summary["setting"] == setting)
            & (summary["data_policy"] == data)
            & (summary["algo"] == algo)
        ]
        return part.iloc[0]

    # all: only the 2 shared runs, for every estimator; det's run means there are 1205, 1305.
    det = hit("all", "all", "meirl-det")
    assert (det["n_runs"], det["n_units"]) == (2, 2)
    assert det["mean_paper_total"] == pytest.approx(1255.0)
    assert hit("all", "all", "my-plugin")["mean_paper_total"] == pytest.approx(1305.0)
    # myopic/defaults: 2 runs for everyone; the other groups keep their 3 runs.
    assert hit("defaults", "myopic", "true-theta")["n_runs"] == 2
    assert hit("defaults", "boltzmann", "true-theta")["n_runs"] == 3

    written = write_leaderboard([FIXTURE, mine], tmp_path / "board", plots=False, n_boot=BOOT)
    table = written.statistics.table
    pooled = table[(table["setting"] == "all") & (table["metric"] == "paper_total")]
    assert set(pooled["n_runs"]) == {2}
    readme = (written.out / "README.md").read_text()
    assert "over the 2 runs all estimators share" in readme
    # The reproduction compares the published estimators on their own runs: unchanged.
    assert (written.out / "reproduction.csv").read_bytes() == (
        paper_board.out / "reproduction.csv"
    ).read_bytes()


@pytest.mark.slow  # over a second: the default suite stays under 90 s
def test_the_reference_estimator(tmp_path: Path, capsys, paper_board) -> None:
    written = write_leaderboard(
        [FIXTURE], tmp_path / "a", plots=False, n_boot=BOOT, reference="meirl-det"
    )
    table = written.statistics.table
    assert set(table["reference"]) == {"meirl-det"}
    pooled = table[(table["setting"] == "all") & (table["metric"] == "paper_total")]
    by_algo = pooled.set_index("algo")
    # true - det = 300 on every run, random - det = -200: exact paired differences.
    assert by_algo.loc["true-theta", "diff_vs_reference"] == pytest.approx(300.0)
    assert by_algo.loc["random-theta", "diff_vs_reference"] == pytest.approx(-200.0)
    assert np.isnan(by_algo.loc["meirl-det", "diff_vs_reference"])
    # Default: the best IRL estimator by mean (the oracle true-theta is a bound, not a
    # candidate), here the fixture's only one.
    assert set(paper_board.statistics.table["reference"]) == {"meirl-det"}

    out = tmp_path / "c"
    code = cli_main(
        ["leaderboard", "--results", str(FIXTURE), "--out", str(out), "--reference", "nope"]
    )
    err = capsys.readouterr().err
    assert code == 2 and len(err.strip().splitlines()) == 1
    assert "reference estimator 'nope' is not in the results" in err and "meirl-det" in err
    assert not out.exists()


# --------------------------------------------------------------------------- protocols


def other_protocol(tmp_path: Path, name: str = "smoke") -> Path:
    header, rows = fixture_rows()
    position = header.index("run_id")
    renamed = [
        [*r[:position], r[position].replace("digiovanni2020/", f"{name}/"), *r[position + 1 :]]
        for r in rows
    ]
    return write_csv(tmp_path / f"{name}.csv", header, renamed)


@pytest.mark.slow
def test_another_protocol_is_reported_on_its_own_without_a_reproduction(
    tmp_path: Path, paper_board
) -> None:
    smoke = other_protocol(tmp_path)
    alone = write_leaderboard([smoke], tmp_path / "smoke", plots=False, n_boot=BOOT)
    assert alone.reproduction is None
    assert not (alone.out / "reproduction.csv").exists()
    readme = (alone.out / "README.md").read_text()
    assert "Reproduction of the published results" not in readme
    assert "reproduction" not in (alone.out / "tables.tex").read_text()
    # Mixed with the paper's protocol: both reported per protocol, the reproduction is
    # the paper protocol's alone.
    both = write_leaderboard([FIXTURE, smoke], tmp_path / "both", plots=False, n_boot=BOOT)
    assert set(both.summary["protocol"]) == {"digiovanni2020", "smoke"}
    assert set(both.statistics.table["protocol"]) == {"digiovanni2020", "smoke"}
    assert (both.out / "reproduction.csv").read_bytes() == (
        paper_board.out / "reproduction.csv"
    ).read_bytes()
    readme = (both.out / "README.md").read_text()
    assert "## Protocol `smoke`" in readme and "## Protocol `digiovanni2020`" in readme


@pytest.mark.slow  # over a second: the default suite stays under 90 s
def test_the_default_output_is_not_the_committed_leaderboard(
    tmp_path: Path, monkeypatch: pytest.MonkeyPatch
) -> None:
    monkeypatch.chdir(tmp_path)
    (tmp_path / "leaderboard").mkdir()
    (tmp_path / "leaderboard" / "NOTES.md").write_text("committed notes\n")
    before = snapshot(tmp_path / "leaderboard")
    assert cli_main(["leaderboard", "--results", str(FIXTURE), "--no-plots"]) == 0
    assert (tmp_path / "results" / "leaderboard" / "README.md").is_file()
    assert snapshot(tmp_path / "leaderboard") == before
    assert "committed notes" not in (tmp_path / "results" / "leaderboard" / "README.md").read_text()


# --------------------------------------------------------------------------- plugins


@pytest.mark.slow
def test_a_plugin_display_name_labels_tables_and_figures(tmp_path: Path) -> None:
    from irl_bench.algorithms import IRLAlgorithm, register, unregister

    class Shown(IRLAlgorithm):
        """An estimator with a display name."""

        name = "shown-algo"
        display_name = "Shown"

        def fit(self, mdp, demos, *, rng):  # pragma: no cover - never fitted here
            raise NotImplementedError

    register(Shown)
    label.cache_clear()
    try:
        assert label("shown-algo") == "Shown"
        assert label("meirl-det") == "Det"
        assert label("not-installed-anywhere") == "not-installed-anywhere"
        cells = {f"digiovanni2020/myopic/defaults/seed{s}" for s in (20, 40, 60)}
        mine = plugin_rows(tmp_path, cells, name="shown-algo")
        written = write_leaderboard([FIXTURE, mine], tmp_path / "board", n_boot=BOOT)
        readme = (written.out / "README.md").read_text()
        assert "| Shown |" in readme and "| shown-algo |" not in readme
        assert "Shown" in (written.out / "tables.tex").read_text()
        assert "Shown" in (written.out / "index.html").read_text()
    finally:
        unregister("shown-algo")
        label.cache_clear()


def test_builtin_rows_record_no_plugin() -> None:
    from irl_bench.algorithms.registry import plugin_distribution

    assert plugin_distribution("meirl-det") is None
    assert plugin_distribution("no-such-algorithm") is None
