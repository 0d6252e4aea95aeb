"""``irl-bench leaderboard``'s LaTeX files and its choice of estimators, metric and
reproduction (issue 19, part 2), end to end on the fixture (see test_merge.py)."""

from __future__ import annotations

import re
from pathlib import Path

import pandas as pd
import pytest

from irl_bench.cli.parser import main as cli_main
from irl_bench.reports.generated import GENERATED
from irl_bench.reports.latex import HEADER
from irl_bench.reports.leaderboard import write_leaderboard
from irl_bench.reports.outputs import OUTPUTS

from .test_merge import BOOT, FIXTURE
from .test_output_dir import assert_one_line_refusal

pytestmark = pytest.mark.slow  # each board takes about a second

ORDER = ["random-theta", "meirl-det", "true-theta"]
"""The fixture's estimators in an order no default gives (the paper's: true, Det, random)."""


@pytest.fixture(scope="module")
def default_board(tmp_path_factory):
    return write_leaderboard(
        [FIXTURE], tmp_path_factory.mktemp("default"), plots=False, n_boot=BOOT
    )


@pytest.fixture(scope="module")
def ordered_board(tmp_path_factory):
    return write_leaderboard(
        [FIXTURE],
        tmp_path_factory.mktemp("ordered"),
        n_boot=BOOT,
        algos=ORDER,
        metric="normalized_return",
    )


def header_order(line: str) -> list[str]:
    """Estimator labels of a LaTeX header row ``Setting & Runs & A & B \\\\``."""
    return [cell.strip() for cell in line.rstrip("\\ ").split("&")[2:]]


def test_one_file_per_table_and_tables_tex_holds_them_all(default_board) -> None:
    out = default_board.out
    parts = sorted(p.name for p in out.glob("table-*.tex"))
    assert parts == [
        "table-digiovanni2020-all.tex",
        "table-digiovanni2020-boltzmann.tex",
        "table-digiovanni2020-myopic.tex",
        "table-digiovanni2020-reproduction.tex",
        "table-digiovanni2020-statistics.tex",
    ]
    pattern = next(o.pattern for o in OUTPUTS.values() if o.name.startswith("tables.tex"))
    order = ["all", "myopic", "boltzmann", "statistics", "reproduction"]
    bodies = []
    for part in order:
        text = (out / f"table-digiovanni2020-{part}.tex").read_text()
        assert re.fullmatch(pattern, f"table-digiovanni2020-{part}.tex")
        assert text.startswith(f"% {GENERATED}\n% requires \\usepackage{{booktabs}}\n")
        bodies.append(text.split("\n", len(HEADER))[len(HEADER)])
    tables = (out / "tables.tex").read_text()
    assert tables == "\n".join(HEADER) + "\n" + "\n".join(bodies)
    # the paper's labels as the display names; the column of irl_bench named for it
    assert (
        "Setting & Runs & True \\ensuremath{\\theta} & Det & Random \\ensuremath{\\theta}" in tables
    )
    assert "Estimator & irl\\_bench & Published" in tables and "Ours" not in tables
    assert "\\begin{table}" not in tables and "\\begin{table*}[tp]" in tables


def test_algos_order_every_table_and_figure(ordered_board) -> None:
    out = ordered_board.out
    labels = ["Random θ", "Det", "True θ"]
    tex_labels = [r"Random \ensuremath{\theta}", "Det", r"True \ensuremath{\theta}"]
    for name in ("all", "myopic", "boltzmann"):
        text = (out / f"table-digiovanni2020-{name}.tex").read_text()
        header = next(line for line in text.splitlines() if line.startswith("Setting & Runs"))
        assert header_order(header) == tex_labels
    summary = pd.read_csv(out / "summary.csv")
    for _, group in summary.groupby(["setting", "data_policy"], sort=False):
        assert list(group["algo"]) == ORDER
    statistics = pd.read_csv(out / "statistics.csv")
    for _, group in statistics.groupby(["metric", "setting", "data_policy"], sort=False):
        assert list(group["algo"]) == ORDER
    readme = (out / "README.md").read_text()
    fig2 = [line.split("|")[1].strip() for line in readme.splitlines() if line.startswith("| ")]
    assert [name for name in fig2 if name in labels][:3] == labels
    page = (out / "index.html").read_text()
    per_estimator = 0
    for body in re.findall(r"<tbody>(.*?)</tbody>", page, re.S):
        names = [n for n in re.findall(r'<tr[^>]*><td data-sort="([^"]+)"', body) if n in labels]
        if len(names) == 3:  # a table of the estimators, one row each
            assert names == labels
            per_estimator += 1
    assert per_estimator
    reproduction = pd.read_csv(out / "reproduction.csv")
    assert list(reproduction["algo"][:3]) == ORDER
    profiles = ordered_board.statistics.profiles["digiovanni2020"]  # the figure's legend
    assert list(dict.fromkeys(profiles["algo"])) == ORDER


