"""Leaderboards, generated from result rows: :func:`write_leaderboard` rewrites every file
of :data:`irl_bench.reports.outputs.OUTPUTS` (``summary.csv``, ``statistics.csv``,
``README.md``, ``tables.tex``, ``index.html``, the figures, ...) from the results files
each time.  Nothing generated is edited by hand: hand-written prose goes into an optional
notes file (default ``<out>/NOTES.md``) that is copied verbatim into the README.

The numbers come from :mod:`irl_bench.reports.tables` (which takes its statistics from
:mod:`irl_bench.stats`), the study-specific parts from
:mod:`irl_bench.studies.digiovanni2020`; the files are staged and published together by
:class:`irl_bench._fileio.StagedDirectory`.
"""

from __future__ import annotations

import os
import re
import stat
from collections.abc import Sequence
from dataclasses import dataclass
from pathlib import Path

import pandas as pd

from irl_bench import stats
from irl_bench._fileio import OutputTargetError, StagedDirectory, atomic_output
from irl_bench.reports.access import with_access
from irl_bench.reports.generated import (
    MANIFEST,
    is_marked,
    manifest_bytes,
    read_manifest,
    sha256,
)
from irl_bench.reports.order import estimator_order
from irl_bench.reports.outputs import Report, is_generated, selected
from irl_bench.reports.rows import (
    LeaderboardError,
    MergedRows,
    merge_results,
    read_notes,
    select_estimators,
)
from irl_bench.reports.shared import with_shared_rows
from irl_bench.reports.tables import (
    STAT_METRICS,
    TABLE_METRIC,
    PaperStatistics,
    check_reference,
    main_protocol,
    paper_statistics,
    summarize,
    table_metrics,
)
from irl_bench.studies.digiovanni2020.paper import PROTOCOL as STUDY
from irl_bench.studies.digiovanni2020.report import study_reproduction

__all__ = ["STAGING_PREFIX", "LeaderboardError", "LeaderboardFiles", "write_leaderboard"]

STAGING_PREFIX = ".leaderboard-staging-"
"""Prefix of the hidden directory inside ``out`` where a call writes before publishing."""


@dataclass(frozen=True)
class LeaderboardFiles:
    """What :func:`write_leaderboard` wrote."""

    out: Path
    """Output directory."""
    files: tuple[Path, ...]
    """Every output written (the manifest aside)."""
    manifest: Path
    """The manifest (:data:`irl_bench.reports.generated.MANIFEST`) listing them."""
    summary: pd.DataFrame
    """The leaderboard (as in summary.csv)."""
    reproduction: pd.DataFrame | None
    """The comparison with the published numbers, when a protocol has comparable groups."""
    statistics: PaperStatistics
    """The paper statistics (statistics.csv, improvement.csv, the profiles)."""


def write_leaderboard(
    results: Sequence[str | Path],
    out: str | Path,
    *,
    notes: str | Path | None = None,
    plots: bool = True,
    n_boot: int = stats.N_BOOTSTRAP,
    reference: str | None = None,
    force: bool = False,
    algos: Sequence[str] | None = None,
    baselines: bool = True,
    metric: str = TABLE_METRIC,
    reproduction: bool = True,
) -> LeaderboardFiles:
    """Regenerate every leaderboard file in ``out`` from the rows of ``results``.

    What is reported: the estimators ``algos`` in this order in every table and figure
    (None: all, the study's first), without the baselines unless ``baselines``
    (:func:`irl_bench.reports.rows.select_estimators`); the tables report ``metric``
    (:func:`irl_bench.reports.tables.table_metrics`); ``reproduction=False`` leaves out
    the comparison with the published means (``reproduction.csv``, its table and README
    section).

    Every input is read and checked first (the results files, the notes file, the
    sweep logs, that ``out`` is a directory or can be one and that no generated name
    in it is anything but a regular file), and every number is computed before ``out``
    is touched.  The files are then rendered in the order of
    :data:`~irl_bench.reports.outputs.OUTPUTS` into a hidden staging directory inside
    ``out`` (:data:`STAGING_PREFIX`; inside, so it is on the same file system and
    ``os.replace`` is a rename) and fsynced; only when all of them exist are they moved
    into place, one ``os.replace`` each, figures first and ``README.md`` last.
    Generated files of an earlier call that this call does not produce (a figure whose
    settings are gone, a ``reproduction.csv``) are removed after the moves.

    A failure (unreadable input, full disk, read-only location) raises
    :class:`LeaderboardError` with ``out`` exactly as it was.  A process killed
    midway leaves every file either wholly old or wholly new, never torn; the moves
    are not one atomic step, so a kill between two of them leaves some files new and
    README.md old (a new README.md means every file is new), and a kill before the end
    may leave the hidden staging directory, which is safe to delete.

    Only what irl_bench wrote is replaced or removed: a file in ``out`` under a name this
    call would write or remove is refused (:class:`LeaderboardError`, nothing changed)
    when it is one of the inputs (a results file or the notes, by path or by inode) or
    carries no generated mark (:func:`irl_bench.reports.generated.is_marked`: the text
    mark of its format, or its bytes in the manifest); ``force`` replaces them.  The
    manifest ``out/.irl-bench-outputs.json`` lists every file written with its SHA-256;
    while the files move it lists the old and the new bytes, so a file is always one of
    them.
    """
    if metric not in table_metrics():
        raise LeaderboardError(
            f"--metric: unknown metric '{metric}'; the tables report one of: "
            + ", ".join(table_metrics())
        )
    merged = merge_results(results)
    rows, order = select_estimators(with_shared_rows(merged.rows), algos, baselines=baselines)
    dropped = merged.dropped
    check_reference(rows, reference)
    out = Path(out)
    notes_path = Path(notes) if notes is not None else out / "NOTES.md"
    notes_text = read_notes(notes_path, required=notes is not None)
    _check_out(out, [*map(Path, results), notes_path], force=force)
    with estimator_order(order):
        report = _report(
            rows,
            dropped,
            results,
            merged,
            notes=(notes_text, notes_path.name),
            n_boot=n_boot,
            reference=reference,
            metric=metric,
            reproduction=reproduction,
        )
        summary = report.summary
    try:
        stage = StagedDirectory(out, STAGING_PREFIX)
    except OSError as error:
        raise LeaderboardError(f"cannot write the leaderboard to {out}: {error}") from None
    try:
        with estimator_order(order):
            for output in selected(plots):
                for name, data in output.renderer()(report).items():
                    if not _matches(output.pattern, name):
                        raise ValueError(
                            f"output {output.name!r} rendered {name!r}, which its pattern "
                            f"{output.pattern!r} does not match"
                        )
                    stage.write(name, data)
                    report.files[name] = data
    except OSError as error:
        stage.discard()
        raise LeaderboardError(f"cannot write the leaderboard to {out}: {error}") from None
    except BaseException:
        stage.discard()
        raise
    old = read_manifest(out) or {}
    new = {name: [sha256(data)] for name, data in report.files.items()}
    # Files of an output no longer registered stay, and stay irl_bench's.
    new.update(
        {
            name: hashes
            for name, hashes in old.items()
            if name not in new and not is_generated(name) and is_marked(out / name, old)
        }
    )
    moving = {name: [*old.get(name, []), *hashes] for name, hashes in new.items()}
    try:
        with atomic_output(out / MANIFEST, "the leaderboard manifest") as handle:
            handle.write(manifest_bytes(moving))
        stage.write(MANIFEST, manifest_bytes(new))
    except (OSError, OutputTargetError) as error:
        stage.discard()
        raise LeaderboardError(f"cannot write the leaderboard to {out}: {error}") from None
    try:
        written = stage.publish(stale=is_generated)
    except OSError as error:
        raise LeaderboardError(
            f"cannot move the leaderboard into {out}: {error}; the directory may hold a mix "
            "of old and new files, rerun the command"
        ) from None
    return LeaderboardFiles(
        out=out,
        files=tuple(p for p in written if p.name != MANIFEST),
        manifest=out / MANIFEST,
        summary=summary,
        reproduction=report.reproduction,
        statistics=report.statistics,
    )


