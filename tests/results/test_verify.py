"""``irl-bench results verify``: every stored metric against its recomputation from the
row's reward and start states.  The committed board verifies (a sample of whole scoring
batches here, all of ``leaderboard/runs/`` in the slow test); an edited metric is caught
and named; the report does not depend on the number of workers."""

from __future__ import annotations

import csv
import gzip
import io
from pathlib import Path

import pytest

from irl_bench.cli.parser import main as cli_main
from irl_bench.numerics import POLICY_METRIC_RTOL
from irl_bench.results import verify_results
from irl_bench.results.verify import tolerance

ROOT = Path(__file__).resolve().parents[2]
RUNS = ROOT / "leaderboard" / "runs"
V1_SAMPLE = ROOT / "tests" / "data" / "results_v1_sample.csv"


def batches_of(path: Path, n_batches: int) -> tuple[list[str], list[list[str]]]:
    """The header and the rows of the first ``n_batches`` (run, estimator) batches of a
    committed file, each whole: the runner scores one estimator's trials together."""
    text = gzip.decompress(path.read_bytes()).decode("ascii")
    header, *rows = list(csv.reader(io.StringIO(text)))
    run, algo = header.index("run_id"), header.index("algo")
    keys = list(dict.fromkeys((r[run], r[algo]) for r in rows))[:n_batches]
    wanted = set(keys)
    return header, [r for r in rows if (r[run], r[algo]) in wanted]


def write(path: Path, header: list[str], rows: list[list[str]]) -> Path:
    buffer = io.StringIO()
    csv.writer(buffer, lineterminator="\n").writerows([header, *rows])
    path.write_text(buffer.getvalue(), encoding="ascii")
    return path


@pytest.fixture(scope="module")
def sample(tmp_path_factory: pytest.TempPathFactory) -> list[Path]:
    """Two batches of every committed results file (linear and deep rewards, every
    family), each in its own file."""
    folder = tmp_path_factory.mktemp("sample")
    return [
        write(folder / path.name.replace(".gz", ""), *batches_of(path, 2))
        for path in sorted(RUNS.glob("*.csv.gz"))
    ]


@pytest.mark.slow  # over a second: the default suite stays under 90 s
def test_a_sample_of_the_committed_board_verifies(sample: list[Path]) -> None:
    report = verify_results(sample, workers=1)
    assert report.ok, "\n".join(map(str, report.disagreements))
    # every committed file: digiovanni2020's 6, its interactive track's, Garnet's, ObjectWorld's
    assert report.files == len(sample) == 9
    assert report.compared == 7 * report.rows > 0


def test_the_first_wave_sample_verifies() -> None:
    report = verify_results([V1_SAMPLE], workers=1)
    assert report.ok and report.rows == 12


def edited(tmp_path: Path, source: Path, lines: dict[int, float]) -> Path:
    """A copy of ``source`` with ``paper_total`` of the given file lines moved by ``+d``."""
    with source.open(newline="") as handle:
        header, *rows = list(csv.reader(handle))
    column = header.index("paper_total")
    for line, delta in lines.items():
        rows[line - 2][column] = repr(float(rows[line - 2][column]) + delta)
    return write(tmp_path / f"edited-{source.name}", header, rows)


def test_an_edited_row_is_caught_and_named(
    tmp_path: Path, sample: list[Path], capsys: pytest.CaptureFixture[str]
) -> None:
    source = sample[0]
    copy = edited(tmp_path, source, {5: 1.0})
    with copy.open(newline="") as handle:
        header, *rows = list(csv.reader(handle))
    row = dict(zip(header, rows[5 - 2], strict=True))
    code = cli_main(["results", "verify", str(copy), "--workers", "1"])
    out, err = capsys.readouterr()
    assert code == 1
    assert out.strip().splitlines() == [
        f"{copy}, line 5 (run {row['run_id']}, trial {row['trial']}, {row['algo']}): "
        f"paper_total stored {float(row['paper_total'])!r}, recomputed "
        f"{float(row['paper_total']) - 1.0!r} (tolerance {POLICY_METRIC_RTOL:g} relative)"
    ]
    assert err.strip().splitlines()[-1] == (
        f"1 of {len(rows)} rows in 1 file(s) disagree with the recomputation of their "
        "metrics (1 values)"
    )
    # The original verifies, with a one-line summary and exit 0.
    assert cli_main(["results", "verify", str(source), "--workers", "1"]) == 0
    out, _ = capsys.readouterr()
    assert out.startswith(f"verified {len(rows)} rows of 1 file(s)")
    assert len(out.strip().splitlines()) == 1


def test_an_edit_within_the_documented_tolerance_is_not_flagged(
    tmp_path: Path, sample: list[Path]
) -> None:
    with sample[0].open(newline="") as handle:
        header, *rows = list(csv.reader(handle))
    value = float(rows[0][header.index("paper_total")])
    tiny = 0.5 * POLICY_METRIC_RTOL * max(1.0, abs(value))
    assert verify_results([edited(tmp_path, sample[0], {2: tiny})], workers=1).ok
    assert tolerance("paper_total") == POLICY_METRIC_RTOL


def test_the_report_is_the_same_for_one_and_two_workers(tmp_path: Path, sample: list[Path]) -> None:
    copies = [edited(tmp_path, sample[1], {3: 1.0}), edited(tmp_path, sample[0], {2: -2.0, 9: 1.0})]
    one = verify_results(copies, workers=1)
    two = verify_results(copies, workers=2)
    assert one == two
    assert [(d.path, d.line) for d in one.disagreements] == [
        (str(copies[0]), 3),
        (str(copies[1]), 2),
        (str(copies[1]), 9),
    ]


@pytest.mark.slow  # over a second: the default suite stays under 90 s
def test_leaderboard_verify_writes_nothing_when_a_row_disagrees(
    tmp_path: Path, capsys: pytest.CaptureFixture[str]
) -> None:
    header, rows = batches_of(RUNS / "garnet.csv.gz", 3)
    clean = write(tmp_path / "garnet.csv", header, rows)
    copy = edited(tmp_path, clean, {4: 1.0})
    out = tmp_path / "board"
    argv = ["leaderboard", "--verify", "--no-plots", "--out", str(out), "--results"]
    assert cli_main([*argv, str(copy)]) == 1
    printed, err = capsys.readouterr()
    assert f"{copy}, line 4 " in printed and "paper_total" in printed
    assert "nothing written" in err
    assert not out.exists()
    assert cli_main([*argv, str(clean)]) == 0
    assert (out / "summary.csv").is_file()


def test_workers_must_be_positive(sample: list[Path], capsys: pytest.CaptureFixture[str]) -> None:
    assert cli_main(["results", "verify", str(sample[0]), "--workers", "0"]) == 2
    assert "--workers must be >= 1" in capsys.readouterr().err


# The whole committed board (34,020 rows) is verified by .ci/run's own step,
# `python -m irl_bench results verify leaderboard/runs/*.csv.gz`, not a second time here.
