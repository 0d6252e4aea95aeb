"""Hostile protocol files: each is refused with one line naming the file, the key and the rule.

Every case goes through :func:`load_protocol` and through ``irl-bench sweep FILE --list``
(in process for all of them, as a subprocess for a few), which must exit 2 without a
traceback and print nothing on stdout.
"""

from __future__ import annotations

import subprocess
import sys
from pathlib import Path
from typing import NoReturn

import pytest

from irl_bench.cli.parser import main
from irl_bench.experiment import runner
from irl_bench.experiment.protocol import (
    MAX_CELLS,
    MAX_DEPTH,
    MAX_FILE_BYTES,
    MAX_FITS,
    MAX_TRIALS,
    Protocol,
    ProtocolError,
    load_protocol,
)

GOOD = """\
[protocol]
name = "hostile"
env = "Grid16-seed{seed}"
seeds = [140]
data = ["myopic"]
algos = ["meirl-det"]
trials = 2
horizon = 5

[defaults]
n_demos = 7

[[settings]]
name = "base"
omega = 0.5
"""


def _replace(old: str, new: str) -> bytes:
    assert GOOD.count(old) == 1, old
    return GOOD.replace(old, new).encode("utf-8")


def _append(extra: str) -> bytes:
    return (GOOD + extra).encode("utf-8")


def _many_seeds(n: int) -> bytes:
    return _replace("seeds = [140]", "seeds = [" + ", ".join(map(str, range(n))) + "]")