def _report(
    rows: pd.DataFrame,
    dropped: int,
    results: Sequence[str | Path],
    merged: MergedRows,
    *,
    notes: tuple[str | None, str],
    n_boot: int,
    reference: str | None,
    metric: str,
    reproduction: bool,
) -> Report:
    """Every number of the leaderboard, computed from the chosen rows."""
    summary = with_access(summarize(rows, n_boot=n_boot, metric=metric), rows)
    protocols = set(summary["protocol"])
    return Report(
        rows=rows,
        dropped=dropped,
        sources=tuple(Path(p) for p in results),
        summary=summary,
        protocol=main_protocol(summary, STUDY),
        reproduction=study_reproduction(rows, protocols, n_boot) if reproduction else None,
        statistics=paper_statistics(
            rows,
            reference=reference,
            n_boot=n_boot,
            metrics=tuple(dict.fromkeys((*STAT_METRICS, metric))),
        ),
        notes=notes[0],
        notes_name=notes[1],
        agreement=merged.agreement,
        metric=metric,
        n_boot=n_boot,
    )


def _matches(pattern: str, name: str) -> bool:
    return re.fullmatch(pattern, name) is not None


def _check_out(out: Path, inputs: Sequence[Path], *, force: bool) -> None:
    """Refuse an ``out`` that is not a directory, or holds a generated name as a
    directory, symlink, FIFO or device (replacing it would destroy something else); and,
    unless ``force``, one that holds an input or a file irl_bench did not write under a
    name this call would write or remove."""
    if out.is_symlink() and not out.exists():
        raise LeaderboardError(f"output path {out} is a dangling symlink")
    if not out.exists():
        return
    if not out.is_dir():
        raise LeaderboardError(f"output path {out} exists and is not a directory")
    manifest = read_manifest(out)
    refused: list[tuple[Path, str]] = []
    if manifest is None:
        refused.append((out / MANIFEST, "not an irl-bench manifest"))
        manifest = {}
    for entry in sorted(out.iterdir()):
        if not is_generated(entry.name):
            continue
        if not stat.S_ISREG(entry.lstat().st_mode):
            raise LeaderboardError(
                f"{entry} is not a regular file; irl_bench would replace it with a generated "
                "file: move it away or choose another output directory"
            )
        if _is_input(entry, inputs):
            refused.append((entry, "an input of this call"))
        elif not is_marked(entry, manifest):
            refused.append((entry, f"no irl-bench generated mark, not in {MANIFEST}"))
    if refused and not force:
        (first, why), rest = refused[0], [path.name for path, _ in refused[1:]]
        more = f" and {len(rest)} more ({', '.join(rest)})" if rest else ""
        raise LeaderboardError(
            f"refusing to replace or remove {first} ({why}){more}; irl-bench replaces only "
            "files it wrote: move them away, choose another --out, or pass --force"
        )


def _is_input(path: Path, inputs: Sequence[Path]) -> bool:
    """Whether ``path`` is one of ``inputs``: the same file by resolved path or by inode."""
    here = os.path.realpath(path)
    info = path.stat()
    for other in inputs:
        if os.path.realpath(other) == here:
            return True
        try:
            there = other.stat()
        except OSError:
            continue
        if (there.st_dev, there.st_ino) == (info.st_dev, info.st_ino):
            return True
    return False
