"""Run every cell of a protocol on one of the registered executors, resumably.

The parent process is the only writer of the results file.  Workers (in-process,
local processes, Ray tasks or another executor of
:data:`irl_bench.experiment.executors.EXECUTORS`) run one cell each with
:func:`irl_bench.experiment.executors.base.run_cell` and return its rows; the parent
appends each finished cell's rows in one :func:`irl_bench.results.store.append_rows` call
with SIGINT/SIGTERM blocked, so a Ctrl-C never splits a cell.

Crash safety (SIGKILL at any moment):

* rows are written whole (``append_rows``: one write per batch; a line torn by a
  kill mid-write is marked ``#torn`` by the next append and never read as a row);
* a cell counts as complete only when every one of its ``trials x (algos + 2)``
  ``(trial, algo, config digest)`` rows is in the file (rows of the cell's run fitted
  with another config are another run's: they neither complete the cell nor clash); a
  cell cut short by a kill during its write is re-run and only its missing rows are
  appended.  Rows depend only on the
  cell (its seed is derived from its id), so the union is the uninterrupted cell.

Hence rerunning the same command after any interruption converges to exactly one
row per ``(run_id, trial, algo, config digest)`` (:mod:`irl_bench.results.identity`):
cells in flight are lost, nothing is duplicated.
"""

from __future__ import annotations

import contextlib
import fcntl
import json
import os
import signal
import socket
import sys
import time
from collections.abc import Iterator, Sequence
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any, TextIO

from tqdm import tqdm

from irl_bench.algorithms import UnknownAlgorithmError, get
from irl_bench.envs import make_mdp
from irl_bench.experiment.executors import (
    DEFAULT_EXECUTOR,
    EXECUTORS,
    CellOutcome,
    Executor,
    Outcomes,
    SweepError,
    get_executor,
    run_cell,
)
from irl_bench.experiment.protocol import Cell, Protocol
from irl_bench.mdp import MDPError
from irl_bench.numerics import numerics_info
from irl_bench.results.identity import config_digest

__all__ = [
    "CellOutcome",
    "SweepError",
    "SweepReport",
    "expected_keys",
    "lock_path",
    "row_key",
    "rows_present",
    "run_cell",
    "run_sweep",
    "signals_blocked",
    "sweep_lock",
    "sweep_log_path",
    "validate_protocol",
]


@dataclass
class SweepReport:
    """Summary of one :func:`run_sweep` call."""

    protocol: str
    """Protocol name."""
    executor: str
    """Executor used."""
    workers: int
    """Worker count (1 for serial)."""
    selected: int = 0
    """Cells of the protocol selected by the pattern."""
    skipped: int = 0
    """Selected cells already complete in the results file."""
    completed: list[str] = field(default_factory=list)
    """Cells run and written by this call."""
    failed: list[tuple[str, str]] = field(default_factory=list)
    """(cell id, one-line error) of the cells that raised."""
    rows_written: int = 0
    """Rows appended to the results file."""
    interrupted: bool = False
    """True if Ctrl-C / SIGTERM stopped the sweep."""
    wall_seconds: float = 0.0
    """Wall time of the call."""

    @property
    def exit_code(self) -> int:
        """130 if interrupted, 1 if a cell failed, else 0."""
        if self.interrupted:
            return 130
        return 1 if self.failed else 0


Key = tuple[int, str, str]
"""A row's identity within its run: (trial, algo, config digest)."""


def row_key(row: Any) -> Key:
    """The identity of a row within its run: (trial, algo, config digest)
    (:func:`irl_bench.results.identity.config_digest` of its ``config``)."""
    return int(row["trial"]), str(row["algo"]), config_digest(row["config"])


def expected_keys(cell: Cell) -> set[Key]:
    """Every (trial, algo, config digest) a complete cell writes."""
    # The runner loads pandas: see rows_present.
    from irl_bench.experiment.runner import RunSpecError, config_digests

    try:
        digests = config_digests(cell.spec)
    except RunSpecError as error:
        raise SweepError(f"cell {cell.id}: {error}") from None
    return {
        (trial, algo, digests[algo])
        for trial in range(cell.spec.trials)
        for algo in cell.spec.estimators
    }


