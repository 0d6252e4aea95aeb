"""Sweeps: identical rows on every executor (real processes, real Ray), resume after a
real SIGKILL or Ctrl-C, never a partial or duplicate row, failures reported."""

from __future__ import annotations

import os
import signal
import subprocess
import sys
import time
from pathlib import Path

import pandas as pd
import pytest

from irl_bench.cli.parser import main as cli_main
from irl_bench.experiment.protocol import load_protocol
from irl_bench.experiment.sweep import SweepError, run_sweep
from irl_bench.results import append_rows, format_rows, read_results


def default_sigint() -> None:
    """In the child before it starts: SIGINT back to its default.  A shell runs background
    jobs with SIGINT ignored, and Python keeps an inherited ignore (no KeyboardInterrupt),
    so a test suite started in the background could not test Ctrl-C otherwise."""
    signal.signal(signal.SIGINT, signal.SIG_DFL)


VOLATILE = ["fit_seconds", "timestamp", "git_sha"]
"""Columns that may differ between two runs of the same cell."""

SMOKE = load_protocol("smoke")
SMOKE_ROWS = sum(cell.expected_rows for cell in SMOKE.cells())
TWO_CELLS = "smoke/myopic/defaults/*"
"""Two of the eight smoke cells (layouts 140 and 180): enough for two workers, a partial
and a full pass, at a quarter of the cost."""
TWO_CELL_IDS = [cell.id for cell in SMOKE.cells(TWO_CELLS)]


def comparable(frame: pd.DataFrame) -> pd.DataFrame:
    return (
        frame.drop(columns=VOLATILE).sort_values(["run_id", "trial", "algo"]).reset_index(drop=True)
    )


def cells_of(frame: pd.DataFrame, cell_ids: list[str]) -> pd.DataFrame:
    """The rows of ``frame`` that belong to the given cells."""
    return frame[frame["run_id"].isin(cell_ids)]


def assert_no_duplicates(frame: pd.DataFrame) -> None:
    assert not frame.duplicated(["run_id", "trial", "algo"]).any()


@pytest.fixture(scope="module")
def serial_reference(tmp_path_factory) -> pd.DataFrame:
    path = tmp_path_factory.mktemp("serial") / "runs.csv"
    report = run_sweep(SMOKE, results=path, executor="serial", progress=False)
    assert report.exit_code == 0 and len(report.completed) == 8
    frame = read_results(path)
    assert len(frame) == SMOKE_ROWS == 8 * 3 * 5
    assert_no_duplicates(frame)
    assert set(frame["run_id"]) == {cell.id for cell in SMOKE.cells()}
    return frame


def test_the_two_cell_subset_is_two_cells() -> None:
    assert TWO_CELL_IDS == ["smoke/myopic/defaults/seed140", "smoke/myopic/defaults/seed180"]


@pytest.mark.slow
def test_process_executor_gives_the_serial_rows(serial_reference, tmp_path):
    path = tmp_path / "runs.csv"
    report = run_sweep(
        SMOKE, results=path, executor="process", workers=2, pattern=TWO_CELLS, progress=False
    )
    assert report.exit_code == 0 and sorted(report.completed) == TWO_CELL_IDS
    assert report.rows_written == 2 * 3 * 5
    expected = cells_of(serial_reference, TWO_CELL_IDS)
    pd.testing.assert_frame_equal(comparable(read_results(path)), comparable(expected))


@pytest.mark.slow
def test_ray_executor_gives_the_serial_rows(serial_reference, tmp_path):
    """Starting a local Ray costs about 10 s of CPU, whatever the number of cells."""
    ray = pytest.importorskip("ray")
    assert not ray.is_initialized()
    path = tmp_path / "runs.csv"
    report = run_sweep(
        SMOKE, results=path, executor="ray", workers=2, pattern=TWO_CELLS, progress=False
    )
    assert report.exit_code == 0 and sorted(report.completed) == TWO_CELL_IDS
    assert report.rows_written == 2 * 3 * 5
    assert not ray.is_initialized()  # the sweep shut down the Ray it started
    expected = cells_of(serial_reference, TWO_CELL_IDS)
    pd.testing.assert_frame_equal(comparable(read_results(path)), comparable(expected))


