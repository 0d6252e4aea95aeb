"""The results CSV: exact round trip, refusal of a foreign header, torn lines of killed writers."""

from __future__ import annotations

import json
import os
import re
import shutil
import signal
import subprocess
import sys
import textwrap
import time
from pathlib import Path
from typing import Any

import numpy as np
import pytest

import irl_bench
from irl_bench.results import (
    HEADER_LINE,
    RESULT_COLUMNS,
    TORN_MARK,
    ResultsError,
    append_rows,
    check_appendable,
    format_rows,
    git_sha,
    read_results,
    timestamp,
)

COLUMNS_IN_ORDER = (
    "schema_version, run_id, env_id, layout_seed, data_policy, n_demos, sigma2, omega, mu0, "
    "data_settings, seed, trial, algo, "
    "paper_total, expected_return, normalized_return, regret, policy_agreement, epic, "
    "reward_corr, fit_seconds, env_steps, ppo_steps, ppo_return, ppo_normalized_return, "
    "theta, reward, policy, config, irl_bench_version, git_sha, timestamp"
)


def make_row(trial: int, rng: np.random.Generator, n_states: int = 256) -> dict[str, Any]:
    metrics = rng.standard_normal(8) * 10.0 ** rng.integers(-300, 300, size=8)
    return {
        "run_id": "Grid16-seed140-test",
        "env_id": "irl_bench/Grid16-seed140-v0",
        "layout_seed": 140,
        "data_policy": "myopic",
        "n_demos": 100,
        "sigma2": 0.1,
        "omega": 0.01,
        "mu0": -0.0,
        "data_settings": json.dumps(
            {
                "policy": "myopic",
                "n_demos": 100,
                "horizon": 20,
                "sigma2": 0.1,
                "omega": 0.01,
                "mu0": -0.0,
            }
        ),
        "seed": 7,
        "trial": trial,
        "algo": "meirl-em",
        "paper_total": float(metrics[0]),
        "expected_return": 0.1 + 0.2,
        "normalized_return": float(metrics[1]),
        "regret": float(metrics[2]),
        "policy_agreement": 1 / 3,
        "epic": float(metrics[3]),
        "reward_corr": float("nan"),
        "fit_seconds": 5e-324,
        "theta": json.dumps(rng.standard_normal(9).tolist()),
        "reward": json.dumps(rng.standard_normal(n_states).tolist()),
        "config": json.dumps({"algo": {"log_z": "importance"}, "note": 'quotes " and, commas'}),
        "irl_bench_version": "0.1.0",
        "git_sha": "",
        "timestamp": timestamp(),
    }


def test_the_columns_in_file_order() -> None:
    assert RESULT_COLUMNS == tuple(c.strip() for c in COLUMNS_IN_ORDER.split(","))
    assert HEADER_LINE == ",".join(RESULT_COLUMNS) + "\n"


def test_round_trip_is_exact(tmp_path: Path, rng) -> None:
    path = tmp_path / "deep" / "dir" / "runs.csv"
    rows = [make_row(j, rng) for j in range(3)]
    assert append_rows(path, rows[:2]) == 2
    append_rows(path, rows[2:])
    frame = read_results(path)
    assert list(frame.columns) == list(RESULT_COLUMNS)
    assert len(frame) == 3
    for j, row in enumerate(rows):
        for column, value in row.items():
            got = frame[column].iloc[j]
            if isinstance(value, float) and np.isnan(value):
                assert np.isnan(got)
            else:
                assert got == value, column
                if isinstance(value, float):
                    assert np.float64(got).tobytes() == np.float64(value).tobytes()  # -0.0
    assert frame["trial"].dtype == np.int64 and frame["sigma2"].dtype == np.float64
    assert path.read_text().count(HEADER_LINE) == 1


def test_mismatched_header_is_refused_byte_identical(tmp_path: Path, rng) -> None:
    path = tmp_path / "runs.csv"
    other = ",".join(RESULT_COLUMNS[:-1]) + "\nsome,old,row\n"
    path.write_text(other)
    before = path.read_bytes()
    with pytest.raises(ResultsError, match="different header"):
        append_rows(path, [make_row(0, rng)])
    with pytest.raises(ResultsError, match="different header"):
        check_appendable(path)
    assert path.read_bytes() == before


def test_bad_rows_leave_the_file_untouched(tmp_path: Path, rng) -> None:
    path = tmp_path / "runs.csv"
    append_rows(path, [make_row(0, rng)])
    before = path.read_bytes()
    row = make_row(1, rng)
    del row["epic"]
    with pytest.raises(ResultsError, match="missing \\['epic'\\]"):
        append_rows(path, [make_row(2, rng), row])
    bad = make_row(3, rng)
    bad["config"] = "line\nbreak"
    with pytest.raises(ResultsError, match="line break"):
        append_rows(path, [bad])
    bad = make_row(4, rng)
    bad["trial"] = 1.5
    with pytest.raises(ResultsError, match="integer"):
        format_rows([bad])
    assert path.read_bytes() == before


def test_appendable_checks(tmp_path: Path) -> None:
    blocker = tmp_path / "file.txt"
    blocker.write_text("x")
    with pytest.raises(ResultsError, match="not a directory"):
        check_appendable(blocker / "runs.csv")
    with pytest.raises(ResultsError, match="not a regular file"):
        check_appendable(tmp_path)
    assert check_appendable(tmp_path / "new" / "runs.csv") == tmp_path / "new" / "runs.csv"
    assert not (tmp_path / "new").exists()


