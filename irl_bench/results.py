"""The results file: one CSV row per (run, trial, estimator), appended atomically.

Schema (:data:`RESULT_COLUMNS`, in order): run_id, env_id, layout_seed, data_policy,
n_demos, sigma2, omega, mu0, seed, trial, algo, the metrics of
:data:`irl_bench.evaluation.METRICS`, fit_seconds, theta (JSON list, ``[]`` when the
reward is not linear in the features), reward (JSON list of the S estimated rewards),
config (JSON object), irl_bench_version, git_sha, timestamp (UTC, ISO 8601 with
microseconds).  Floats are written with ``repr`` precision, so they read back exactly.

How a row is written whole or not at all
----------------------------------------
* No field contains a line break, so one physical line is one row.
* A batch of rows is formatted completely in memory, then written by one
  ``os.write`` on an ``O_APPEND`` descriptor, under an exclusive ``flock``, and
  fsynced.  Every row ends with ``\\n``.
* A process killed during that write can leave a final line without ``\\n``.  The
  reader ignores a final unterminated line.  The next append never edits existing
  bytes: if the file does not end with ``\\n`` it first writes :data:`TORN_MARK`
  (``#torn`` and a newline), which terminates the fragment and makes it invalid for
  good (a row's last field is a timestamp, which never contains ``#``), so a
  fragment can never turn into a row later.  The reader skips lines ending in
  ``#torn`` and refuses any other malformed line.
* A new file gets its header through a temporary file and an atomic link, so a
  file that exists always starts with a complete header.  Appending to a file
  whose header differs is refused (:class:`ResultsError`), the file untouched.
"""

from __future__ import annotations

import contextlib
import csv
import fcntl
import functools
import gzip
import io
import json
import os
import re
import subprocess
import tempfile
from collections.abc import Iterable, Iterator, Mapping, Sequence
from datetime import datetime, timezone
from pathlib import Path
from typing import Any

import numpy as np
import pandas as pd

from irl_bench.evaluation import METRICS

RESULT_COLUMNS: tuple[str, ...] = (
    "run_id",
    "env_id",
    "layout_seed",
    "data_policy",
    "n_demos",
    "sigma2",
    "omega",
    "mu0",
    "seed",
    "trial",
    "algo",
    *METRICS,
    "fit_seconds",
    "theta",
    "reward",
    "config",
    "irl_bench_version",
    "git_sha",
    "timestamp",
)

INT_COLUMNS: tuple[str, ...] = ("layout_seed", "n_demos", "seed", "trial")
FLOAT_COLUMNS: tuple[str, ...] = ("sigma2", "omega", "mu0", *METRICS, "fit_seconds")
STRING_COLUMNS: tuple[str, ...] = tuple(
    c for c in RESULT_COLUMNS if c not in INT_COLUMNS + FLOAT_COLUMNS
)

HEADER_LINE = ",".join(RESULT_COLUMNS) + "\n"
TORN_MARK = "#torn\n"
_TIMESTAMP = re.compile(r"\d{4}-\d\d-\d\dT\d\d:\d\d:\d\d\.\d{6}\+00:00")


class ResultsError(ValueError):
    """A results file that cannot be appended to or read, or a malformed row."""


# --------------------------------------------------------------------------- row values


def timestamp() -> str:
    """Now, UTC, ``2025-01-31T12:00:00.000000+00:00`` (fixed width)."""
    return datetime.now(timezone.utc).isoformat(timespec="microseconds")


@functools.cache
def git_sha() -> str:
    """Commit of the checkout ``irl_bench`` is imported from, or ``""`` when it is not
    a git checkout (an installed wheel) or git is missing."""
    package = Path(__file__).resolve().parent
    try:
        tracked = subprocess.run(
            ["git", "-C", str(package), "ls-files", "--error-unmatch", "results.py"],
            capture_output=True,
            timeout=10,
            check=False,
        )
        if tracked.returncode != 0:
            return ""
        head = subprocess.run(
            ["git", "-C", str(package), "rev-parse", "HEAD"],
            capture_output=True,
            text=True,
            timeout=10,
            check=False,
        )
    except (OSError, subprocess.SubprocessError):
        return ""
    sha = head.stdout.strip()
    return sha if head.returncode == 0 and re.fullmatch(r"[0-9a-f]{40}", sha) else ""