@pytest.mark.slow  # over a second: the default suite stays under 90 s
def test_rerun_skips_complete_cells(serial_reference, tmp_path):
    path = tmp_path / "runs.csv"
    first_id, second_id = TWO_CELL_IDS
    first = run_sweep(SMOKE, results=path, executor="serial", pattern=first_id, progress=False)
    assert first.completed == [first_id] and first.skipped == 0
    second = run_sweep(SMOKE, results=path, executor="serial", pattern=TWO_CELLS, progress=False)
    assert second.skipped == 1 and second.completed == [second_id]
    third = run_sweep(SMOKE, results=path, executor="serial", pattern=TWO_CELLS, progress=False)
    assert third.skipped == 2 and third.completed == [] and third.rows_written == 0
    frame = read_results(path)
    assert_no_duplicates(frame)
    expected = cells_of(serial_reference, TWO_CELL_IDS)
    pd.testing.assert_frame_equal(comparable(frame), comparable(expected))


@pytest.mark.slow  # over a second: the default suite stays under 90 s
def test_a_cell_cut_short_mid_write_is_completed_without_duplicates(serial_reference, tmp_path):
    """What a SIGKILL inside append_rows leaves: some whole rows of a cell, then a torn
    line.  The rerun appends exactly the missing rows of that cell."""
    path = tmp_path / "runs.csv"
    cell = SMOKE.cells()[0]
    rows = serial_reference[serial_reference["run_id"] == cell.id].to_dict("records")
    append_rows(path, rows[:6])
    torn = format_rows(rows[6:7])[:-40]  # a row without its end and newline
    with open(path, "a", encoding="ascii") as handle:
        handle.write(torn)
    assert len(read_results(path)) == 6  # the torn line is not a row

    report = run_sweep(SMOKE, results=path, executor="serial", pattern=cell.id, progress=False)
    assert report.exit_code == 0 and report.skipped == 0 and report.completed == [cell.id]
    assert report.rows_written == cell.expected_rows - 6
    frame = read_results(path)
    assert_no_duplicates(frame)
    expected = cells_of(serial_reference, [cell.id])
    pd.testing.assert_frame_equal(comparable(frame), comparable(expected))


def _start_sweep(path: Path, *extra: str) -> subprocess.Popen:
    command = [sys.executable, "-m", "irl_bench", "sweep", "smoke", "--results", str(path)]
    return subprocess.Popen(
        [*command, "--no-progress", *extra],
        stdout=subprocess.PIPE,
        stderr=subprocess.PIPE,
        text=True,
        start_new_session=True,  # its own process group, so the test can kill it all
        preexec_fn=default_sigint,  # a test run in the background inherits SIGINT ignored
    )


def _wait_for_rows(path: Path, process: subprocess.Popen, timeout: float = 60.0) -> int:
    deadline = time.monotonic() + timeout
    while time.monotonic() < deadline:
        if path.exists() and len(read_results(path)) > 0:
            return len(read_results(path))
        assert process.poll() is None, process.communicate()
        time.sleep(0.05)
    raise AssertionError("no rows appeared")


@pytest.mark.slow  # seconds of CPU: the default suite stays under 90 s
def test_sigkill_loses_only_cells_in_flight(serial_reference, tmp_path):
    path = tmp_path / "runs.csv"
    process = _start_sweep(path, "--executor", "process", "--workers", "2")
    _wait_for_rows(path, process)
    os.killpg(process.pid, signal.SIGKILL)  # the parent and its workers, no cleanup
    process.communicate()
    assert process.returncode == -signal.SIGKILL
    after_kill = read_results(path)
    assert_no_duplicates(after_kill)
    assert 0 < len(after_kill) < SMOKE_ROWS, "the kill came too late to test anything"

    rerun = subprocess.run(
        [sys.executable, "-m", "irl_bench", "sweep", "smoke", "--results", str(path),
         "--executor", "serial", "--no-progress"],
        capture_output=True, text=True, timeout=300,
    )  # fmt: skip
    assert rerun.returncode == 0, rerun.stderr
    assert "already complete" in rerun.stderr
    frame = read_results(path)
    assert_no_duplicates(frame)
    pd.testing.assert_frame_equal(comparable(frame), comparable(serial_reference))


