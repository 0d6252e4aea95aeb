"""A row's identity includes its config: resume, append and the leaderboard merge."""

from __future__ import annotations

import dataclasses
import json
from pathlib import Path
from typing import Any

import pytest

from irl_bench.algorithms.meirl import MEIRLDet
from irl_bench.cli.parser import main
from irl_bench.experiment.protocol import load_protocol
from irl_bench.experiment.sweep import expected_keys, rows_present
from irl_bench.reports.rows import LeaderboardError, load_rows
from irl_bench.results import append_rows, read_results
from irl_bench.results.identity import config_digest

REPO = Path(__file__).resolve().parents[2]
#: The objectworld protocol's committed files (one since the protocol was refitted whole).
COMMITTED = sorted((REPO / "leaderboard" / "runs").glob("objectworld*.csv.gz"))
RUN = ["--env", "Grid16-seed140", "--n", "3", "--horizon", "4", "--trials", "2"]


def test_digest_reads_only_how_the_estimate_was_fitted() -> None:
    config = {"algo": {"epochs": 5, "log_z": "importance"}, "experts": {"mu0": 0.0}, "run": {}}
    digest = config_digest(json.dumps(config))
    # The same canonical digest from any spelling of the JSON, the parsed value included.
    assert config_digest(json.dumps(config, indent=2, sort_keys=False)) == digest
    assert config_digest(config) == digest
    # The data and the run are the run id's; a plugin's version is provenance.
    other_data = {**config, "experts": {"mu0": -1.0}, "plugin": {"version": "2"}}
    assert config_digest(json.dumps(other_data)) == digest
    # Another config value, a variant or an algorithm revision is another row.
    assert config_digest({**config, "algo": {"epochs": 2, "log_z": "importance"}}) != digest
    assert config_digest({**config, "variant_of": "meirl-em"}) != digest
    assert config_digest({**config, "revision": 2}) != digest


def _committed_present(cells: list[Any], expected: dict[str, Any]) -> dict[str, set[Any]]:
    present: dict[str, set[Any]] = {cell.id: set() for cell in cells}
    for path in COMMITTED:
        for cell_id, keys in rows_present(path, cells, expected).items():
            present[cell_id] |= keys
    return present


def _cells(configs: dict[str, Any] | None = None) -> list[Any]:
    protocol = load_protocol("objectworld")
    if configs is not None:
        protocol = dataclasses.replace(protocol, configs={**protocol.configs, **configs})
    return protocol.cells()[:2]


@pytest.mark.slow  # over a second: the default suite stays under 90 s
def test_committed_rows_resume_with_the_default_configs() -> None:
    cells = _cells()
    expected = {cell.id: expected_keys(cell) for cell in cells}
    present = _committed_present(cells, expected)
    assert all(present[cell.id] == expected[cell.id] for cell in cells)


def test_committed_rows_do_not_complete_a_cell_of_another_config() -> None:
    cells = _cells({"meirl-det": {"log_z": "exact"}})
    expected = {cell.id: expected_keys(cell) for cell in cells}
    present = _committed_present(cells, expected)
    for cell in cells:
        missing = expected[cell.id] - present[cell.id]
        assert {algo for _, algo, _ in missing} == {"meirl-det"}
        assert len(missing) == cell.spec.trials


def test_run_with_another_config_is_another_run(
    tmp_path: Path, capsys: pytest.CaptureFixture[str]
) -> None:
    results = tmp_path / "runs.csv"
    argv = ["run", "--algo", "meirl-det", *RUN, "--results", str(results)]
    assert main([*argv, "--config", "meirl-det.epochs=2"]) == 0
    assert main([*argv, "--config", "meirl-det.epochs=2"]) == 0
    assert "nothing to do" in capsys.readouterr().out
    assert main([*argv, "--config", "meirl-det.log_z=exact"]) == 0
    out = capsys.readouterr().out
    assert "nothing to do" not in out and "appended 2 rows" in out
    frame = read_results(results)
    det = frame[frame["algo"] == "meirl-det"]
    assert sorted(json.loads(c)["algo"]["log_z"] for c in det["config"]) == [
        "exact",
        "exact",
        "importance",
        "importance",
    ]


def test_rerun_of_the_same_config_fits_nothing(
    tmp_path: Path, monkeypatch: pytest.MonkeyPatch, capsys: pytest.CaptureFixture[str]
) -> None:
    results = tmp_path / "runs.csv"
    argv = ["run", "--algo", "meirl-det", *RUN, "--results", str(results)]
    assert main([*argv, "--config", "meirl-det.log_z=exact"]) == 0

    def must_not_fit(*args: Any, **kwargs: Any) -> Any:
        raise AssertionError("a row of the same config was fitted again")

    monkeypatch.setattr(MEIRLDet, "fit_trials", must_not_fit)
    assert main([*argv, "--config", "meirl-det.log_z=exact"]) == 0
    assert "nothing to do" in capsys.readouterr().out


def _rows(tmp_path: Path) -> list[dict[str, Any]]:
    results = tmp_path / "one.csv"
    assert main(["run", "--algo", "meirl-det", *RUN, "--results", str(results)]) == 0
    return [dict(row) for _, row in read_results(results).iterrows() if row["algo"] == "meirl-det"]


def _with_config(row: dict[str, Any], **algo: Any) -> dict[str, Any]:
    config = json.loads(row["config"])
    config["algo"].update(algo)
    return {**row, "config": json.dumps(config, sort_keys=True, separators=(",", ":"))}


def test_append_skips_only_rows_of_the_same_config(tmp_path: Path) -> None:
    rows = _rows(tmp_path)
    target = tmp_path / "target.csv"
    assert append_rows(target, rows) == len(rows)
    assert append_rows(target, rows, skip_present=True) == 0
    other = [_with_config(row, epochs=2) for row in rows]
    assert append_rows(target, other, skip_present=True) == len(rows)


def test_leaderboard_keeps_rows_of_other_configs_apart(tmp_path: Path) -> None:
    rows = _rows(tmp_path)
    first, second, third = (tmp_path / f"{n}.csv" for n in ("a", "b", "c"))
    append_rows(first, rows)
    append_rows(second, [_with_config({**row, "paper_total": 0.0}, epochs=2) for row in rows])
    merged, dropped = load_rows([first, second])
    assert dropped == 0 and len(merged) == 2 * len(rows)
    # One config, two measured values: a re-measurement (the first input's copy is kept)...
    append_rows(third, [{**row, "paper_total": 0.0} for row in rows])
    kept, dropped = load_rows([first, third])
    assert dropped == len(rows) and len(kept) == len(rows)
    assert (kept["paper_total"] != 0.0).all()
    # ... while one config with another data seed contradicts what defines the row.
    fourth = tmp_path / "d.csv"
    append_rows(fourth, [{**row, "seed": int(row["seed"]) + 1} for row in rows])
    with pytest.raises(LeaderboardError, match="contradictory rows"):
        load_rows([first, fourth])
