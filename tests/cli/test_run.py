"""``irl-bench run`` end to end, and every bad input: one line, exit code 2, file untouched."""

from __future__ import annotations

from pathlib import Path

import numpy as np
import pytest

from irl_bench import make_mdp
from irl_bench.cli.parser import main
from irl_bench.experts.sampling import generate_demonstrations
from irl_bench.results import RESULT_COLUMNS, read_results

SMALL = ["--algo", "meirl-det", "--env", "Grid16-seed140", "--n", "6", "--trials", "2"]


@pytest.fixture(scope="module")
def filled(run_cli, tmp_path_factory: pytest.TempPathFactory) -> Path:
    """A results file holding the rows of one small run (made through the CLI)."""
    path = tmp_path_factory.mktemp("results") / "sub" / "runs.csv"
    done = run_cli("run", *SMALL, "--results", str(path))
    assert done.returncode == 0, done.stderr
    assert "meirl-det" in done.stdout and "±" in done.stdout
    assert "appended 6 rows" in done.stdout
    assert "fitting" in done.stderr  # the progress bar
    return path


def test_end_to_end_appends_rows(filled: Path, tmp_path: Path) -> None:
    frame = read_results(filled)
    assert list(frame.columns) == list(RESULT_COLUMNS)
    assert list(frame["algo"]) == ["true-theta"] * 2 + ["random-theta"] * 2 + ["meirl-det"] * 2
    assert set(frame["n_demos"]) == {6} and frame["run_id"].nunique() == 1
    # The same command again into a fresh file gives the same rows.
    fresh = tmp_path / "runs.csv"
    assert main(["run", *SMALL, "--results", str(fresh)]) == 0
    again = read_results(fresh)
    assert len(again) == 6
    stable = [c for c in RESULT_COLUMNS if c not in ("fit_seconds", "timestamp", "git_sha")]
    assert again[stable].equals(frame[stable])


def test_demos_file(tmp_path: Path) -> None:
    mdp = make_mdp("Grid16-seed140")
    demos = generate_demonstrations(mdp, n=5, rng=np.random.default_rng(3))
    path = demos.save(tmp_path / "demos.npz")
    results = tmp_path / "runs.csv"
    argv = ["run", "--algo", "meirl-unif", "--env", "Grid16-seed140", "--trials", "2"]
    assert main([*argv, "--demos", str(path), "--results", str(results)]) == 0
    frame = read_results(results)
    assert set(frame["n_demos"]) == {5} and frame["run_id"].iloc[0].startswith(
        "Grid16-seed140-demos-"
    )


@pytest.fixture(scope="module")
def wrong_layout_demos(tmp_path_factory: pytest.TempPathFactory) -> Path:
    demos = generate_demonstrations(make_mdp("Grid16-seed20"), n=3, rng=np.random.default_rng(0))
    return demos.save(tmp_path_factory.mktemp("demos") / "seed20.npz")


BAD = {
    "unknown algorithm": (
        ["--algo", "meirl-emm", "--env", "Grid16-seed140"],
        "unknown algorithm 'meirl-emm'; did you mean 'meirl-em'?",
    ),
    "unknown environment": (
        ["--algo", "meirl-em", "--env", "grid16-seed140"],
        "unknown environment 'grid16-seed140'",
    ),
    "N < 1": ([*SMALL, "--n", "0"], "--n must be at least 1"),
    "sigma2 = 0": ([*SMALL, "--sigma2", "0"], "sigma2 must be positive"),
    "sigma2 < 0": ([*SMALL, "--sigma2", "-1"], "sigma2 must be positive"),
    "omega < 0": ([*SMALL, "--omega", "-0.5"], "omega must be non-negative"),
    "trials < 1": ([*SMALL, "--trials", "0"], "--trials must be at least 1"),
    "non-numeric N": ([*SMALL, "--n", "ten"], "invalid int value: 'ten'"),
    "non-numeric sigma2": ([*SMALL, "--sigma2", "x"], "invalid float value: 'x'"),
    "nan sigma2": ([*SMALL, "--sigma2", "nan"], "--sigma2 must be finite"),
    "unknown policy": ([*SMALL, "--policy", "greedy"], "invalid choice: 'greedy'"),
    "ppo steps": ([*SMALL, "--ppo-steps", "0"], "--ppo-steps must be at least 1"),
    "demos and --n": ([*SMALL, "--demos", "x.npz"], "--demos fixes the data set"),
    "missing demos file": (
        ["--algo", "meirl-em", "--env", "Grid16-seed140", "--demos", "/nonexistent/d.npz"],
        "/nonexistent/d.npz: no such file",
    ),
}


@pytest.mark.parametrize("case", sorted(BAD))
def test_bad_input(case: str, filled: Path, tmp_path: Path, capsys: pytest.CaptureFixture) -> None:
    args, message = BAD[case]
    results = tmp_path / "runs.csv"
    results.write_bytes(filled.read_bytes())
    before = results.read_bytes()
    try:
        code = main(["run", *args, "--results", str(results)])
    except SystemExit as exit_:  # argparse's own checks
        code = exit_.code
    err = capsys.readouterr().err.strip()
    assert code == 2
    assert len(err.splitlines()) == 1 and "Traceback" not in err, err
    assert message in err
    assert results.read_bytes() == before


