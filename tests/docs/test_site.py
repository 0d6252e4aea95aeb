"""README.md as a front door and docs/ as a site: the size, the test command .ci/run
extracts, the pages of mkdocs.yml's nav, the repository files the docs name, every
command line in the docs (parsed by the real parser) and every Python example (run)."""

from __future__ import annotations

import contextlib
import importlib.util
import io
import os
import re
import shlex
import subprocess
import sys
import textwrap
from pathlib import Path

import pytest

from irl_bench.cli.parser import build_parser

ROOT = Path(__file__).resolve().parents[2]
README = ROOT / "README.md"
DOCS = ROOT / "docs"
MKDOCS = ROOT / "mkdocs.yml"
README_LIMIT = 12_000  # bytes: "under 12 KB" however a KB is counted
# A block whose previous non-blank line is this comment is not run (for a block that
# needs files of an earlier command); no page uses it now.
NOT_RUN = re.compile(r"<!-- doc-test: skip")
# The mark of a block written before its API existed: none may remain.
UNCHECKED = "<!-- API: check"
FENCE = re.compile(r"^```(\w*)\n(.*?)^```\n", re.MULTILINE | re.DOTALL)


def pages() -> list[Path]:
    """README.md and the pages of the site (their Python examples run)."""
    return [README, *sorted(DOCS.glob("*.md"))]


def all_pages() -> list[Path]:
    """Also the example plugin's README (its examples need the plugin installed)."""
    return [*pages(), *sorted((ROOT / "examples").glob("*/README.md"))]


def code_blocks(path: Path, language: str) -> list[tuple[int, str, bool]]:
    """``(line, code, runnable)`` of every fenced block of ``language`` in ``path``."""
    text = path.read_text(encoding="utf-8")
    blocks = []
    for match in FENCE.finditer(text):
        if match[1] != language:
            continue
        before = text[: match.start()].rstrip().splitlines()
        runnable = not (before and NOT_RUN.search(before[-1]))
        blocks.append((text.count("\n", 0, match.start()) + 1, match[2], runnable))
    return blocks


def nav_pages() -> list[str]:
    """The Markdown files named in mkdocs.yml's nav (``- Title: page.md``)."""
    text = MKDOCS.read_text(encoding="utf-8")
    nav = text[text.index("\nnav:") :]
    return re.findall(r"^\s*- (?:[^:\n]+: )?([\w./-]+\.md)\s*$", nav, re.MULTILINE)


def test_readme_is_a_front_door() -> None:
    size = len(README.read_bytes())
    assert size < README_LIMIT, f"README.md is {size} bytes; move details to docs/"


def test_readme_keeps_the_test_command_that_ci_extracts() -> None:
    text = README.read_text(encoding="utf-8")
    assert text.count("<!-- TEST-COMMAND -->") == 1
    assert text.count("<!-- /TEST-COMMAND -->") == 1
    # The extraction .ci/run itself performs, run by bash on this README.
    ci = (ROOT / ".ci" / "run").read_text(encoding="utf-8")
    line = next(x for x in ci.splitlines() if x.startswith("test_command="))
    script = f"{line}\nprintf '%s' \"$test_command\""
    out = subprocess.run(
        ["bash", "-c", script], cwd=ROOT, capture_output=True, text=True, check=True
    ).stdout
    expected = 'pip install torch==2.13.0 && pip install -e ".[test]" && python -m pytest -q -n 2'
    assert out == expected


def test_every_page_of_the_nav_exists_and_every_page_is_in_it() -> None:
    named = nav_pages()
    assert "index.md" in named and "protocol.md" in named and "results.md" in named
    missing = [page for page in named if not (DOCS / page).is_file()]
    assert not missing, f"mkdocs.yml names pages that docs/ lacks: {missing}"
    unlisted = sorted({p.name for p in DOCS.glob("*.md")} - set(named))
    assert not unlisted, f"pages of docs/ missing from mkdocs.yml's nav: {unlisted}"


def test_the_readme_links_to_pages_that_exist() -> None:
    links = re.findall(r"\]\((docs/[^)#]+)", README.read_text(encoding="utf-8"))
    assert "docs/extending.md" in links
    missing = sorted({link for link in links if not (ROOT / link).is_file()})
    assert not missing, f"README.md links to missing files: {missing}"


