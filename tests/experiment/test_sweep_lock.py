"""One sweep per results file: a second sweep on the same file exits 2 saying who holds it,
and rows written by another writer meanwhile are not duplicated (issue 10)."""

from __future__ import annotations

import os
import subprocess
import sys
import threading
import time
from concurrent.futures import ThreadPoolExecutor
from pathlib import Path

import pytest

from irl_bench.experiment.executors import Executor, register_executor, unregister_executor
from irl_bench.experiment.executors.serial import serial_outcomes
from irl_bench.experiment.protocol import load_protocol
from irl_bench.experiment.sweep import SweepError, lock_path, run_cell, run_sweep, sweep_lock
from irl_bench.results import append_rows, read_results

CELL = "smoke/myopic/defaults/seed140"


@pytest.mark.slow
def test_a_second_sweep_on_the_same_results_exits_2_and_names_the_holder(
    sweep_cell, tmp_path: Path
) -> None:
    results = tmp_path / "runs.csv"
    holder = subprocess.Popen(
        [
            sys.executable,
            "-c",
            "import sys, time; from pathlib import Path\n"
            "from irl_bench.experiment.sweep import sweep_lock\n"
            f"with sweep_lock(Path({str(results)!r})):\n"
            "    print('locked', flush=True); time.sleep(120)\n",
        ],
        stdout=subprocess.PIPE,
        text=True,
    )
    try:
        assert holder.stdout is not None and holder.stdout.readline().strip() == "locked"
        second = sweep_cell(results)
        assert second.returncode == 2, second.stderr
        assert f"pid {holder.pid}" in second.stderr and "another sweep" in second.stderr
        assert "Traceback" not in second.stderr
        assert not results.exists()  # the second sweep wrote nothing
    finally:
        holder.kill()
        holder.wait()
    # The kernel released the dead holder's lock: the sweep runs now.
    third = sweep_cell(results)
    assert third.returncode == 0, third.stderr
    assert len(read_results(results)) == 15
    assert not lock_path(results).exists()  # removed when the sweep ended


@pytest.mark.slow  # over a second: the default suite stays under 90 s
def test_rows_another_writer_added_meanwhile_are_not_duplicated(tmp_path: Path) -> None:
    results = tmp_path / "runs.csv"
    (cell,) = load_protocol("smoke").cells(CELL)
    outcome = run_cell(cell.id, cell.spec)
    assert outcome.rows is not None

    # Half of the cell's rows arrive from elsewhere after the sweep read the file:
    # simulated by an executor that writes them the moment it starts the (only) cell.
    def outcomes_with_a_concurrent_writer(cells, workers, address):  # type: ignore[no-untyped-def]
        append_rows(results, outcome.rows[:7])
        yield from serial_outcomes(cells, workers, address)

    register_executor(Executor("racing", "racing a writer", outcomes_with_a_concurrent_writer))
    try:
        report = run_sweep(
            load_protocol("smoke"),
            results=results,
            executor="racing",
            pattern=CELL,
            progress=False,
        )
    finally:
        unregister_executor("racing")
    assert report.rows_written == 8
    frame = read_results(results)
    assert len(frame) == 15 and not frame.duplicated(["run_id", "trial", "algo"]).any()


@pytest.mark.slow
def test_the_lock_is_free_after_a_sweep(sweep_cell, tmp_path: Path) -> None:
    results = tmp_path / "runs.csv"
    first = sweep_cell(results)
    assert first.returncode == 0, first.stderr
    again = sweep_cell(results)  # a rerun (all cells complete) takes the lock again, at once
    assert again.returncode == 0, again.stderr
    assert "0 cells run, 1 already complete" in again.stderr


# --------------------------------------------------------------------------- no lock file left