def to_json(value: Any) -> str:
    """Compact, key-sorted JSON with exact floats; arrays become lists."""

    def default(obj: Any) -> Any:
        if isinstance(obj, np.ndarray):
            return obj.tolist()
        if isinstance(obj, np.generic):
            return obj.item()
        if isinstance(obj, (tuple, set, frozenset)):
            return list(obj)
        raise TypeError(f"{type(obj).__name__} is not JSON serialisable")

    return json.dumps(value, default=default, sort_keys=True, separators=(",", ":"))


def _cell(column: str, value: Any) -> str:
    if value is None:
        return ""
    if column in FLOAT_COLUMNS:
        if isinstance(value, bool) or not isinstance(value, (int, float, np.integer, np.floating)):
            raise ResultsError(f"column {column} needs a number; got {value!r}")
        return repr(float(value))
    if column in INT_COLUMNS:
        if isinstance(value, bool) or not isinstance(value, (int, np.integer)):
            raise ResultsError(f"column {column} needs an integer; got {value!r}")
        return str(int(value))
    text = value if isinstance(value, str) else to_json(value)
    if "\n" in text or "\r" in text:
        raise ResultsError(f"column {column} must not contain a line break; got {text[:40]!r}")
    return text


def format_rows(rows: Iterable[Mapping[str, Any]]) -> str:
    """The CSV lines of ``rows`` (dicts keyed exactly by :data:`RESULT_COLUMNS`)."""
    buffer = io.StringIO()
    writer = csv.writer(buffer, lineterminator="\n")
    for index, row in enumerate(rows):
        keys = set(row)
        if keys != set(RESULT_COLUMNS):
            missing = sorted(set(RESULT_COLUMNS) - keys)
            extra = sorted(keys - set(RESULT_COLUMNS))
            raise ResultsError(
                f"row {index} does not fit the schema: missing {missing}, unknown {extra}"
            )
        if not _TIMESTAMP.fullmatch(str(row["timestamp"])):
            raise ResultsError(
                f"row {index}: timestamp must look like {timestamp()!r}; got {row['timestamp']!r}"
            )
        writer.writerow([_cell(column, row[column]) for column in RESULT_COLUMNS])
    text = buffer.getvalue()
    if not text.isascii():
        raise ResultsError("rows must be ASCII (JSON fields are written with escapes)")
    return text


# --------------------------------------------------------------------------- appending


def _read_header(path: Path) -> str | None:
    """The first line of ``path`` with its newline, or None when the file is empty."""
    with path.open("rb") as handle:
        first = handle.readline(len(HEADER_LINE) * 4)
    return first.decode("ascii", errors="replace") if first else None


def check_appendable(path: str | os.PathLike[str]) -> Path:
    """Raise :class:`ResultsError` unless rows could be appended to ``path``; touches nothing.

    An existing file must be a writable regular file with the results header; a new
    one needs a writable directory (or a creatable chain of them).
    """
    path = Path(path)
    if path.suffix == ".gz":
        raise ResultsError(
            f"cannot append to the compressed results file {path}; gunzip it first or pass "
            "another --results path"
        )
    if path.exists():
        if not path.is_file():
            raise ResultsError(f"results path {path} is not a regular file")
        if not os.access(path, os.R_OK | os.W_OK):
            raise ResultsError(f"results file {path} is not readable and writable")
        header = _read_header(path)
        if header is not None and header != HEADER_LINE:
            raise ResultsError(
                f"{path} has a different header (not the irl_bench results schema of "
                f"{len(RESULT_COLUMNS)} columns starting {RESULT_COLUMNS[:3]}); refusing to "
                "append; pass another --results path"
            )
        return path
    parent = path.parent
    while not parent.exists():
        if parent == parent.parent:
            break
        parent = parent.parent
    if not parent.is_dir():
        raise ResultsError(f"cannot create {path}: {parent} is not a directory")
    if not os.access(parent, os.W_OK | os.X_OK):
        raise ResultsError(f"cannot create {path}: directory {parent} is not writable")
    return path


def _create_with_header(path: Path) -> None:
    """Give ``path`` the header atomically unless it exists already (a race is fine)."""
    path.parent.mkdir(parents=True, exist_ok=True)
    fd, tmp = tempfile.mkstemp(prefix=f".{path.name}.", suffix=".tmp", dir=path.parent)
    try:
        # mkstemp makes the file private (0600); give it the usual mode for the umask.
        umask = os.umask(0)
        os.umask(umask)
        os.fchmod(fd, 0o666 & ~umask)
        os.write(fd, HEADER_LINE.encode("ascii"))
        os.fsync(fd)
        os.close(fd)
        fd = -1
        with contextlib.suppress(FileExistsError):
            os.link(tmp, path)
    finally:
        if fd >= 0:
            os.close(fd)
        os.unlink(tmp)