def test_demos_of_another_layout(
    wrong_layout_demos: Path, filled: Path, tmp_path: Path, capsys: pytest.CaptureFixture
) -> None:
    results = tmp_path / "runs.csv"
    results.write_bytes(filled.read_bytes())
    before = results.read_bytes()
    argv = ["run", "--algo", "meirl-em", "--env", "Grid16-seed140", "--demos"]
    assert main([*argv, str(wrong_layout_demos), "--results", str(results)]) == 2
    err = capsys.readouterr().err.strip()
    assert len(err.splitlines()) == 1 and "layout seed 20" in err
    assert results.read_bytes() == before


def test_unusable_results_paths(tmp_path: Path, capsys: pytest.CaptureFixture) -> None:
    blocker = tmp_path / "plain-file"
    blocker.write_text("not a directory\n")
    foreign = tmp_path / "foreign.csv"
    foreign.write_text("a,b,c\n1,2,3\n")
    before = foreign.read_bytes()
    for path, message in (
        (blocker / "runs.csv", "not a directory"),
        (tmp_path, "not a regular file"),
        (foreign, "different header"),
    ):
        assert main(["run", *SMALL, "--results", str(path)]) == 2
        err = capsys.readouterr().err.strip()
        assert len(err.splitlines()) == 1 and message in err, err
    assert foreign.read_bytes() == before


@pytest.mark.slow  # over a second: the default suite stays under 90 s
def test_bad_input_exit_code_of_the_process(run_cli, filled: Path) -> None:
    done = run_cli(
        "run", "--algo", "meirl-emm", "--env", "Grid16-seed140", "--results", str(filled)
    )
    assert done.returncode == 2
    assert (
        done.stderr.strip().splitlines() == [done.stderr.strip()]
        and "unknown algorithm 'meirl-emm'" in done.stderr
    )


PPO_RUN = [
    "--algo", "meirl-det", "--env", "Grid16-seed140", "--n", "4", "--trials", "1",
    "--cross-check", "ppo", "--ppo-steps", "64",
]  # fmt: skip


def check_ppo_table(stdout: str, results: Path) -> None:
    """The cross-check table printed after the run: one line per estimator of trial 0, its
    value-iteration figure the row's, PPO's exact return at most J(pi*), and PPO's sampled
    return within sampling error of its exact one."""
    lines = stdout[stdout.index("PPO cross-check") :].splitlines()
    table = {line.split()[0]: line.split() for line in lines[2:]}
    assert set(table) == {"true-theta", "random-theta", "meirl-det"}
    frame = read_results(results)
    vi = dict(zip(frame["algo"], frame["expected_return"], strict=True))
    rows = frame.set_index("algo")
    # J(pi_unif) from a row's own normalisation: J = Ju + n (J* - Ju).
    star = vi["true-theta"]
    j, n = (
        rows.loc["random-theta", "expected_return"],
        rows.loc["random-theta", "normalized_return"],
    )
    uniform = (j - n * star) / (1 - n)
    for algo, cells in table.items():
        assert float(cells[2]) == pytest.approx(vi[algo], abs=0.006)  # printed with 2 decimals
        sampled, two_se, exact = float(cells[3]), float(cells[5]), float(cells[6])
        assert exact <= vi["true-theta"] + 1e-9  # nothing beats pi* on the true reward
        # SB3's sampled evaluation on the true reward agrees with the exact figure.
        assert abs(sampled - exact) < 2.5 * two_se + 0.01, cells
        # The figures are in the row too: PPO's steps and its exact return, normalised.
        row = rows.loc[algo]
        assert row["ppo_steps"] == 1024  # 64 requested, one whole rollout
        assert row["ppo_return"] == pytest.approx(exact, abs=0.006)
        assert row["ppo_normalized_return"] == pytest.approx(
            (row["ppo_return"] - uniform) / (star - uniform), rel=1e-9
        )


@pytest.mark.slow  # seconds of CPU: the default suite stays under 90 s
def test_ppo_cross_check_in_process(
    tmp_path: Path, capsys: pytest.CaptureFixture, monkeypatch: pytest.MonkeyPatch
) -> None:
    """The cross-check wiring, cheaply: 64 PPO steps, 10 evaluation episodes per estimate
    (the command's 100 cost most of the time; the slow test below runs them)."""
    import functools

    import irl_bench.ppo

    calls: list[str] = []
    real = irl_bench.ppo.cross_check

    def few_episodes(*args, **kwargs):  # type: ignore[no-untyped-def]
        calls.append(kwargs["algo"])
        return real(*args, **{**kwargs, "n_episodes": 10})

    monkeypatch.setattr(irl_bench.ppo, "cross_check", functools.wraps(real)(few_episodes))
    results = tmp_path / "r.csv"
    assert main(["run", *PPO_RUN, "--results", str(results)]) == 0
    assert calls == ["true-theta", "random-theta", "meirl-det"]
    check_ppo_table(capsys.readouterr().out, results)


@pytest.mark.slow
def test_ppo_cross_check_end_to_end(run_cli, tmp_path: Path) -> None:
    """The command as a user runs it, in its own process, with its 100 evaluation episodes
    (about 10 s of CPU, most of it SB3's evaluation)."""
    done = run_cli("run", *PPO_RUN, "--results", str(tmp_path / "r.csv"))
    assert done.returncode == 0, done.stderr
    check_ppo_table(done.stdout, tmp_path / "r.csv")