def test_files_the_docs_name_exist() -> None:
    # `irl_bench/envs/families.py`, `tests/envs/test_families.py`, `envs/grid16.toml`, ...
    path = re.compile(
        r"`((?:irl_bench|tests|benchmarks|envs|leaderboard|examples)/[\w./-]+"
        r"\.(?:py|toml|md|csv|json|gz|jsonl))`"
    )
    named = {
        (page.relative_to(ROOT).as_posix(), m)
        for page in all_pages()
        for m in path.findall(page.read_text("utf-8"))
    }
    assert ("docs/protocol.md", "envs/grid16.toml") in named
    missing = sorted((page, p) for page, p in named if not (ROOT / p).exists())
    assert not missing, f"files named in the docs that do not exist: {missing}"


def command_lines() -> list[tuple[str, str]]:
    """``(where, command)`` of every ``python -m irl_bench`` line of a bash block."""
    found = []
    for page in all_pages():
        for line_no, code, _ in code_blocks(page, "bash"):
            joined = code.replace("\\\n", " ")
            for line in joined.splitlines():
                for part in line.split("&&"):
                    part = part.strip()
                    if part.startswith("python -m irl_bench"):
                        found.append((f"{page.relative_to(ROOT)}:{line_no}", part))
    return found


def test_every_command_line_in_the_docs_parses() -> None:
    commands = command_lines()
    assert len(commands) > 20
    seen = {shlex.split(command, comments=True)[3] for _, command in commands}
    assert {"run", "demos", "sweep", "leaderboard", "results", "list"} <= seen
    parser = build_parser()
    bad = []
    for where, command in commands:
        argv = shlex.split(command.split("|")[0], comments=True)[3:]
        stderr = io.StringIO()
        try:
            with contextlib.redirect_stderr(stderr):
                parser.parse_args(argv)
        except SystemExit:
            bad.append(f"{where}: {command}\n    {stderr.getvalue().strip()}")
    assert not bad, "command lines the parser refuses:\n" + "\n".join(bad)


def test_every_python_block_runs_and_none_is_unchecked() -> None:
    unchecked = [page.name for page in all_pages() if UNCHECKED in page.read_text("utf-8")]
    assert not unchecked, f"pages with blocks marked as not checked against the code: {unchecked}"
    skipped = [
        f"{page.name}:{line}"
        for page in pages()
        for line, _, runnable in code_blocks(page, "python")
        if not runnable
    ]
    assert not skipped, f"Python blocks that the docs test does not run: {skipped}"


def test_every_extension_point_has_a_block_that_runs() -> None:
    # docs/extending.md: one registration per extension point, each shown reaching its
    # output; the blocks register through the public registries.
    code = "\n".join(c for _, c, runnable in code_blocks(DOCS / "extending.md", "python"))
    for call in (
        "register(VisitFrequency)",
        "register_metric(",
        "register_executor(",
        "register_output(",
        "register_format(",
    ):
        assert call in code, call


@pytest.mark.slow
def test_every_python_example_runs(tmp_path: Path) -> None:
    """Every runnable Python block, each in a fresh namespace, in one process (one import
    of irl_bench for all of them), in an empty directory."""
    blocks = [
        (f"{page.name}:{line}", code)
        for page in pages()
        for line, code, runnable in code_blocks(page, "python")
        if runnable
    ]
    assert len(blocks) >= 8
    program = textwrap.dedent(
        """
        import sys, traceback
        failed = []
        for where, code in BLOCKS:
            try:
                exec(compile(code, where, "exec"), {"__name__": "__docs__"})
            except Exception:
                failed.append(where + "\\n" + traceback.format_exc())
        sys.stdout.flush()
        sys.stderr.write("\\n".join(failed))
        sys.exit(1 if failed else 0)
        """
    )
    result = subprocess.run(
        [sys.executable, "-c", f"BLOCKS = {blocks!r}\n{program}"],
        cwd=tmp_path,
        capture_output=True,
        text=True,
        timeout=300,
    )
    assert result.returncode == 0, f"Python examples that fail:\n{result.stderr}"


@pytest.mark.skipif(
    importlib.util.find_spec("mkdocs") is None, reason="mkdocs is not installed (the docs extra)"
)
@pytest.mark.slow  # over a second: the default suite stays under 90 s
def test_the_site_builds_strictly(tmp_path: Path) -> None:
    site = tmp_path / "site"
    result = subprocess.run(
        [sys.executable, "-m", "mkdocs", "build", "--strict", "--site-dir", str(site)],
        cwd=ROOT,
        capture_output=True,
        text=True,
        timeout=300,
        env={**os.environ, "NO_MKDOCS_2_WARNING": "1"},
    )
    assert result.returncode == 0, result.stderr
    assert (site / "index.html").is_file() and (site / "protocol" / "index.html").is_file()