def _write_all(fd: int, data: bytes) -> None:
    view = memoryview(data)
    while view:
        written = os.write(fd, view)
        view = view[written:]


def append_rows(path: str | os.PathLike[str], rows: Sequence[Mapping[str, Any]]) -> int:
    """Append ``rows`` to the results file ``path`` (created with its header when new)
    and return the number written.  See the module docstring for the guarantees."""
    text = format_rows(rows)  # every check before the file is touched
    path = Path(path)
    if not path.exists():
        _create_with_header(path)
    check_appendable(path)
    fd = os.open(path, os.O_WRONLY | os.O_APPEND)
    try:
        fcntl.flock(fd, fcntl.LOCK_EX)
        size = os.fstat(fd).st_size
        prefix = ""
        if size == 0:
            prefix = HEADER_LINE  # an empty file someone created
        else:
            with path.open("rb") as handle:
                header = handle.readline(len(HEADER_LINE) * 4).decode("ascii", "replace")
                handle.seek(size - 1)
                last = handle.read(1)
            if header != HEADER_LINE:
                raise ResultsError(f"{path} has a different header; refusing to append")
            if last != b"\n":
                prefix = TORN_MARK
        if text or prefix:
            _write_all(fd, (prefix + text).encode("ascii"))
            os.fsync(fd)
    finally:
        os.close(fd)  # also releases the lock
    return len(rows)


# --------------------------------------------------------------------------- reading


def _valid_lines(path: Path) -> Iterator[str]:
    raw = path.read_bytes()
    if path.suffix == ".gz":  # a finished results file, compressed for the repository
        try:
            raw = gzip.decompress(raw)
        except (OSError, EOFError) as error:
            raise ResultsError(f"{path} is not a readable gzip file ({error})") from None
    data = raw.decode("ascii", errors="replace")
    if not data:
        return
    lines = data.split("\n")
    # The piece after the last newline is "" or an unterminated fragment: ignored.
    lines.pop()
    if not lines or lines[0] + "\n" != HEADER_LINE:
        raise ResultsError(
            f"{path} does not start with the irl_bench results header; is it a results file?"
        )
    for number, line in enumerate(lines[1:], start=2):
        if line.endswith(TORN_MARK[:-1]):
            continue  # a fragment left by a killed writer, terminated by the next append
        try:
            fields = next(csv.reader([line], strict=True))
        except (csv.Error, StopIteration) as error:
            raise ResultsError(f"{path}, line {number}: malformed row ({error})") from None
        if len(fields) != len(RESULT_COLUMNS) or not _TIMESTAMP.fullmatch(fields[-1]):
            raise ResultsError(
                f"{path}, line {number}: malformed row ({len(fields)} fields, expected "
                f"{len(RESULT_COLUMNS)})"
            )
        yield line


def read_results(path: str | os.PathLike[str]) -> pd.DataFrame:
    """All complete rows of a results file as a DataFrame with the schema's columns.

    Integer columns are int64, float columns float64 (exactly as written), the others
    strings (``""`` stays ``""``).  A torn final line is ignored; any other malformed
    line raises :class:`ResultsError`.  A missing or empty file gives no rows.
    """
    path = Path(path)
    lines = list(_valid_lines(path)) if path.exists() else []
    text = HEADER_LINE + "".join(line + "\n" for line in lines)
    # Everything is read as text and converted here: Python's float() is exact.
    frame = pd.read_csv(io.StringIO(text), dtype=str, keep_default_na=False)
    for column in FLOAT_COLUMNS:
        frame[column] = np.array(
            [float(x) if x else float("nan") for x in frame[column]], dtype=np.float64
        )
    for column in INT_COLUMNS:
        values = frame[column].astype(str)
        missing = values == ""
        numbers = pd.to_numeric(values.where(~missing, None))
        frame[column] = numbers.astype("Int64" if missing.any() else "int64")
    return frame[list(RESULT_COLUMNS)]


def parse_json_column(frame: pd.DataFrame, column: str) -> list[Any]:
    """The decoded JSON of ``column`` (theta, reward or config) for every row."""
    return [json.loads(text) if text else None for text in frame[column]]