@pytest.mark.slow  # over a second: the default suite stays under 90 s
def test_no_lock_file_is_left_after_a_sweep(tmp_path: Path) -> None:
    results = tmp_path / "runs.csv"
    report = run_sweep(load_protocol("smoke"), results=results, pattern=CELL, progress=False)
    assert report.rows_written == 15
    assert not lock_path(results).exists()
    assert sorted(p.name for p in tmp_path.iterdir()) == ["runs.csv", "runs.csv.sweeps.jsonl"]


def test_no_lock_file_is_left_by_a_sweep_that_never_started(tmp_path: Path) -> None:
    results = tmp_path / "runs.csv"

    def refusing(cells, workers, address):  # type: ignore[no-untyped-def]
        raise SweepError("the cluster is gone")
        yield  # a generator, as executors are

    register_executor(Executor("refusing", "never starts", refusing))
    try:
        with pytest.raises(SweepError, match="the cluster is gone"):
            run_sweep(
                load_protocol("smoke"),
                results=results,
                executor="refusing",
                pattern=CELL,
                progress=False,
            )
    finally:
        unregister_executor("refusing")
    assert list(tmp_path.iterdir()) == []


def test_a_lock_file_left_by_a_killed_sweep_is_reused_and_removed(tmp_path: Path) -> None:
    results = tmp_path / "runs.csv"
    lock_path(results).write_text("pid 1 on elsewhere since long ago")  # unlocked: its holder died
    with sweep_lock(results):
        assert "pid" in lock_path(results).read_text()
    assert not lock_path(results).exists()


@pytest.mark.slow  # over a second: the default suite stays under 90 s
def test_the_lock_excludes_while_it_is_removed_and_created_again(tmp_path: Path) -> None:
    """Lockers that each open the sidecar, lock it and remove it when done: one that locked
    a copy its predecessor had just removed must not run beside the one holding the new
    file.  Each holder creates a marker exclusively; a second holder at once fails to."""
    results = tmp_path / "runs.csv"
    inside = tmp_path / "inside"
    overlaps: list[str] = []
    held = [0] * 4
    stop = time.monotonic() + 1.5

    def contend(index: int) -> None:
        while time.monotonic() < stop:
            try:
                with sweep_lock(results):
                    try:
                        os.close(os.open(inside, os.O_CREAT | os.O_EXCL | os.O_WRONLY))
                    except FileExistsError:
                        overlaps.append(f"locker {index}")
                        continue
                    time.sleep(0)
                    os.unlink(inside)
                    held[index] += 1
            except SweepError:
                time.sleep(0)

    threads = [threading.Thread(target=contend, args=(i,)) for i in range(len(held))]
    for thread in threads:
        thread.start()
    for thread in threads:
        thread.join()
    assert overlaps == []
    assert all(count > 0 for count in held), held
    assert not lock_path(results).exists()


@pytest.mark.slow
def test_two_sweeps_started_together_write_the_cell_once(sweep_cell, tmp_path: Path) -> None:
    results = tmp_path / "runs.csv"
    with ThreadPoolExecutor(2) as pool:
        sweeps = list(pool.map(lambda _: sweep_cell(results), range(2)))
    outcomes = sorted((proc.returncode, proc.stderr) for proc in sweeps)
    # Either one ran while the other was refused, or the second found the cell complete.
    assert [code for code, _ in outcomes] in ([0, 0], [0, 2]), outcomes
    if outcomes[1][0] == 2:
        assert "another sweep is writing" in outcomes[1][1]
    frame = read_results(results)
    assert len(frame) == 15 and not frame.duplicated(["run_id", "trial", "algo"]).any()
    assert not lock_path(results).exists()


def test_a_sweep_removes_only_its_own_lock_file(tmp_path: Path) -> None:
    """Removed by hand while held, then created by another sweep: that sweep's file stays."""
    results = tmp_path / "runs.csv"
    with sweep_lock(results):
        lock_path(results).unlink()
        with sweep_lock(results):  # the path is free: a new file, locked by the "other" sweep
            pass
        lock_path(results).write_text("another sweep's")
    assert lock_path(results).read_text() == "another sweep's"