# name -> (file contents, words the message must contain besides the file name)
HOSTILE: dict[str, tuple[bytes, tuple[str, ...]]] = {
    "sigma2 negative": (
        _replace("n_demos = 7", "sigma2 = -1.0"),
        ("[defaults]", "'sigma2'", "positive"),
    ),
    "sigma2 nan": (_replace("omega = 0.5", "sigma2 = nan"), ("#1", "'sigma2'", "finite")),
    "omega inf": (_replace("omega = 0.5", "omega = inf"), ("'omega'", "finite")),
    "omega negative": (_replace("omega = 0.5", "omega = -0.5"), ("'omega'", "non-negative")),
    "mu0 nan": (_replace("omega = 0.5", "mu0 = nan"), ("'mu0'", "finite")),
    "n_demos nan": (_replace("n_demos = 7", "n_demos = nan"), ("'n_demos'", "finite")),
    "n_demos string": (_replace("n_demos = 7", 'n_demos = "7"'), ("'n_demos'", "number")),
    "n_demos zero": (_replace("n_demos = 7", "n_demos = 0"), ("'n_demos'", "at least 1")),
    "env extra field": (
        _replace('"Grid16-seed{seed}"', '"Grid16-seed{seed}{x}"'),
        ("env", "{seed}", "no other"),
    ),
    "env positional field": (
        _replace('"Grid16-seed{seed}"', '"Grid16-seed{0}"'),
        ("env", "{seed}"),
    ),
    "env attribute": (_replace('"Grid16-seed{seed}"', '"Grid16-seed{seed.real}"'), ("env",)),
    "env format spec": (_replace('"Grid16-seed{seed}"', '"Grid16-seed{seed:s}"'), ("env",)),
    "env unmatched brace": (_replace('"Grid16-seed{seed}"', '"Grid16-seed{seed"'), ("env",)),
    "env no field": (_replace('"Grid16-seed{seed}"', '"Grid16-seed140"'), ("env", "{seed}")),
    "non-UTF-8 bytes": (
        GOOD.encode() + b"# caf\xe9 (Latin-1)\n",
        ("UTF-8", "0xe9", f"line {GOOD.count(chr(10)) + 1}"),
    ),
    "deep array": (
        _append("[configs.meirl-det]\nx = " + "[" * 100_000 + "]" * 100_000 + "\n"),
        ("deep",),
    ),
    "deep inline tables": (
        _append("[configs.meirl-det]\nx = " + "{a = " * 5000 + "1" + "}" * 5000 + "\n"),
        ("deep",),
    ),
    "nesting past MAX_DEPTH": (
        _append("[configs.meirl-det]\nx = " + "[" * (MAX_DEPTH + 1) + "]" * (MAX_DEPTH + 1) + "\n"),
        ("configs.meirl-det.x", "deeper than", str(MAX_DEPTH)),
    ),
    "integer of 5000 digits": (
        _replace("trials = 2", "trials = " + "9" * 5000),
        ("not valid TOML",),
    ),
    "trials 10**9": (
        _replace("trials = 2", f"trials = {10**9}"),
        ("trials = 1,000,000,000", "3,000,000,000 fits", f"{MAX_TRIALS:,} trials"),
    ),
    "100,000 seeds": (
        _many_seeds(100_000),
        ("100,000 seeds", "100,000 cells", "3 estimators", f"{MAX_CELLS:,} cells"),
    ),
    "too many fits": (
        _replace("trials = 2", "trials = 200").replace(
            b"seeds = [140]", b"seeds = [" + ", ".join(map(str, range(5000))).encode() + b"]"
        ),
        ("5,000 cells", "200 trials", "3 estimators", "3,000,000 fits", f"{MAX_FITS:,} fits"),
    ),
    "negative seed": (_replace("seeds = [140]", "seeds = [-1]"), ("'seeds'", "[0, 2**63)")),
    "seed 2**64": (_replace("seeds = [140]", f"seeds = [{2**64}]"), ("'seeds'", "[0, 2**63)")),
    "unknown table": (_append("[setings]\nx = 1\n"), ("'setings'", "did you mean 'settings'")),
    "unknown protocol key": (
        _replace("trials = 2", "trials = 2\ntrails = 3"),
        ("[protocol]", "'trails'", "did you mean 'trials'"),
    ),
    "description not a string": (
        _replace('name = "hostile"', 'name = "hostile"\ndescription = 5'),
        ("'description'", "string"),
    ),
    "setting not a table": (
        b"settings = [1]\n" + _replace('[[settings]]\nname = "base"\nomega = 0.5\n', ""),
        ("[[settings]] #1", "table"),
    ),
    "demos_path not a string": (_replace("omega = 0.5", "demos_path = 5"), ("'demos_path'",)),
    "variant not in algos": (
        _append('[variants.meirl-det-exact]\nalgo = "meirl-det"\n'),
        ("meirl-det-exact", "not in [protocol] algos"),
    ),
    "variant without algo": (
        _replace('algos = ["meirl-det"]', 'algos = ["meirl-det", "v-one"]')
        + b'[variants.v-one]\nconfig = { log_z = "exact" }\n',
        ("[variants].v-one", "missing 'algo'"),
    ),
    "variant of a variant": (
        _replace('algos = ["meirl-det"]', 'algos = ["v-one", "v-two"]')
        + b'[variants.v-one]\nalgo = "meirl-det"\n[variants.v-two]\nalgo = "v-one"\n',
        ("v-two", "'algo' must name a registered algorithm"),
    ),
    "variant bad name": (
        _replace('algos = ["meirl-det"]', 'algos = ["Bad_Name"]')
        + b'[variants.Bad_Name]\nalgo = "meirl-det"\n',
        ("Bad_Name", "kebab-case"),
    ),
    "variant unknown key": (
        _replace('algos = ["meirl-det"]', 'algos = ["v-one"]')
        + b'[variants.v-one]\nalgo = "meirl-det"\nconfigs = { log_z = "exact" }\n',
        ("v-one", "'configs'", "did you mean 'config'"),
    ),
    "config of an algorithm not fitted": (
        _append("[configs.meirl-em]\nn_eps = 3\n"),
        ("[configs]", "'meirl-em'", "not in [protocol] algos"),
    ),
    "setting config of an algorithm not fitted": (
        _append("[settings.configs.meirl-em]\nn_eps = 3\n"),
        ("[[settings]] #1 configs", "'meirl-em'", "not in [protocol] algos"),
    ),
    "file too large": (
        GOOD.encode() + b"#" * MAX_FILE_BYTES + b"\n",
        ("bytes", f"{MAX_FILE_BYTES:,}"),
    ),
}


