"""What a newcomer sees: bare ``irl-bench`` and ``--help`` (usage, commands, no RST markup)."""

from __future__ import annotations

import argparse
from pathlib import Path

import pytest

from irl_bench.cli import parser as cli

ROOT = Path(__file__).resolve().parents[2]


def command_lines(text: str) -> set[str]:
    """First words of the indented lines of a help text (the listed commands among them)."""
    return {line.split()[0] for line in text.splitlines() if line.startswith("    ")}


@pytest.mark.slow  # over a second: the default suite stays under 90 s
def test_bare_invocation_prints_usage_and_every_command(run_cli) -> None:
    result = run_cli()
    assert result.returncode == 2
    assert result.stdout == ""
    assert "Traceback" not in result.stderr
    assert "arguments are required" not in result.stderr
    assert result.stderr.startswith("usage: irl-bench ")
    assert set(cli.COMMANDS) <= command_lines(result.stderr)
    assert "irl-bench COMMAND --help" in result.stderr


@pytest.mark.slow  # over a second: the default suite stays under 90 s
def test_help_lists_the_commands_without_rst_backticks(run_cli) -> None:
    result = run_cli("--help")
    assert result.returncode == 0, result.stderr
    assert set(cli.COMMANDS) <= command_lines(result.stdout)
    # The description comes from cli's docstring, which quotes commands with ``...``.
    assert "``" in (cli.__doc__ or "")
    assert "``" not in result.stdout
    assert "'python -m irl_bench <command>'" in result.stdout


def _subcommand_parsers(parser: argparse.ArgumentParser) -> dict[str, argparse.ArgumentParser]:
    action = next(a for a in parser._actions if isinstance(a, argparse._SubParsersAction))
    return dict(action.choices)


@pytest.mark.parametrize("name", sorted(cli.COMMANDS))
def test_command_help_has_no_rst_backticks(name: str) -> None:
    parsers = _subcommand_parsers(cli.build_parser())
    assert name in parsers
    text = parsers[name].format_help()
    assert text.startswith(f"usage: irl-bench {name} ")
    assert "``" not in text


@pytest.mark.parametrize(
    ("text", "expected"),
    [
        ("run ``irl-bench list`` first", "run 'irl-bench list' first"),
        ("``a`` and ``b``", "'a' and 'b'"),
        ("no markup, `single` ticks kept", "no markup, `single` ticks kept"),
    ],
)
def test_plain_turns_rst_literals_into_quotes(text: str, expected: str) -> None:
    assert cli.plain(text) == expected


def test_command_summaries_lose_rst_backticks(monkeypatch: pytest.MonkeyPatch) -> None:
    import irl_bench.cli.commands.list as list_command

    monkeypatch.setattr(list_command, "HELP", "print ``every`` environment")
    parser = cli.build_parser()
    assert "print 'every' environment" in parser.format_help()
    assert _subcommand_parsers(parser)["list"].description == "print 'every' environment"