def rows_present(
    results: Path, cells: Sequence[Cell], expected: dict[str, set[Key]] | None = None
) -> dict[str, set[Key]]:
    """Keys (:func:`row_key`) already in ``results`` for each of ``cells`` that has any;
    ``expected`` holds each cell's :func:`expected_keys` (computed when not given).

    Rows of a cell's estimator fitted with another config are another run's and are left
    out.  Raises SweepError if the file holds rows of a cell that the cell would never
    write (the protocol changed under the same results file) or a row twice.
    """
    if not results.exists() or results.stat().st_size == 0:
        return {}
    # The store reads with pandas: imported when a sweep runs, so that the command line
    # (which imports this module for `sweep --help`) starts without it.
    from irl_bench.results import read_results

    frame = read_results(results)
    by_id = {cell.id: cell for cell in cells}
    frame = frame[frame["run_id"].astype(str).isin(by_id)]
    if expected is None:
        expected = {cell.id: expected_keys(cell) for cell in cells}
    present: dict[str, set[Key]] = {}
    for run_id, group in frame.groupby("run_id", sort=False):
        cell = by_id[str(run_id)]
        digest_of = {algo: digest for _, algo, digest in expected[cell.id]}
        columns = (group["trial"], group["algo"], group["config"])
        every = [(int(t), str(a), config_digest(c)) for t, a, c in zip(*columns, strict=True)]
        ours = [digest_of.get(algo, digest) == digest for _, algo, digest in every]
        keys = [key for key, mine in zip(every, ours, strict=True) if mine]
        group = group[ours]
        if not keys:
            continue
        unique = set(keys)
        if len(unique) != len(keys):
            raise SweepError(
                f"{results} holds duplicate rows for cell {run_id}; it was not written by "
                "this sweep alone. Use a fresh --results file."
            )
        stray = unique - expected[cell.id]
        seeds = {int(seed) for seed in group["seed"]}
        if stray or seeds != {int(cell.spec.seed)}:
            raise SweepError(
                f"{results} holds rows for cell {run_id} that this sweep would not write: "
                f"{_mismatch(stray, seeds, cell)}."
            )
        present[str(run_id)] = unique
    return present


def _mismatch(stray: set[Key], seeds: set[int], cell: Cell) -> str:
    """What the rows of a cell hold that the cell would not write, and what to do."""
    others = sorted({algo for _, algo, _ in stray} - set(cell.spec.estimators))
    if others:
        names = ", ".join(others)
        return (
            f"rows of {names}, which it does not fit; a sweep adds to a file that already "
            "holds other algorithms only when it names them too (--algo for each), else "
            "use a fresh --results file"
        )
    if seeds != {int(cell.spec.seed)}:
        found = ", ".join(map(str, sorted(seeds)))
        return (
            f"data seed {found} where the cell draws from {cell.spec.seed}, so the protocol "
            "changed; use a fresh --results file for a changed protocol"
        )
    trials = ", ".join(map(str, sorted({trial for trial, _, _ in stray})))
    return (
        f"trials {trials}, where the cell has {cell.spec.trials}; use a fresh --results "
        "file for a changed protocol"
    )


def validate_protocol(protocol: Protocol) -> None:
    """Fail before any work if an algorithm name or environment id is wrong."""
    for algo in dict.fromkeys(protocol.variants.get(a, a) for a in protocol.algos):
        try:
            get(algo)
        except UnknownAlgorithmError as error:
            raise SweepError(f"protocol {protocol.name}: {error}") from error
    for seed in protocol.seeds:
        env = protocol.env.format(seed=seed)
        try:
            make_mdp(env)
        except MDPError as error:
            raise SweepError(f"protocol {protocol.name}: environment '{env}': {error}") from error


