"""One-line refusals of issue 22 through the command line: a step table whose beta is
not a number or whose header names a column twice, and a ``demos --out`` onto an
existing data set without ``--overwrite`` (nothing changed)."""

from __future__ import annotations

import hashlib
import importlib.util
import subprocess
import sys
from pathlib import Path
from typing import TYPE_CHECKING

import numpy as np
import pandas as pd
import pytest

from irl_bench.demos.dataset import DemonstrationError, Demonstrations
from irl_bench.demos.formats import load_source
from irl_bench.envs import make_mdp
from irl_bench.experts.sampling import generate_demonstrations

if TYPE_CHECKING:
    from tests.demos.conftest import Cli

HAS_PARQUET = any(importlib.util.find_spec(m) for m in ("pyarrow", "fastparquet"))
HAS_MINARI = all(importlib.util.find_spec(m) for m in ("minari", "h5py"))
ENV = "Grid16-seed140"


@pytest.fixture(autouse=True)
def local_minari_root(tmp_path: Path, monkeypatch: pytest.MonkeyPatch) -> Path:
    root = tmp_path / "minari-root"
    monkeypatch.setenv("MINARI_DATASETS_PATH", str(root))
    return root


@pytest.fixture
def steps() -> pd.DataFrame:
    demos = generate_demonstrations(make_mdp(ENV), n=2, horizon=3, rng=np.random.default_rng(0))
    return demos.to_table()


def _one_line(code: int, err: str, message: str) -> None:
    assert code == 2, err
    assert err.count("\n") == 1 and "Traceback" not in err, err
    assert message in err, err


# --------------------------------------------------------------------------- tables


@pytest.mark.slow  # over a second: the default suite stays under 90 s
def test_a_beta_that_is_not_a_number_is_one_line(
    tmp_path: Path, cli: Cli, steps: pd.DataFrame
) -> None:
    steps["beta"] = steps["beta"].astype(object)
    steps.loc[3, "beta"] = "abc"
    path = tmp_path / "steps.csv"
    steps.to_csv(path, index=False)
    message = f"{path}: column beta must hold numbers; data row 3 holds 'abc'"
    results = tmp_path / "runs.csv"
    code, _, err = cli(
        "run", "--algo", "meirl-det", "--env", ENV, "--demos", str(path), "--results", str(results)
    )
    _one_line(code, err, message)
    assert not results.exists()
    _one_line(*cli("demos", "--show", str(path))[::2], message)
    # The real command line too (the traceback was printed there).
    done = subprocess.run(
        [sys.executable, "-m", "irl_bench", "demos", "--show", str(path)],
        capture_output=True,
        text=True,
    )
    _one_line(done.returncode, done.stderr, message)


def test_empty_beta_cells_are_no_beta_drawn(tmp_path: Path, steps: pd.DataFrame) -> None:
    steps.loc[[0, 5], "beta"] = np.nan
    steps.to_csv(tmp_path / "steps.csv", index=False)
    back = Demonstrations.from_table(tmp_path / "steps.csv")
    assert back.betas is not None and np.isnan(back.betas).sum() == 2


def _repeat_state(steps: pd.DataFrame) -> pd.DataFrame:
    """The table with a second ``state`` column (other values) at the end."""
    twice = pd.concat([steps, (steps["state"] + 1).rename("state")], axis=1)
    assert list(twice.columns).count("state") == 2
    return twice


def test_a_repeated_column_is_refused(tmp_path: Path, cli: Cli, steps: pd.DataFrame) -> None:
    path = tmp_path / "steps.csv"
    _repeat_state(steps).to_csv(path, index=False)
    assert pd.read_csv(path).columns[-1] == "state.1"  # what pandas would have read
    message = f"{path}: column 'state' appears twice in the header"
    _one_line(*cli("demos", "--show", str(path))[::2], message)
    results = tmp_path / "runs.csv"
    code, _, err = cli(
        "run", "--algo", "meirl-det", "--env", ENV, "--demos", str(path), "--results", str(results)
    )
    _one_line(code, err, message)
    assert not results.exists()
    with pytest.raises(DemonstrationError, match="column 'state' appears twice"):
        Demonstrations.from_table(_repeat_state(steps))
    # A column whose own name is state.1 is no repeat.
    steps.assign(**{"state.1": 0}).to_csv(path, index=False)
    assert load_source(str(path)).n_demos == 2