def test_metric_chooses_what_the_tables_report(ordered_board, default_board) -> None:
    text = (ordered_board.out / "table-digiovanni2020-myopic.tex").read_text()
    assert "Mean normalised return over runs" in text
    # the fixture's normalised returns: random 0, Det 0.4 (bold: the best IRL estimator), true 1
    # beside each mean the paired interval of its difference to the best
    assert (
        r"defaults & 3 & $0.000$\,{\scriptsize$[-0.400, -0.400]$} & $\mathbf{0.400}$ & "
        r"$1.000$\,{\scriptsize$[+0.600, +0.600]$}"
    ) in text
    default = (default_board.out / "table-digiovanni2020-myopic.tex").read_text()
    assert "Mean total reward" in default
    assert (
        r"defaults & 3 & $1605$\,{\scriptsize$[+300, +300]$} & $\mathbf{1305}$ & "
        r"$1105$\,{\scriptsize$[-200, -200]$}"
    ) in default
    summary = pd.read_csv(ordered_board.out / "summary.csv")
    assert "se2_normalized_return" in summary.columns


def test_a_metric_better_when_lower_is_reported_as_such(tmp_path: Path) -> None:
    board = write_leaderboard(
        [FIXTURE], tmp_path / "regret", plots=False, n_boot=BOOT, metric="regret"
    )
    text = (board.out / "table-digiovanni2020-myopic.tex").read_text()
    assert "Mean regret (lower is better; bold: the lowest) over runs" in text
    stats_table = pd.read_csv(board.out / "statistics.csv")
    regret = stats_table[(stats_table["metric"] == "regret") & (stats_table["mark"] == "best")]
    assert set(regret["algo"]) == {"meirl-det"}  # the only IRL estimator of the fixture


def test_no_baselines_and_no_reproduction(tmp_path: Path, default_board) -> None:
    out = tmp_path / "board"
    first = write_leaderboard([FIXTURE], out, plots=False, n_boot=BOOT)
    assert (out / "table-digiovanni2020-reproduction.tex").exists()
    again = write_leaderboard(
        [FIXTURE], out, plots=False, n_boot=BOOT, baselines=False, reproduction=False
    )
    assert first.reproduction is not None and again.reproduction is None
    # the earlier call's reproduction files are gone, nothing names the baselines
    assert not (out / "table-digiovanni2020-reproduction.tex").exists()
    assert not (out / "reproduction.csv").exists()
    assert "Reproduction of the published results" not in (out / "README.md").read_text()
    assert set(pd.read_csv(out / "summary.csv")["algo"]) == {"meirl-det"}
    assert set(pd.read_csv(out / "statistics.csv")["algo"]) == {"meirl-det"}
    tables = (out / "tables.tex").read_text()
    assert "theta" not in tables and "irl\\_bench" not in tables


@pytest.mark.parametrize(
    ("options", "fragments"),
    [
        (["--algos", "meirl-det", "mce-irl"], ["'mce-irl'", "meirl-det, random-theta, true-theta"]),
        (["--metric", "total"], ["--metric", "'total'", "paper_total, normalized_return"]),
        (["--algos", "true-theta", "--no-baselines"], ["baseline 'true-theta'"]),
    ],
)
def test_bad_options_are_one_line(tmp_path: Path, capsys, options, fragments) -> None:
    out = tmp_path / "board"
    code = cli_main(["leaderboard", "--results", str(FIXTURE), "--out", str(out), *options])
    assert_one_line_refusal(code, capsys.readouterr().err, *fragments)
    assert not out.exists()


def test_the_options_are_in_the_help(capsys) -> None:
    with pytest.raises(SystemExit):
        cli_main(["leaderboard", "--help"])
    text = " ".join(capsys.readouterr().out.split())
    for option in (
        "--algos NAME [NAME ...]",
        "--no-baselines",
        "--metric NAME",
        "--no-reproduction",
    ):
        assert option in text
    assert "table-PROTOCOL-PART.tex" in text
