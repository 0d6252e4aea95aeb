"""``sweep PROTOCOL --algo NAME`` adds algorithms to a protocol's exact cells (issue 12):
the rows pair with the committed ones, resume per (cell, algorithm), and bad input is one
line with exit 2."""

from __future__ import annotations

import json
from pathlib import Path

import pandas as pd
import pytest

from irl_bench.experiment.protocol import ProtocolError, load_protocol
from irl_bench.results import read_results
from tests.studies.test_reproduction import RESULTS, assert_same_rows

CELL = "digiovanni2020/myopic/defaults/seed140"
SERIAL_SWEEP = ("sweep", "--executor", "serial", "--no-progress")


@pytest.mark.slow
@pytest.mark.skipif(not RESULTS.is_file(), reason="no committed reproduction")
def test_an_added_algorithm_reproduces_the_committed_rows_of_its_cell(
    run_cli, tmp_path: Path
) -> None:
    mine = tmp_path / "mine.csv"
    done = run_cli(
        *SERIAL_SWEEP,
        "digiovanni2020",
        "--algo",
        "meirl-det",
        "--cells",
        CELL,
        "--results",
        str(mine),
    )
    assert done.returncode == 0, done.stderr
    fresh = read_results(mine)
    assert set(fresh["algo"]) == {"meirl-det"} and len(fresh) == 20  # no baselines
    committed = read_results(RESULTS)
    old = committed[(committed["run_id"] == CELL) & (committed["algo"] == "meirl-det")]
    assert_same_rows(fresh, old)


@pytest.mark.slow
def test_adding_resumes_per_cell_and_algorithm(run_cli, tmp_path: Path) -> None:
    mine = tmp_path / "mine.csv"
    cells = "smoke/myopic/*/seed140"
    assert (
        run_cli(
            *SERIAL_SWEEP, "smoke", "--algo", "mce-irl", "--cells", cells, "--results", str(mine)
        ).returncode
        == 0
    )
    first = read_results(mine)
    assert len(first) == 2 * 3 and set(first["algo"]) == {"mce-irl"}
    again = run_cli(
        *SERIAL_SWEEP, "smoke", "--algo", "mce-irl", "--cells", cells, "--results", str(mine)
    )
    assert again.returncode == 0 and "0 cells run, 2 already complete" in again.stderr
    more = run_cli(
        *SERIAL_SWEEP,
        "smoke",
        "--algo",
        "mce-irl",
        "meirl-det",
        "--cells",
        cells,
        "--results",
        str(mine),
    )
    assert more.returncode == 0, more.stderr
    frame = read_results(mine)
    assert len(frame) == 2 * 3 * 2 and not frame.duplicated(["run_id", "trial", "algo"]).any()
    pd.testing.assert_frame_equal(
        frame[frame["algo"] == "mce-irl"][["run_id", "trial", "theta"]].reset_index(drop=True),
        first[["run_id", "trial", "theta"]],
    )


@pytest.mark.slow  # over a second: the default suite stays under 90 s
def test_repeated_algo_flags_add_up(run_cli, tmp_path: Path) -> None:
    mine = tmp_path / "mine.csv"
    cell = "smoke/myopic/defaults/seed180"
    done = run_cli(
        *SERIAL_SWEEP,
        "smoke",
        "--algo",
        "mce-irl",
        "--algo",
        "meirl-det",
        "--cells",
        cell,
        "--results",
        str(mine),
    )
    assert done.returncode == 0, done.stderr
    assert set(read_results(mine)["algo"]) == {"mce-irl", "meirl-det"}


@pytest.mark.slow  # over a second: the default suite stays under 90 s
def test_config_and_variants_of_added_algorithms(run_cli, tmp_path: Path) -> None:
    mine = tmp_path / "mine.csv"
    done = run_cli(
        *SERIAL_SWEEP,
        "smoke",
        "--algo",
        "meirl-det-exact",
        "--variant",
        "meirl-det-exact=meirl-det",
        "--config",
        "meirl-det-exact.log_z=exact",
        "--cells",
        "smoke/myopic/defaults/seed140",
        "--results",
        str(mine),
    )
    assert done.returncode == 0, done.stderr
    frame = read_results(mine)
    configs = [json.loads(c) for c in frame["config"]]
    assert set(frame["algo"]) == {"meirl-det-exact"}
    assert all(c["algo"]["log_z"] == "exact" and c["variant_of"] == "meirl-det" for c in configs)