def test_malformed_middle_line_is_an_error(tmp_path: Path, rng) -> None:
    path = tmp_path / "runs.csv"
    append_rows(path, [make_row(0, rng)])
    with path.open("a") as handle:
        handle.write("hand,edited,line\n")
    append_rows(path, [make_row(1, rng)])
    with pytest.raises(ResultsError, match="line 3: malformed"):
        read_results(path)


def test_git_sha_of_this_checkout() -> None:
    """In a git checkout (irl_bench's files tracked) the sha is HEAD's, else the recorded one."""
    if shutil.which("git") is None:
        pytest.skip("git is not installed")
    package = Path(irl_bench.__file__).resolve().parent

    def git(*args: str) -> subprocess.CompletedProcess[str]:
        return subprocess.run(["git", "-C", str(package), *args], capture_output=True, text=True)

    if git("ls-files", "--error-unmatch", "__init__.py").returncode != 0:
        # An installed copy, not a checkout: the commit recorded at build time, if any.
        from irl_bench.results.provenance import recorded_commit

        assert git_sha() == (recorded_commit() or ("",))[0]
        return
    head = git("rev-parse", "HEAD")
    assert head.returncode == 0, head.stderr
    assert re.fullmatch(r"[0-9a-f]{40}", head.stdout.strip())
    assert git_sha() == head.stdout.strip()


# --------------------------------------------------------------------------- killed writers

_WRITER = textwrap.dedent(
    """
    import os, sys, time
    import numpy as np
    sys.path.insert(0, {tests!r})
    from test_store import make_row
    from irl_bench.results import append_rows, format_rows
    path, mode = sys.argv[1], sys.argv[2]
    rng = np.random.default_rng(1)
    if mode == "torn":
        append_rows(path, [make_row(0, rng), make_row(1, rng)])
        line = format_rows([make_row(2, rng)])
        cut = int(sys.argv[3])
        fd = os.open(path, os.O_WRONLY | os.O_APPEND)
        os.write(fd, line[: cut if cut > 0 else len(line) + cut].encode())
        print("ready", flush=True)
        time.sleep(60)
    else:
        print("ready", flush=True)
        j = 0
        while True:
            append_rows(path, [make_row(j + k, rng) for k in range(20)])
            j += 20
    """
)


def _kill_writer(path: Path, *args: str, delay: float = 0.0) -> None:
    script = _WRITER.format(tests=str(Path(__file__).parent))
    proc = subprocess.Popen(
        [sys.executable, "-c", script, str(path), *args], stdout=subprocess.PIPE, text=True
    )
    assert proc.stdout is not None and proc.stdout.readline().strip() == "ready"
    time.sleep(delay)
    os.kill(proc.pid, signal.SIGKILL)
    proc.wait(timeout=30)
    assert proc.returncode == -signal.SIGKILL


@pytest.mark.parametrize("cut", [300, -1], ids=["mid-row", "all-but-newline"])
@pytest.mark.slow  # over a second: the default suite stays under 90 s
def test_torn_final_line_of_a_killed_writer(tmp_path: Path, rng, cut: int) -> None:
    path = tmp_path / "runs.csv"
    _kill_writer(path, "torn", str(cut))
    assert not path.read_bytes().endswith(b"\n")
    frame = read_results(path)
    assert list(frame["trial"]) == [0, 1]
    # The next append terminates the fragment with the mark; the fragment never
    # becomes a row, even when it held a complete row without its newline.
    append_rows(path, [make_row(9, rng)])
    data = path.read_text()
    assert TORN_MARK in data and data.endswith("\n")
    assert list(read_results(path)["trial"]) == [0, 1, 9]


@pytest.mark.slow
def test_writer_killed_at_a_random_moment(tmp_path: Path, rng) -> None:
    path = tmp_path / "runs.csv"
    _kill_writer(path, "loop", delay=1.0)
    frame = read_results(path)
    assert len(frame) > 0
    assert list(frame["trial"]) == list(range(len(frame)))
    assert all(len(json.loads(r)) == 256 for r in frame["reward"])
    append_rows(path, [make_row(10**6, rng)])
    assert read_results(path)["trial"].iloc[-1] == 10**6


def test_new_file_gets_the_umask_mode_not_a_private_one(tmp_path: Path, rng) -> None:
    path = tmp_path / "runs.csv"
    old = os.umask(0o022)
    try:
        append_rows(path, [make_row(0, rng)])
    finally:
        os.umask(old)
    assert path.stat().st_mode & 0o777 == 0o644


def test_gzipped_results_read_like_the_plain_file_and_refuse_appends(tmp_path: Path, rng) -> None:
    import gzip

    plain = tmp_path / "runs.csv"
    append_rows(plain, [make_row(j, rng) for j in range(4)])
    packed = tmp_path / "runs.csv.gz"
    packed.write_bytes(gzip.compress(plain.read_bytes()))
    a, b = read_results(plain), read_results(packed)
    assert a.equals(b) and len(b) == 4
    before = packed.read_bytes()
    with pytest.raises(ResultsError, match="compressed"):
        append_rows(packed, [make_row(9, rng)])
    assert packed.read_bytes() == before
    (tmp_path / "bad.csv.gz").write_bytes(b"not gzip at all")
    with pytest.raises(ResultsError, match="gzip"):
        read_results(tmp_path / "bad.csv.gz")