@pytest.mark.skipif(not HAS_PARQUET, reason="parquet needs pyarrow")
def test_a_repeated_parquet_column_is_refused(tmp_path: Path, steps: pd.DataFrame) -> None:
    import pyarrow as pa
    import pyarrow.parquet as pq

    table = pa.Table.from_pandas(steps, preserve_index=False)
    table = table.append_column("state", pa.array(steps["state"].to_numpy() + 1))
    pq.write_table(table, tmp_path / "steps.parquet")
    with pytest.raises(DemonstrationError, match="column 'state' appears twice"):
        load_source(str(tmp_path / "steps.parquet"))


# --------------------------------------------------------------------------- --out


def _snapshot(path: Path) -> dict[str, str]:
    files = sorted(p for p in path.rglob("*") if p.is_file()) if path.is_dir() else [path]
    return {str(p): hashlib.sha256(p.read_bytes()).hexdigest() for p in files}


OUTS = [
    pytest.param("{tmp}/d.npz", [], "d.npz", id="npz"),
    pytest.param("{tmp}/d.csv", [], "d.csv", id="csv"),
    pytest.param(
        "{tmp}/d.parquet",
        [],
        "d.parquet",
        id="parquet",
        marks=pytest.mark.skipif(not HAS_PARQUET, reason="needs pyarrow"),
    ),
    pytest.param(
        "{tmp}/ds/",
        ["--format", "minari"],
        "ds",
        id="minari-dir",
        marks=pytest.mark.skipif(not HAS_MINARI, reason="needs minari"),
    ),
    pytest.param(
        "minari:irl_bench/mine-v0",
        [],
        "minari-root/irl_bench/mine-v0",
        id="minari-id",
        marks=pytest.mark.skipif(not HAS_MINARI, reason="needs minari"),
    ),
]


@pytest.mark.parametrize(("out", "extra", "written"), OUTS)
def test_out_onto_an_existing_data_set_needs_overwrite(
    tmp_path: Path, cli: Cli, out: str, extra: list[str], written: str
) -> None:
    out = out.replace("{tmp}", str(tmp_path))
    base = ["demos", "--env", ENV, "--horizon", "3", "--out", out, *extra]
    code, _, err = cli(*base, "--n", "2")
    assert code == 0, err
    target = tmp_path / written
    before = _snapshot(target)
    code, _, err = cli(*base, "--n", "3")
    _one_line(code, err, f"{target} exists")
    assert "--overwrite" in err
    assert _snapshot(target) == before
    source = f"minari:{target}" if "minari" in out or extra else str(target)
    assert load_source(source, mdp=make_mdp(ENV)).n_demos == 2
    code, _, err = cli(*base, "--n", "3", "--overwrite")
    assert code == 0, err
    assert load_source(source, mdp=make_mdp(ENV)).n_demos == 3
    leftovers = [p.name for p in target.parent.iterdir() if p.name.startswith(".")]
    assert leftovers == []


@pytest.mark.skipif(not HAS_MINARI, reason="needs minari")
def test_overwrite_replaces_a_minari_dataset_only(tmp_path: Path, cli: Cli) -> None:
    """A non-empty directory that is no Minari dataset is never replaced."""
    mine = tmp_path / "mine"
    mine.mkdir()
    (mine / "notes.txt").write_text("keep")
    code, _, err = cli(
        "demos", "--env", ENV, "--n", "2", "--out", str(mine), "--format", "minari", "--overwrite"
    )
    _one_line(code, err, f"{mine} exists; a Minari dataset is written to a new (or empty)")
    assert [p.name for p in mine.iterdir()] == ["notes.txt"]


def test_show_takes_no_overwrite(tmp_path: Path, cli: Cli) -> None:
    code, _, err = cli("demos", "--show", str(tmp_path / "x.npz"), "--overwrite")
    _one_line(code, err, "do not combine it with --env, --out or --overwrite")
