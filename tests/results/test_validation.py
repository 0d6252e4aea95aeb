"""A results file is checked when it is read: every structured column (JSON of the type
and length the schema states), ``trial`` in range, and the file itself (binary data or
another CSV are not results).  Every command that reads results refuses a broken file
with one line (exit 2) and writes nothing."""

from __future__ import annotations

import csv
import gzip
import io
import json
import os
import shutil
import subprocess
import sys
from pathlib import Path

import numpy as np
import pytest

from irl_bench.cli.parser import main as cli_main
from irl_bench.results import (
    ResultsError,
    read_results,
    row_config,
    row_data_settings,
    row_reward_list,
    row_theta,
)

ROOT = Path(__file__).resolve().parents[2]
GARNET = ROOT / "leaderboard" / "runs" / "garnet.csv.gz"
V1_SAMPLE = ROOT / "tests" / "data" / "results_v1_sample.csv"


def garnet_rows(n: int = 40) -> tuple[list[str], list[list[str]]]:
    """The header and the first ``n`` rows of the committed Garnet sweep (schema 2; the
    first rows store theta, the deep-maxent ones their reward)."""
    text = gzip.decompress(GARNET.read_bytes()).decode("ascii")
    header, *rows = list(csv.reader(io.StringIO(text)))
    return header, rows[:n]


def write(path: Path, header: list[str], rows: list[list[str]]) -> Path:
    buffer = io.StringIO()
    csv.writer(buffer, lineterminator="\n").writerows([header, *rows])
    path.write_text(buffer.getvalue(), encoding="ascii")
    return path


def with_cell(path: Path, column: str, value: str, line: int = 3) -> Path:
    """The Garnet sample with the cell of ``column`` on file line ``line`` replaced."""
    header, rows = garnet_rows()
    rows[line - 2][header.index(column)] = value
    return write(path, header, rows)


def settings(**change: object) -> str:
    """The sample row's ``data_settings`` with ``change`` (None removes a key)."""
    header, rows = garnet_rows(1)
    base = json.loads(rows[0][header.index("data_settings")])
    base.update(change)
    return json.dumps({k: v for k, v in base.items() if v is not None})


BROKEN = [
    ("reward", "[1,2", "not valid JSON"),
    ("reward", "[1.0, 2.0]", "must hold 100 numbers"),
    ("reward", '{"a": 1}', "must be a JSON list"),
    ("reward", '{"float32": [1.0]}', "must hold 100 numbers"),
    ("theta", "[1,2]", "must hold 10 numbers"),
    ("theta", "not json", "not valid JSON"),
    ("theta", "[NaN,0,0,0,0,0,0,0,0,0]", "finite"),
    ("theta", "[Infinity,0,0,0,0,0,0,0,0,0]", "finite"),
    ("theta", '["1",0,0,0,0,0,0,0,0,0]', "numbers only"),
    ("theta", "[true,0,0,0,0,0,0,0,0,0]", "numbers only"),
    ("config", "[1]", "must be a JSON object"),
    ("config", "{", "not valid JSON"),
    ("data_settings", "{", "not valid JSON"),
    ("data_settings", '"myopic"', "must be a JSON object"),
    ("data_settings", settings(horizon=None), "missing ['horizon']"),
    ("data_settings", settings(extra=1), "unexpected ['extra']"),
    ("data_settings", settings(n_demos="x"), "n_demos must be a number"),
    ("data_settings", settings(horizon=0), "horizon"),
    ("data_settings", settings(policy="greedy"), "policy must be one of"),
    ("data_settings", settings(policy="boltzmann"), "the column data_policy says 'myopic'"),
    ("data_settings", settings(sigma2=0.5), "the column sigma2 says 0.1"),
    ("data_settings", "", "is empty"),
    ("trial", "-5", "must be an integer >= 0"),
    ("trial", "5", "must lie in [0, 5)"),
    ("env_id", "irl_bench/Nowhere-seed0-v0", "cannot build the environment"),
]