def run_sweep(
    protocol: Protocol,
    *,
    results: str | Path,
    executor: str = DEFAULT_EXECUTOR,
    workers: int | None = None,
    address: str | None = None,
    pattern: str | None = None,
    progress: bool = True,
    stream: TextIO | None = None,
) -> SweepReport:
    """Run the protocol's cells not yet complete in ``results``; see the module docstring.

    ``stream`` (default stderr) receives the progress bar, one line per failed cell
    and nothing else.  Ctrl-C (or SIGTERM) stops cleanly: finished cells are kept
    and the report says ``interrupted``.
    """
    stream = sys.stderr if stream is None else stream
    chosen = get_executor(executor)
    if address is not None and not chosen.takes_address:
        clustered = " or ".join(name for name, e in EXECUTORS.items() if e.takes_address)
        raise SweepError(f"--address is only for --executor {clustered}")
    if not chosen.parallel:
        workers = 1
    workers = int(workers or os.cpu_count() or 1)
    if workers < 1:
        raise SweepError(f"workers must be >= 1, got {workers}")
    started = time.perf_counter()
    validate_protocol(protocol)
    results = Path(results)
    cells = protocol.cells(pattern)
    if not cells:
        raise SweepError(f"no cell of protocol {protocol.name} matches '{pattern}'")
    report = SweepReport(protocol=protocol.name, executor=executor, workers=workers)
    report.selected = len(cells)

    results.parent.mkdir(parents=True, exist_ok=True)
    with sweep_lock(results):
        return _run_locked(
            protocol, results, cells, report, chosen, workers, address, progress, stream, started
        )


def _run_locked(
    protocol: Protocol,
    results: Path,
    cells: list[Cell],
    report: SweepReport,
    executor: Executor,
    workers: int,
    address: str | None,
    progress: bool,
    stream: TextIO,
    started: float,
) -> SweepReport:
    expected = {cell.id: expected_keys(cell) for cell in cells}
    present = rows_present(results, cells, expected)
    todo = [cell for cell in cells if present.get(cell.id, set()) != expected[cell.id]]
    report.skipped = len(cells) - len(todo)
    by_id = {cell.id: cell for cell in todo}

    bar = tqdm(
        total=len(todo),
        desc=protocol.name,
        unit="cell",
        file=stream,
        disable=not progress or not todo,
        dynamic_ncols=True,
    )
    # Nothing to run starts no workers (nor a Ray).
    outcomes = executor.outcomes(todo, workers, address) if todo else _nothing()
    try:
        for outcome in outcomes:
            cell = by_id[outcome.cell_id]
            if outcome.rows is None:
                report.failed.append((cell.id, outcome.error or "unknown error"))
                bar.write(f"cell {cell.id} failed: {outcome.error}", file=stream)
            else:
                report.rows_written += _write_cell(
                    results, cell, outcome.rows, present, expected[cell.id]
                )
                report.completed.append(cell.id)
            done, failed = len(report.completed), len(report.failed)
            left = len(todo) - done - failed
            bar.set_postfix_str(f"done={done} failed={failed} left={left}", refresh=False)
            bar.update(1)
    except KeyboardInterrupt:
        report.interrupted = True
    finally:
        with signals_blocked():
            outcomes.close()
        bar.close()
    report.wall_seconds = time.perf_counter() - started
    _log_sweep(results, report)
    return report


def _nothing() -> Outcomes:
    yield from ()


def _write_cell(
    results: Path,
    cell: Cell,
    rows: list[dict[str, Any]],
    present: dict[str, set[Key]],
    expected: set[Key],
) -> int:
    """Append the rows of ``cell`` not already in the file; returns how many."""
    from irl_bench.results import append_rows  # pandas: see rows_present

    keys = [row_key(row) for row in rows]
    if set(keys) != expected or len(set(keys)) != len(keys):
        raise SweepError(
            f"cell {cell.id} returned {len(rows)} rows, expected one per (trial, algo) of "
            "its config: "
            f"{cell.expected_rows}; this is a bug in the runner"
        )
    already = present.get(cell.id, set())
    missing = [row for row, key in zip(rows, keys, strict=True) if key not in already]
    with signals_blocked():
        # Re-checked under the append lock: a row another writer added is not duplicated.
        written = append_rows(results, missing, skip_present=True)
    present[cell.id] = set(keys)
    return written


def lock_path(results: str | Path) -> Path:
    """Sidecar lock file of a results file (``runs.csv`` -> ``runs.csv.lock``)."""
    results = Path(results)
    return results.with_name(results.name + ".lock")


