"""The versioned results schema: old files stay readable, appends to them are refused with
the way out, ``results upgrade`` converts them, and the writer bounds every value to what
reads back exactly, all or nothing."""

from __future__ import annotations

import csv
import errno
import gzip
import json
import os
import subprocess
import sys
from pathlib import Path
from typing import Any

import numpy as np
import pytest

from irl_bench.envs import make_mdp
from irl_bench.results import (
    HEADER_LINE,
    SCHEMA_VERSION,
    V1_COLUMNS,
    ResultsError,
    append_rows,
    check_appendable,
    current_schema,
    read_results,
    row_rewards,
    upgrade_results,
)
from tests.results.conftest import V1_SAMPLE, cli, v2_rows


def v1_text_rows() -> list[dict[str, str]]:
    with V1_SAMPLE.open(newline="") as handle:
        return list(csv.DictReader(handle))


# --------------------------------------------------------------------------- version 1


def test_the_first_wave_header_is_version_1() -> None:
    assert V1_SAMPLE.read_text().splitlines()[0].split(",") == list(V1_COLUMNS)
    assert current_schema().version_of_header(V1_COLUMNS) == 1
    assert current_schema().names_of(SCHEMA_VERSION)[0] == "schema_version"
    assert HEADER_LINE.rstrip("\n").split(",")[-1] == "timestamp"  # the torn-line sentinel


def test_a_version_1_file_reads_by_name_with_every_current_column() -> None:
    frame = read_results(V1_SAMPLE)
    text = v1_text_rows()
    assert list(frame.columns) == list(current_schema().names)
    assert len(frame) == len(text) == 12
    assert (frame["schema_version"] == 1).all()
    assert (frame["data_settings"] == "").all()  # a column version 1 did not have
    for row, (_, got) in zip(text, frame.iterrows(), strict=True):
        for column in V1_COLUMNS:
            kind = current_schema().kind(column)
            if kind == "float":
                assert np.float64(got[column]).tobytes() == np.float64(float(row[column])).tobytes()
            elif kind == "int":
                assert got[column] == int(row[column])
            else:
                assert got[column] == row[column]
    # The stored rewards of version 1 are what row_rewards gives.
    expected = np.array([json.loads(r["reward"]) for r in text])
    np.testing.assert_array_equal(row_rewards(frame), expected)


@pytest.mark.slow  # over a second: the default suite stays under 90 s
def test_appending_to_a_version_1_file_is_refused_with_the_way_out(tmp_path: Path) -> None:
    old = tmp_path / "old.csv"
    old.write_bytes(V1_SAMPLE.read_bytes())
    before = old.read_bytes()
    for attempt in (lambda: check_appendable(old), lambda: append_rows(old, v2_rows(1))):
        with pytest.raises(ResultsError, match=r"schema version 1.*irl-bench results upgrade"):
            attempt()
    assert old.read_bytes() == before
    # The run command says the same in one line, exit 2, file untouched.
    proc = cli("run", "--algo", "meirl-det", "--env", "Grid16-seed140", "--results", str(old))
    assert proc.returncode == 2 and "results upgrade" in proc.stderr
    assert "Traceback" not in proc.stderr and old.read_bytes() == before


# --------------------------------------------------------------------------- upgrade


def test_upgrade_keeps_every_value_and_stores_linear_rewards_as_theta(tmp_path: Path) -> None:
    new = tmp_path / "new.csv"
    before = V1_SAMPLE.read_bytes()
    report = upgrade_results(V1_SAMPLE, new)
    assert V1_SAMPLE.read_bytes() == before
    assert report.rows == 12 and report.from_versions == (1,) and report.recomputed == {}
    assert report.compacted == 12 and report.bytes_after < report.bytes_before / 3
    old_frame, new_frame = read_results(V1_SAMPLE), read_results(new)
    assert (new_frame["schema_version"] == SCHEMA_VERSION).all()
    assert (new_frame["reward"] == "").all()
    np.testing.assert_array_equal(row_rewards(new_frame), row_rewards(old_frame))
    for column in V1_COLUMNS:
        if column != "reward":
            assert new_frame[column].tolist() == old_frame[column].tolist(), column
    settings = [json.loads(s) for s in new_frame["data_settings"]]
    assert settings[0] == {
        "policy": "myopic",
        "n_demos": 100,
        "horizon": 20,
        "sigma2": 0.1,
        "omega": 0.01,
        "mu0": 0.0,
    }
    # The upgraded file takes new rows.
    assert append_rows(new, v2_rows(1)) == 1