@pytest.mark.parametrize(
    ("column", "value", "says"), BROKEN, ids=[f"{c}={v}" for c, v, _ in BROKEN]
)
@pytest.mark.slow  # over a second: the default suite stays under 90 s
def test_a_broken_structured_cell_is_refused_naming_file_line_and_column(
    tmp_path: Path, column: str, value: str, says: str
) -> None:
    path = with_cell(tmp_path / "runs.csv", column, value)
    with pytest.raises(ResultsError) as caught:
        read_results(path)
    message = str(caught.value)
    assert message.startswith(f"{path}, line 3, column {column}: "), message
    assert says in message, message
    assert "\n" not in message


def test_a_row_without_reward_and_theta_is_refused(tmp_path: Path) -> None:
    path = with_cell(tmp_path / "runs.csv", "theta", "[]")  # this row stores theta alone
    with pytest.raises(ResultsError, match="line 3, column reward: .*needs one of them"):
        read_results(path)


def test_the_committed_rows_and_the_first_wave_sample_pass() -> None:
    assert len(read_results(GARNET)) == 3600  # 60 cells x 12 estimators x 5 trials
    assert len(read_results(V1_SAMPLE)) == 12  # schema 1: no data_settings column


def test_data_from_outside_irl_bench_has_no_expert_settings(tmp_path: Path) -> None:
    # A --demos file without an expert model: sigma2, omega, mu0 empty, so are the keys.
    header, rows = garnet_rows(1)
    for name in ("sigma2", "omega", "mu0"):
        rows[0][header.index(name)] = ""
    rows[0][header.index("data_policy")] = "unknown"
    rows[0][header.index("data_settings")] = settings(
        policy="unknown", sigma2=None, omega=None, mu0=None
    )
    assert len(read_results(write(tmp_path / "runs.csv", header, rows))) == 1
    rows[0][header.index("data_settings")] = settings(policy="unknown")
    with pytest.raises(ResultsError, match="unexpected"):
        read_results(write(tmp_path / "more.csv", header, rows))


@pytest.mark.parametrize(
    "content",
    [bytes(range(256)) * 4, b"\x89PNG\r\n\x1a\n" + bytes(100), b"just some text"],
    ids=["binary", "png", "no-newline"],
)
def test_a_file_that_is_not_a_results_file_is_refused(tmp_path: Path, content: bytes) -> None:
    path = tmp_path / "runs.csv"
    path.write_bytes(content)
    with pytest.raises(ResultsError, match="not a results file|is it a results file"):
        read_results(path)


def test_an_empty_file_and_a_bare_header_still_read_as_no_rows(tmp_path: Path) -> None:
    header, _ = garnet_rows(0)
    empty = tmp_path / "empty.csv"
    empty.write_bytes(b"")
    assert read_results(empty).empty
    assert read_results(write(tmp_path / "header.csv", header, [])).empty
    # A header torn by a killed writer (a prefix of the header) holds no rows either.
    torn = tmp_path / "torn.csv"
    torn.write_text(",".join(header)[:30], encoding="ascii")
    assert read_results(torn).empty


def test_structured_values_for_python_users_and_the_text_columns_unchanged() -> None:
    frame = read_results(GARNET)
    linear = frame.iloc[0]
    assert isinstance(linear["theta"], str)  # the frame keeps the JSON as written
    theta = row_theta(linear)
    assert theta.dtype == np.float64 and theta.shape == (10,)
    assert row_reward_list(linear) is None  # stored as theta alone
    deep = frame[frame["algo"] == "deep-maxent"].iloc[0]
    assert row_theta(deep).shape == (0,) and row_reward_list(deep).shape == (100,)
    config = row_config(linear)
    assert config["run"]["trials"] == 5 and len(config["run"]["start_states"]) > 0
    assert row_data_settings(linear) == json.loads(linear["data_settings"])
    v1 = read_results(V1_SAMPLE).iloc[0]
    assert row_data_settings(v1) == {  # rebuilt from the columns of schema 1
        "policy": "myopic",
        "n_demos": 100,
        "horizon": 20,
        "sigma2": 0.1,
        "omega": 0.01,
        "mu0": 0.0,
    }


# --------------------------------------------------------------------------- every reader


def _refused(code: int, err: str, path: Path) -> None:
    assert code == 2
    lines = err.strip().splitlines()
    assert len(lines) == 1 and "Traceback" not in err, err
    assert str(path) in lines[0]


