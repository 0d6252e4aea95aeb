"""``run`` bounds what goes into a results file at the input and validates a loaded data
set fully before anything is written (issue 10)."""

from __future__ import annotations

from pathlib import Path

import numpy as np
import pytest

from irl_bench import make_mdp
from irl_bench.demos.dataset import DemonstrationError, Demonstrations
from irl_bench.experiment.runner import RunSpec, RunSpecError, prepare
from irl_bench.experts.sampling import generate_demonstrations


@pytest.mark.slow
@pytest.mark.parametrize("seed", [2**63, 2**64 - 1, 2**64, 10**30])
def test_a_seed_that_would_not_read_back_is_refused_at_the_input(
    run_cli, tmp_path: Path, seed: int
) -> None:
    results = tmp_path / "runs.csv"
    proc = run_cli(
        "run",
        "--algo",
        "meirl-det",
        "--env",
        "Grid16-seed140",
        "--n",
        "4",
        "--trials",
        "1",
        "--seed",
        str(seed),
        "--results",
        str(results),
    )
    assert proc.returncode == 2 and "--seed must be at most 2**63 - 1" in proc.stderr
    assert "fitting" not in proc.stderr and not results.exists()
    with pytest.raises(RunSpecError, match="seed must be at most"):
        RunSpec(env="Grid16-seed140", algos=("meirl-det",), seed=seed)


@pytest.mark.slow  # over a second: the default suite stays under 90 s
def test_the_largest_seed_round_trips(run_cli, tmp_path: Path) -> None:
    from irl_bench.results import read_results

    results = tmp_path / "runs.csv"
    proc = run_cli(
        "run",
        "--algo",
        "meirl-det",
        "--env",
        "Grid16-seed140",
        "--n",
        "4",
        "--trials",
        "1",
        "--seed",
        str(2**63 - 1),
        "--results",
        str(results),
    )
    assert proc.returncode == 0, proc.stderr
    assert set(read_results(results)["seed"]) == {2**63 - 1}


def _demos(tmp_path: Path, **change: object) -> Path:
    mdp = make_mdp("Grid16-seed140")
    demos = generate_demonstrations(mdp, n=3, rng=np.random.default_rng(0))
    arrays = {
        "states": demos.states,
        "actions": demos.actions,
        "expert_features": demos.expert_features,
        **change,
    }
    path = tmp_path / "demos.npz"
    np.savez(path, **arrays, metadata=np.array(__import__("json").dumps(demos.metadata())))
    return path


@pytest.mark.slow  # over a second: the default suite stays under 90 s
def test_expert_features_without_columns_are_refused_before_any_fit(
    run_cli, tmp_path: Path
) -> None:
    with pytest.raises(DemonstrationError, match="p >= 1"):
        Demonstrations(
            states=np.zeros((4, 2, 3), dtype=np.int64),
            actions=np.zeros((4, 2, 3), dtype=np.int64),
            expert_features=np.zeros((256, 0)),
            policy="myopic",
        )
    path = _demos(tmp_path, expert_features=np.zeros((256, 0)))
    results = tmp_path / "runs.csv"
    proc = run_cli(
        "run",
        "--algo",
        "meirl-det",
        "--env",
        "Grid16-seed140",
        "--demos",
        str(path),
        "--results",
        str(results),
    )
    assert proc.returncode == 2, proc.stderr
    assert "expert_features" in proc.stderr and "Traceback" not in proc.stderr
    assert "fitting" not in proc.stderr and not results.exists()


def test_a_loaded_data_set_is_checked_at_its_own_size(
    tmp_path: Path, monkeypatch: pytest.MonkeyPatch
) -> None:
    path = Path(
        generate_demonstrations(
            make_mdp("Grid16-seed140"), n=50, rng=np.random.default_rng(1)
        ).save(tmp_path / "d.npz")
    )
    spec = RunSpec(env="Grid16-seed140", algos=("meirl-em",), demos_path=str(path), trials=20)
    prepare(spec)  # fits in the default limit
    monkeypatch.setenv("IRL_BENCH_MAX_MEMORY", "1M")
    with pytest.raises(RunSpecError, match=r"--demos .*d\.npz"):
        prepare(spec)