@pytest.mark.slow
def test_ctrl_c_stops_cleanly_with_130_and_keeps_whole_cells(serial_reference, tmp_path):
    path = tmp_path / "runs.csv"
    process = _start_sweep(path, "--executor", "process", "--workers", "2")
    _wait_for_rows(path, process)
    process.send_signal(signal.SIGINT)
    _, stderr = process.communicate(timeout=60)
    assert process.returncode == 130, stderr
    assert "interrupted" in stderr and "Traceback" not in stderr
    frame = read_results(path)
    assert_no_duplicates(frame)
    counts = frame.groupby("run_id").size()
    assert (counts == 3 * 5).all()  # only whole cells
    # Its workers are gone: nothing else writes to the file any more.
    size = path.stat().st_size
    time.sleep(1.0)
    assert path.stat().st_size == size

    report = run_sweep(SMOKE, results=path, executor="serial", progress=False)
    assert report.skipped == len(counts) and report.exit_code == 0
    pd.testing.assert_frame_equal(comparable(read_results(path)), comparable(serial_reference))


FAILING_PROTOCOL = """
[protocol]
name = "failing"
env = "Grid16-seed{seed}"
seeds = [140, 180]
data = ["myopic"]
algos = ["meirl-unif"]
trials = 2
horizon = 5
[defaults]
n_demos = 5
[[settings]]
name = "good"
[[settings]]
name = "missing-data"
demos_path = "MISSING"
"""


def test_a_failing_cell_is_reported_and_the_others_go_on(tmp_path, capsys):
    protocol_path = tmp_path / "failing.toml"
    protocol_path.write_text(FAILING_PROTOCOL.replace("MISSING", str(tmp_path / "none.npz")))
    results = tmp_path / "runs.csv"
    code = cli_main(
        ["sweep", str(protocol_path), "--results", str(results), "--executor", "serial",
         "--no-progress"]
    )  # fmt: skip
    err = capsys.readouterr().err
    assert code == 1
    failed = ["failing/myopic/missing-data/seed140", "failing/myopic/missing-data/seed180"]
    for cell_id in failed:
        assert f"cell {cell_id} failed: RunSpecError" in err  # as it happens
        assert f"  {cell_id}: RunSpecError" in err  # and in the summary
    assert "none.npz" in err and "failed cells (2)" in err
    frame = read_results(results)
    assert set(frame["run_id"]) == {"failing/myopic/good/seed140", "failing/myopic/good/seed180"}
    assert len(frame) == 2 * 2 * 3

    # A rerun retries only the failed cells (and fails again the same way).
    code = cli_main(["sweep", str(protocol_path), "--results", str(results), "--no-progress",
                     "--executor", "serial"])  # fmt: skip
    err = capsys.readouterr().err
    assert code == 1 and "2 already complete, 2 failed" in err


def test_unknown_algorithm_fails_up_front(tmp_path, capsys):
    protocol_path = tmp_path / "typo.toml"
    text = FAILING_PROTOCOL.replace('algos = ["meirl-unif"]', 'algos = ["meirl-unf"]')
    protocol_path.write_text(text)
    results = tmp_path / "runs.csv"
    code = cli_main(["sweep", str(protocol_path), "--results", str(results)])
    err = capsys.readouterr().err
    assert code == 2
    assert "did you mean 'meirl-unif'" in err and "Traceback" not in err
    assert not results.exists()


def test_unknown_protocol_and_bad_options_are_usage_errors(tmp_path, capsys):
    assert cli_main(["sweep", "smok", "--results", str(tmp_path / "r.csv")]) == 2
    assert "did you mean 'smoke'" in capsys.readouterr().err
    assert cli_main(["sweep", "smoke", "--workers", "0"]) == 2
    assert "--workers must be >= 1, got 0" in capsys.readouterr().err
    assert cli_main(["sweep", "smoke", "--executor", "process", "--address", "auto"]) == 2
    assert "--address is only for --executor ray" in capsys.readouterr().err


@pytest.mark.slow  # over a second: the default suite stays under 90 s
def test_rows_of_a_changed_protocol_are_refused(serial_reference, tmp_path):
    path = tmp_path / "runs.csv"
    rows = serial_reference[serial_reference["run_id"] == SMOKE.cells()[0].id]
    changed = rows.assign(seed=rows["seed"] + 1)  # as if the seed derivation had changed
    append_rows(path, changed.to_dict("records"))
    with pytest.raises(SweepError, match="data seed .* where the cell draws from"):
        run_sweep(SMOKE, results=path, executor="serial", progress=False)
