"""The package type-checks: ``mypy irl_bench`` (settings in pyproject ``[tool.mypy]``)
reports no errors.  About 25 s on a cold cache, under a second warm."""

from __future__ import annotations

import subprocess
import sys
from pathlib import Path

import pytest

ROOT = Path(__file__).resolve().parents[1]


def test_mypy_reports_no_errors() -> None:
    pytest.importorskip("mypy")
    if not (ROOT / "pyproject.toml").is_file():
        pytest.skip("not a source checkout: no pyproject.toml with the mypy settings")
    result = subprocess.run(
        [sys.executable, "-m", "mypy", "irl_bench"],
        cwd=ROOT,
        capture_output=True,
        text=True,
        timeout=600,
    )
    assert result.returncode == 0, f"mypy irl_bench failed:\n{result.stdout}{result.stderr}"