def test_upgrade_refuses_to_overwrite_and_compresses_deterministically(tmp_path: Path) -> None:
    a, b = tmp_path / "a.csv.gz", tmp_path / "b.csv.gz"
    upgrade_results(V1_SAMPLE, a)
    upgrade_results(V1_SAMPLE, b)
    assert a.read_bytes() == b.read_bytes()
    assert gzip.decompress(a.read_bytes()).decode().startswith(HEADER_LINE)
    with pytest.raises(ResultsError, match="exists"):
        upgrade_results(V1_SAMPLE, a)
    with pytest.raises(ResultsError, match="does not exist"):
        upgrade_results(tmp_path / "missing.csv", tmp_path / "c.csv")


@pytest.mark.slow
def test_upgrade_command(tmp_path: Path) -> None:
    new = tmp_path / "v2.csv"
    proc = cli("results", "upgrade", str(V1_SAMPLE), str(new))
    assert proc.returncode == 0, proc.stderr
    assert "wrote 12 rows" in proc.stdout and new.is_file()
    again = cli("results", "upgrade", str(V1_SAMPLE), str(new))
    assert again.returncode == 2 and "exists" in again.stderr and "Traceback" not in again.stderr
    info = cli("results", "info", str(new))
    assert info.returncode == 0 and f"schema version {SCHEMA_VERSION}" in info.stdout


def test_a_reward_that_is_not_features_at_theta_is_kept(tmp_path: Path) -> None:
    rows = v2_rows(2)
    features = make_mdp(rows[0]["env_id"]).features
    reward = features @ np.array(json.loads(rows[0]["theta"]))
    reward[7] += 1e-12  # no longer features @ theta bit for bit
    rows[0]["reward"] = json.dumps(reward.tolist())
    old = tmp_path / "old.csv"
    append_rows(old, rows)
    new = tmp_path / "new.csv"
    report = upgrade_results(old, new)
    assert report.compacted == 1
    frame = read_results(new)
    assert frame["reward"].iloc[0] != "" and frame["reward"].iloc[1] == ""
    np.testing.assert_array_equal(row_rewards(frame)[0], reward)


# --------------------------------------------------------------------------- values


def test_integers_are_bounded_to_what_reads_back(tmp_path: Path) -> None:
    path = tmp_path / "runs.csv"
    row = v2_rows(1)[0]
    append_rows(path, [dict(row, seed=2**63 - 1)])
    assert read_results(path)["seed"].iloc[0] == 2**63 - 1
    before = path.read_bytes()
    for seed in (2**63, 2**64 - 1, 2**64, -(2**63) - 1):
        with pytest.raises(ResultsError, match="seed holds 64-bit signed integers"):
            append_rows(path, [dict(row, seed=seed, trial=5)])
    assert path.read_bytes() == before


@pytest.mark.parametrize(
    ("column", "value", "message"),
    [
        ("seed", str(2**64), "column seed: not a valid int"),
        ("trial", "1.5", "column trial: not a valid int"),
        ("epic", "0.1.2", "column epic: not a valid float"),
        ("n_demos", "1e3", "column n_demos: not a valid int"),
    ],
)
def test_a_corrupt_value_names_file_line_and_column(
    tmp_path: Path, column: str, value: str, message: str
) -> None:
    path = tmp_path / "runs.csv"
    append_rows(path, v2_rows(2))
    lines = path.read_text().splitlines(keepends=True)
    names = HEADER_LINE.rstrip("\n").split(",")
    fields = next(csv.reader([lines[2]]))
    fields[names.index(column)] = value
    with path.open("w", newline="") as handle:
        handle.write(lines[0] + lines[1])
        csv.writer(handle, lineterminator="\n").writerow(fields)
    with pytest.raises(ResultsError, match=f"runs.csv, line 3, {message}"):
        read_results(path)