@pytest.fixture(params=sorted(HOSTILE))
def hostile(request: pytest.FixtureRequest, tmp_path: Path) -> tuple[Path, tuple[str, ...]]:
    contents, words = HOSTILE[request.param]
    path = tmp_path / "hostile.toml"
    path.write_bytes(contents)
    return path, words


def test_the_good_protocol_loads(tmp_path: Path) -> None:
    # Every hostile case is one change away from this file, so each error is its own.
    path = tmp_path / "good.toml"
    path.write_text(GOOD)
    cells = load_protocol(path).cells()
    assert [c.id for c in cells] == ["hostile/myopic/base/seed140"]


def _never(*args: object, **kwargs: object) -> NoReturn:
    raise AssertionError("a cell was built before the protocol was refused")


def test_load_protocol_names_the_file_key_and_rule(
    hostile: tuple[Path, tuple[str, ...]], monkeypatch: pytest.MonkeyPatch
) -> None:
    path, words = hostile
    # Refused from the file alone: no cell is expanded, no run spec built (100,000 seeds).
    monkeypatch.setattr(Protocol, "cells", _never)
    monkeypatch.setattr(runner, "RunSpec", _never)
    with pytest.raises(ProtocolError) as raised:
        load_protocol(path)
    message = str(raised.value)
    assert "\n" not in message
    for word in (str(path), *words):
        assert word in message, (word, message)


@pytest.mark.slow  # over a second: the default suite stays under 90 s
def test_sweep_list_exits_2_in_one_line(
    hostile: tuple[Path, tuple[str, ...]], capsys: pytest.CaptureFixture[str]
) -> None:
    path, words = hostile
    assert main(["sweep", str(path), "--list"]) == 2
    out, err = capsys.readouterr()
    assert out == ""
    assert err.count("\n") == 1 and err.startswith("irl-bench sweep: error: protocol "), err
    assert str(path) in err and all(word in err for word in words), err


@pytest.mark.parametrize(
    "case", ["sigma2 nan", "env extra field", "non-UTF-8 bytes", "deep array", "trials 10**9"]
)
@pytest.mark.slow
def test_sweep_list_subprocess(case: str, tmp_path: Path) -> None:
    path = tmp_path / "hostile.toml"
    path.write_bytes(HOSTILE[case][0])
    done = subprocess.run(
        [sys.executable, "-m", "irl_bench", "sweep", str(path), "--list"],
        capture_output=True,
        text=True,
        timeout=120,
    )
    assert done.returncode == 2, done.stderr
    assert "Traceback" not in done.stderr and done.stderr.count("\n") == 1, done.stderr
    assert done.stdout == ""
    assert all(word in done.stderr for word in HOSTILE[case][1]), done.stderr


def test_limits_accept_the_largest_allowed_protocol(tmp_path: Path) -> None:
    # At the bounds (not beyond): MAX_CELLS cells of few trials are accepted, and --list
    # can expand them.
    seeds = ", ".join(map(str, range(MAX_CELLS)))
    path = tmp_path / "big.toml"
    path.write_text(GOOD.replace("seeds = [140]", f"seeds = [{seeds}]"))
    protocol = load_protocol(path)
    assert len(protocol.seeds) == MAX_CELLS
    assert len(protocol.cells("*/seed9999")) == 1


def test_unreadable_path_is_a_protocol_error(tmp_path: Path) -> None:
    with pytest.raises(ProtocolError, match="does not exist"):
        load_protocol(tmp_path / "missing.toml")
    with pytest.raises(ProtocolError, match="does not exist"):  # os.stat would raise
        load_protocol(str(tmp_path / "nul\x00byte.toml"))
    (tmp_path / "dir.toml").mkdir()
    with pytest.raises(ProtocolError, match="does not exist"):
        load_protocol(tmp_path / "dir.toml")
