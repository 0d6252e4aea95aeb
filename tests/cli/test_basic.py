"""The command line skeleton: ``list`` and how user mistakes are reported."""

from __future__ import annotations

import pytest

from irl_bench.cli import parser as cli

#: The environments and algorithms irl_bench ships, written out (what ``list`` must show).
BUILTIN_ENVIRONMENTS = {
    *(f"irl_bench/Grid16-seed{seed}-v0" for seed in range(20, 201, 20)),  # the paper's ten
    *(
        f"irl_bench/{family}-seed{seed}-v0"
        for family in ("Grid8", "Grid32", "Grid64")
        for seed in range(3)
    ),
    *(
        f"irl_bench/{family}-seed{seed}-v0"
        for family in ("Garnet", "ObjectWorld")
        for seed in range(5)
    ),
    *(
        f"irl_bench/{family}-v0"
        for family in ("Grid8", "Grid16", "Grid32", "Grid64", "Garnet", "ObjectWorld")
    ),
}
BUILTIN_ALGORITHMS = {
    "birl", "deep-maxent", "mce-irl", "meirl-det", "meirl-det-opt", "meirl-em", "meirl-em-opt",
    "meirl-unif", "meirl-unif-opt", "ml-irl", "random-theta", "true-theta",
}  # fmt: skip


def listed(text: str, title: str) -> dict[str, str]:
    """``{name: description}`` of the indented lines of one section of ``list``'s output."""
    section = text.split(title, 1)[1].split("\n\n", 1)[0]
    rows = [line.split(maxsplit=1) for line in section.splitlines()[1:] if line.startswith("  ")]
    return {name: description for name, description in rows}


@pytest.mark.slow  # over a second: the default suite stays under 90 s
def test_list_prints_every_registered_environment(run_cli) -> None:
    result = run_cli("list")
    assert result.returncode == 0, result.stderr
    environments = listed(result.stdout, "Environments")
    assert BUILTIN_ENVIRONMENTS <= set(environments)
    assert environments["irl_bench/Grid16-seed140-v0"] == (
        "Grid16 layout, seed 140: 16x16 stochastic grid, 8 signed RBF reward features plus an "
        "intercept"
    )
    assert environments["irl_bench/Grid16-v0"].startswith("any Grid16 layout: ")
    assert "default 140" in environments["irl_bench/Grid16-v0"]
    assert environments["irl_bench/Garnet-seed3-v0"].startswith("Garnet layout, seed 3: ")


def test_list_in_process(capsys: pytest.CaptureFixture[str]) -> None:
    assert cli.main(["list"]) == 0
    out = capsys.readouterr().out
    assert out.startswith("Environments")
    algorithms = listed(out, "Algorithms:")
    assert BUILTIN_ALGORITHMS <= set(algorithms)
    for name in BUILTIN_ALGORITHMS:  # an installed plugin may fail to load; built-ins not
        assert not algorithms[name].startswith("<failed to load"), (name, algorithms[name])
    assert algorithms["meirl-em"].startswith("MEIRL-EM: ")
    assert algorithms["true-theta"].startswith("oracle: ")


@pytest.mark.parametrize(
    ("args", "expected"),
    [
        (["no-such-command"], "invalid choice: 'no-such-command'"),
        (["list", "--no-such-option"], "unrecognized arguments: --no-such-option"),
    ],
)
@pytest.mark.slow  # over a second: the default suite stays under 90 s
def test_user_mistakes_exit_2_with_one_line(run_cli, args: list[str], expected: str) -> None:
    result = run_cli(*args)
    assert result.returncode == 2
    assert "Traceback" not in result.stderr
    lines = result.stderr.strip().splitlines()
    assert len(lines) == 1, result.stderr
    assert expected in lines[0]
    assert result.stdout == ""