def test_a_truncated_gzip_is_a_results_error(tmp_path: Path) -> None:
    path = tmp_path / "runs.csv.gz"
    packed = gzip.compress(V1_SAMPLE.read_bytes())
    path.write_bytes(packed[: len(packed) // 2])
    with pytest.raises(ResultsError, match="not a readable gzip file"):
        read_results(path)
    corrupt = bytearray(packed)
    corrupt[len(corrupt) // 2] ^= 0xFF
    path.write_bytes(bytes(corrupt))
    with pytest.raises(ResultsError, match="not a readable gzip file"):
        read_results(path)


# --------------------------------------------------------------------------- writing


def test_a_failed_write_leaves_no_part_of_the_batch(
    tmp_path: Path, monkeypatch: pytest.MonkeyPatch
) -> None:
    path = tmp_path / "runs.csv"
    append_rows(path, v2_rows(1))
    before = path.read_bytes()
    real_write = os.write
    calls = {"n": 0}

    def full_disk(fd: int, data: Any) -> int:
        calls["n"] += 1
        if calls["n"] == 1:
            return real_write(fd, bytes(data)[:500])  # part of the batch reaches the disk
        raise OSError(errno.ENOSPC, "No space left on device")

    monkeypatch.setattr(os, "write", full_disk)
    rows = [dict(r, trial=10 + i) for i, r in enumerate(v2_rows(3))]
    with pytest.raises(ResultsError, match="No space left on device; the file is unchanged"):
        append_rows(path, rows)
    monkeypatch.undo()
    assert calls["n"] == 2
    assert path.read_bytes() == before
    assert append_rows(path, rows) == 3  # and nothing is duplicated afterwards
    assert len(read_results(path)) == 4


@pytest.mark.slow  # over a second: the default suite stays under 90 s
def test_skip_present_writes_each_key_once(tmp_path: Path) -> None:
    path = tmp_path / "runs.csv"
    rows = v2_rows(3)
    assert append_rows(path, rows[:2], skip_present=True) == 2
    assert append_rows(path, rows, skip_present=True) == 1
    assert append_rows(path, rows, skip_present=True) == 0
    # Another process appends meanwhile: the incremental index sees its rows.
    extra = dict(rows[0], trial=19)
    script = (
        "import json, sys; from irl_bench.results import append_rows; "
        f"append_rows({str(path)!r}, [json.loads(sys.stdin.read())])"
    )
    subprocess.run(
        [sys.executable, "-c", script], input=json.dumps(extra, default=int), text=True, check=True
    )
    assert append_rows(path, [extra], skip_present=True) == 0
    frame = read_results(path)
    assert len(frame) == 4 and not frame.duplicated(["run_id", "trial", "algo"]).any()


@pytest.mark.slow
def test_concurrent_writers_with_skip_present_never_duplicate(tmp_path: Path) -> None:
    path = tmp_path / "runs.csv"
    # 40 keys: the 20 trials (config run.trials) of two estimators.
    first, _, other = v2_rows(3)
    rows = [dict(r, trial=t) for r in (first, other) for t in range(20)]
    (tmp_path / "rows.json").write_text(json.dumps(rows, default=int))
    script = (
        "import json, sys; from irl_bench.results import append_rows\n"
        f"rows = json.load(open({str(tmp_path / 'rows.json')!r}))\n"
        "for k in range(0, len(rows), 4):\n"
        f"    append_rows({str(path)!r}, rows[k:k + 8], skip_present=True)\n"
    )
    procs = [subprocess.Popen([sys.executable, "-c", script]) for _ in range(3)]
    assert all(p.wait(timeout=120) == 0 for p in procs)
    frame = read_results(path)
    keys = sorted(zip(frame["algo"], frame["trial"], strict=True))
    assert keys == sorted((r["algo"], r["trial"]) for r in rows)
