"""The OUTPUTS registry: an output registered inside a test is rendered, written, listed
in ``--help``, and removed again once it is no longer produced; the registry and the
files written agree."""

from __future__ import annotations

from pathlib import Path

import pytest

from irl_bench import evaluation
from irl_bench.cli.parser import main as cli_main
from irl_bench.reports import outputs
from irl_bench.reports.leaderboard import write_leaderboard
from irl_bench.reports.outputs import Output, is_generated, register_output, unregister_output
from irl_bench.reports.tables import summary_columns

FIXTURE = Path(__file__).resolve().parents[1] / "data" / "leaderboard_fixture.csv"


def _count(report: outputs.Report) -> dict[str, bytes]:
    # Sees what was rendered before it: every file but README.md.
    return {"rows.txt": f"{len(report.rows)} rows; {sorted(report.files)}\n".encode()}


@pytest.fixture
def extra():
    output = register_output(Output("rows.txt", r"rows\.txt", _count, "the number of rows"))
    try:
        yield output
    finally:
        if "rows.txt" in outputs.OUTPUTS:
            unregister_output("rows.txt")


@pytest.mark.slow
def test_a_registered_output_is_written_and_removed_when_stale(tmp_path: Path, extra) -> None:
    assert is_generated("rows.txt")
    written = write_leaderboard([FIXTURE], tmp_path, plots=False, n_boot=50)
    names = [p.name for p in written.files]
    assert names[-1] == "README.md" and names[-2] == "rows.txt"
    text = (tmp_path / "rows.txt").read_text()
    assert text.startswith("72 rows; ") and "summary.csv" in text and "README.md" not in text
    unregister_output("rows.txt")
    assert not is_generated("rows.txt")
    # No longer generated: a later call leaves a file of that name alone ...
    write_leaderboard([FIXTURE], tmp_path, plots=False, n_boot=50)
    assert (tmp_path / "rows.txt").is_file()
    # ... and a registered output that writes nothing removes its stale copy.
    register_output(Output("rows.txt", r"rows\.txt", lambda report: {}, "nothing", optional=True))
    again = write_leaderboard([FIXTURE], tmp_path, plots=False, n_boot=50)
    assert not (tmp_path / "rows.txt").exists()
    assert "rows.txt" not in [p.name for p in again.files]


@pytest.mark.slow  # over a second: the default suite stays under 90 s
def test_an_output_may_write_only_names_its_pattern_owns(tmp_path: Path) -> None:
    register_output(Output("bad", r"bad\.txt", lambda report: {"other.txt": b"x"}, "wrong"))
    try:
        with pytest.raises(ValueError, match="does not match"):
            write_leaderboard([FIXTURE], tmp_path / "board", plots=False, n_boot=50)
        assert not (tmp_path / "board").exists()
    finally:
        unregister_output("bad")
    with pytest.raises(ValueError, match="already registered"):
        register_output(Output("README.md", r"README\.md", lambda report: {}, "twice"))


def test_the_help_lists_every_output(extra, capsys) -> None:
    with pytest.raises(SystemExit):
        cli_main(["leaderboard", "--help"])
    shown = " ".join(capsys.readouterr().out.split())
    for output in outputs.OUTPUTS.values():
        assert output.name in shown, output.name
    assert "rows.txt (the number of rows)" in shown


@pytest.mark.slow  # over a second: the default suite stays under 90 s
def test_every_file_written_is_owned_by_a_registered_output(tmp_path: Path) -> None:
    written = write_leaderboard([FIXTURE], tmp_path, plots=False, n_boot=50)
    assert all(is_generated(p.name) for p in written.files)
    assert not is_generated("NOTES.md")


def test_every_metric_but_paper_total_is_summarised() -> None:
    columns = summary_columns()
    assert set(columns) == (set(evaluation.METRICS) - {"paper_total"}) | {"fit_seconds"}
    # the headline metric first, then the others in schema order, fit_seconds last
    assert columns[0] == "normalized_return"
    rest = [m for m in evaluation.METRICS if m in columns and m != "normalized_return"]
    assert list(columns[1:-1]) == rest
    assert columns[-1] == "fit_seconds"