@contextlib.contextmanager
def sweep_lock(results: Path) -> Iterator[None]:
    """Hold an exclusive lock on ``results`` for one sweep (``flock`` on a sidecar file,
    released by the kernel when the process dies); a second sweep on the same file fails
    at once with :class:`SweepError` saying which process holds it.

    The sidecar is removed when the sweep ends, however it ends but by SIGKILL (a
    killed sweep's file is reused and removed by the next).  It is unlinked while still
    locked, so a process that opened it just before then may lock the unlinked copy:
    every sweep therefore checks, once it holds the lock, that the file it locked is
    still the one at :func:`lock_path`, and starts over if not.  Hence two sweeps never
    hold a lock on the same path at once.
    """
    path = lock_path(results)
    fd = _lock_current(path, results)
    try:
        owner = (
            f"pid {os.getpid()} on {socket.gethostname()} since "
            f"{time.strftime('%Y-%m-%dT%H:%M:%S%z')}"
        )
        os.ftruncate(fd, 0)
        os.pwrite(fd, owner.encode("utf-8"), 0)
        yield
    finally:
        # Unlinked before the lock is released: whoever locks this inode next sees it
        # is no longer the path's and starts over.  Only if it is still ours (a hand that
        # removed it may have let another sweep create a new one, which is that sweep's).
        if _same_file(fd, path):
            with contextlib.suppress(FileNotFoundError):
                os.unlink(path)
        os.close(fd)  # releases the lock


def _lock_current(path: Path, results: Path) -> int:
    """Descriptor of ``path``, created if need be, flock'ed, and still linked at ``path``."""
    while True:
        try:
            fd = os.open(path, os.O_RDWR | os.O_CREAT, 0o666)
        except OSError as error:
            raise SweepError(f"cannot create the lock file {path}: {error.strerror}") from None
        try:
            fcntl.flock(fd, fcntl.LOCK_EX | fcntl.LOCK_NB)
        except BlockingIOError:
            holder = os.pread(fd, 4096, 0).decode("utf-8", "replace").strip() or "unknown"
            os.close(fd)
            raise SweepError(
                f"another sweep is writing {results} ({holder}); wait for it to finish or "
                "pass another --results"
            ) from None
        except BaseException:
            os.close(fd)
            raise
        if _same_file(fd, path):
            return fd
        os.close(fd)  # the previous holder removed it meanwhile: lock the new one


def _same_file(fd: int, path: Path) -> bool:
    """Whether ``path`` is still linked to the file open as ``fd``."""
    try:
        linked = os.stat(path)
    except FileNotFoundError:
        return False
    locked = os.fstat(fd)
    return (linked.st_dev, linked.st_ino) == (locked.st_dev, locked.st_ino)


@contextlib.contextmanager
def signals_blocked() -> Iterator[None]:
    """Defer SIGINT/SIGTERM (delivered on exit) so a write or a cleanup is not cut short."""
    blockable = hasattr(signal, "pthread_sigmask")
    signals = {signal.SIGINT, signal.SIGTERM}
    if blockable:
        old = signal.pthread_sigmask(signal.SIG_BLOCK, signals)
    try:
        yield
    finally:
        if blockable:
            signal.pthread_sigmask(signal.SIG_SETMASK, old)


def sweep_log_path(results: str | Path) -> Path:
    """Sidecar file next to the results: one JSON line per sweep call (read by leaderboard).

    A compressed copy (``runs.csv.gz``) shares the sidecar of its plain file."""
    results = Path(results)
    name = results.name[: -len(".gz")] if results.name.endswith(".gz") else results.name
    return results.with_name(name + ".sweeps.jsonl")


def _log_sweep(results: Path, report: SweepReport) -> None:
    record = {
        "protocol": report.protocol,
        "executor": report.executor,
        "workers": report.workers,
        "cpu_count": os.cpu_count(),
        "selected": report.selected,
        "skipped": report.skipped,
        "completed": len(report.completed),
        "failed": len(report.failed),
        "rows_written": report.rows_written,
        "interrupted": report.interrupted,
        "wall_seconds": round(report.wall_seconds, 3),
        "finished": time.strftime("%Y-%m-%dT%H:%M:%S%z"),
        # What explains a difference in the last bits on another machine (numerics.py).
        "numerics": numerics_info(),
    }
    with signals_blocked(), open(sweep_log_path(results), "a", encoding="utf-8") as handle:
        handle.write(json.dumps(record) + "\n")