@pytest.mark.parametrize(
    ("args", "message"),
    [
        (["--algo", "meirl-dett"], "unknown algorithm 'meirl-dett'; did you mean 'meirl-det'?"),
        (["--config", "meirl-det.log_z=exact"], "--config, --variant and --trials go with --algo"),
        (
            ["--algo", "meirl-det", "--config", "meirl-em.log_z=exact"],
            "--config meirl-em.log_z: meirl-em is not one of --algo meirl-det",
        ),
        (["--algo", "meirl-det", "--config", "meirl-det.nope=1"], "meirl-det has no config field"),
    ],
)
@pytest.mark.slow
def test_bad_additions_exit_2_and_write_nothing(
    run_cli, tmp_path: Path, args: list[str], message: str
) -> None:
    mine = tmp_path / "mine.csv"
    proc = run_cli(*SERIAL_SWEEP, "smoke", *args, "--results", str(mine))
    assert proc.returncode == 2 and message in proc.stderr, proc.stderr
    assert "Traceback" not in proc.stderr and not mine.exists()


@pytest.mark.slow
def test_added_algorithms_with_fewer_trials_give_the_same_first_trials(
    run_cli, tmp_path: Path
) -> None:
    cell = "smoke/boltzmann/defaults/seed180"
    full, few = tmp_path / "full.csv", tmp_path / "few.csv"
    assert (
        run_cli(
            *SERIAL_SWEEP, "smoke", "--algo", "meirl-det", "--cells", cell, "--results", str(full)
        ).returncode
        == 0
    )
    done = run_cli(
        *SERIAL_SWEEP,
        "smoke",
        "--algo",
        "meirl-det",
        "--trials",
        "2",
        "--cells",
        cell,
        "--results",
        str(few),
    )
    assert done.returncode == 0, done.stderr
    a, b = read_results(full), read_results(few)
    assert len(a) == 3 and len(b) == 2
    assert b["theta"].tolist() == a["theta"].tolist()[:2]
    assert b["paper_total"].tolist() == a["paper_total"].tolist()[:2]


def test_with_algorithms_keeps_cells_and_drops_baselines() -> None:
    protocol = load_protocol("digiovanni2020")
    added = protocol.with_algorithms(["mce-irl"])
    old, new = protocol.cells(), added.cells()
    assert [c.id for c in old] == [c.id for c in new]
    for a, b in zip(old, new, strict=True):
        assert b.spec.estimators == ("mce-irl",) and b.expected_rows == 20
        assert (a.spec.seed, a.spec.env, a.spec.n_demos, a.spec.mu0) == (
            b.spec.seed,
            b.spec.env,
            b.spec.n_demos,
            b.spec.mu0,
        )
    with pytest.raises(ProtocolError, match="name at least one algorithm"):
        protocol.with_algorithms([])


def test_adding_to_a_file_of_other_algorithms_names_them(tmp_path: Path) -> None:
    from irl_bench.experiment.sweep import SweepError, run_sweep

    smoke = load_protocol("smoke")
    cell = "smoke/myopic/defaults/seed140"
    mine = tmp_path / "mine.csv"
    run_sweep(
        smoke.with_algorithms(["ml-irl"]), results=mine, executor="serial", pattern=cell,
        progress=False,
    )  # fmt: skip
    before = mine.read_bytes()
    with pytest.raises(SweepError, match=r"rows of ml-irl, which it does not fit; .*--algo"):
        run_sweep(
            smoke.with_algorithms(["mce-irl"]), results=mine, executor="serial", pattern=cell,
            progress=False,
        )  # fmt: skip
    assert mine.read_bytes() == before  # nothing written
    run_sweep(
        smoke.with_algorithms(["ml-irl", "mce-irl"]), results=mine, executor="serial",
        pattern=cell, progress=False,
    )  # fmt: skip
    assert set(read_results(mine)["algo"]) == {"ml-irl", "mce-irl"}