@pytest.fixture(params=["reward", "binary"])
def broken(request: pytest.FixtureRequest, tmp_path: Path) -> Path:
    if request.param == "reward":
        return with_cell(tmp_path / "broken.csv", "reward", "[1,2")
    path = tmp_path / "broken.csv"
    path.write_bytes(bytes(range(256)) * 4)
    return path


def test_results_info_refuses(broken: Path, capsys: pytest.CaptureFixture[str]) -> None:
    code = cli_main(["results", "info", str(broken)])
    _refused(code, capsys.readouterr().err, broken)


def test_results_upgrade_refuses_and_writes_nothing(
    broken: Path, tmp_path: Path, capsys: pytest.CaptureFixture[str]
) -> None:
    new = tmp_path / "new.csv"
    code = cli_main(["results", "upgrade", str(broken), str(new)])
    _refused(code, capsys.readouterr().err, broken)
    assert not new.exists()


def test_results_verify_refuses(broken: Path, capsys: pytest.CaptureFixture[str]) -> None:
    code = cli_main(["results", "verify", str(broken), "--workers", "1"])
    _refused(code, capsys.readouterr().err, broken)


def test_leaderboard_refuses_and_writes_nothing(
    broken: Path, tmp_path: Path, capsys: pytest.CaptureFixture[str]
) -> None:
    out = tmp_path / "board"
    code = cli_main(["leaderboard", "--results", str(broken), "--out", str(out), "--no-plots"])
    _refused(code, capsys.readouterr().err, broken)
    assert not out.exists()


def test_sweep_resume_refuses_and_writes_nothing(
    tmp_path: Path, capsys: pytest.CaptureFixture[str]
) -> None:
    # A file with the current header (so the sweep may append) and a corrupt row.
    broken = with_cell(tmp_path / "broken.csv", "reward", "[1,2")
    before = broken.read_bytes()
    code = cli_main(["sweep", "smoke", "--results", str(broken), "--workers", "1"])
    _refused(code, capsys.readouterr().err, broken)
    assert broken.read_bytes() == before


def test_run_resume_refuses_and_writes_nothing(
    tmp_path: Path, capsys: pytest.CaptureFixture[str]
) -> None:
    broken = with_cell(tmp_path / "broken.csv", "theta", "[1,2]")
    before = broken.read_bytes()
    argv = ["run", "--env", "Garnet-seed0", "--algo", "meirl-det", "--trials", "1", "--n", "5"]
    code = cli_main([*argv, "--results", str(broken)])
    _refused(code, capsys.readouterr().err, broken)
    assert broken.read_bytes() == before


def _without_file_permissions() -> list[str]:
    """A command prefix under which this process is held to file permissions: none for a
    normal user; for root, ``setpriv`` without the capabilities that bypass them."""
    if os.geteuid() != 0:
        return []
    setpriv = shutil.which("setpriv")
    if setpriv is None:
        pytest.skip("running as root without setpriv: permissions cannot be enforced")
    caps = "-dac_override,-dac_read_search"
    return [setpriv, f"--bounding-set={caps}", f"--inh-caps={caps}"]


@pytest.mark.parametrize("mode", [0o555, 0o000], ids=["read-only", "unsearchable"])
@pytest.mark.slow  # over a second: the default suite stays under 90 s
def test_upgrade_into_an_unwritable_folder_is_one_line(tmp_path: Path, mode: int) -> None:
    header, rows = garnet_rows(3)
    base = write(tmp_path / "base.csv", header, rows)
    folder = tmp_path / "rodir"
    folder.mkdir()
    folder.chmod(mode)
    try:
        done = subprocess.run(
            [
                *_without_file_permissions(),
                sys.executable,
                "-m",
                "irl_bench",
                "results",
                "upgrade",
                str(base),
                str(folder / "up.csv"),
            ],
            capture_output=True,
            text=True,
            cwd=tmp_path,
            env={**os.environ, "PYTHONPATH": str(ROOT)},
        )
    finally:
        folder.chmod(0o755)
    assert done.returncode == 2, done.stderr
    assert len(done.stderr.strip().splitlines()) == 1, done.stderr
    assert f"cannot write {folder / 'up.csv'}" in done.stderr
    assert not (folder / "up.csv").exists()
