"""``[protocol] cells_of``: a protocol whose cells are another's, checked when the file is
read (:mod:`irl_bench.experiment.protocol`'s docstring, "Shared cells").  The reader of
protocol files is passed in (``load``), so this module does not import it."""

from __future__ import annotations

from collections.abc import Callable
from pathlib import Path
from typing import Any

from irl_bench.experiment.cells import SETTING_KEYS, Protocol, ProtocolError

Loader = Callable[[str | Path], Protocol]
""":func:`irl_bench.experiment.protocol.load_protocol`."""


def shared_protocol(
    value: Any, name: str, folder: Path | None, where: str, load: Loader
) -> Protocol | None:
    """The protocol named by ``cells_of``, read and checked (None when not given)."""
    if value == "":
        return None
    if not isinstance(value, str) or not value.strip():
        raise ProtocolError(f"{where}: 'cells_of' must name a protocol, got {value!r}")
    other = _load_shared(value, folder, where, load)
    if other.name == name:
        raise ProtocolError(f"{where}: cells_of names this protocol itself ('{name}')")
    if other.cells_of:
        raise ProtocolError(
            f"{where}: cells_of = '{value}' shares the cells of '{other.cells_of}' itself; "
            f"name '{other.cells_of}' instead"
        )
    return other


def _load_shared(value: str, folder: Path | None, where: str, load: Loader) -> Protocol:
    looks_like_path = value.endswith(".toml") or "/" in value or "\\" in value
    target: str | Path = (folder / value) if looks_like_path and folder is not None else value
    key = str(Path(target).resolve()) if looks_like_path else value
    if key in _SHARED_LOADING:  # the file names itself, or a cycle of cells_of
        raise ProtocolError(
            f"{where}: cells_of = '{value}' names this protocol itself, or a protocol whose "
            "cells_of leads back to it; name a protocol with cells of its own"
        )
    _SHARED_LOADING.add(key)
    try:
        return load(target)
    except ProtocolError as error:
        raise ProtocolError(f"{where}: cells_of: {error}") from None
    finally:
        _SHARED_LOADING.discard(key)


_SHARED_LOADING: set[str] = set()
"""Protocols whose ``cells_of`` is being read (a cycle is refused, not followed)."""


def check_shared_cells(protocol: Protocol, other: Protocol, value: str, where: str) -> None:
    """Every cell of ``protocol`` is a cell of ``other`` (its ``cells_of = value``), with
    the same world, horizon and data parameters (so sharing its seed shares its data)."""
    problems = []
    if other.env != protocol.env:
        problems.append(f"env '{protocol.env}' is not '{other.env}'")
    if other.horizon != protocol.horizon:
        problems.append(f"horizon {protocol.horizon} is not {other.horizon}")
    problems += [f"data kind '{d}' is not one of its" for d in protocol.data_policies
                 if d not in other.data_policies]  # fmt: skip
    problems += [f"seed {s} is not one of its" for s in protocol.seeds if s not in other.seeds]
    theirs = {setting.name: setting for setting in other.settings}
    for setting in protocol.settings:
        match = theirs.get(setting.name)
        if match is None:
            problems.append(f"setting '{setting.name}' is not one of its")
            continue
        for key in (*SETTING_KEYS, "demos_path"):
            if getattr(setting, key) != getattr(match, key):
                problems.append(
                    f"setting '{setting.name}' has {key} = {getattr(setting, key)!r}, "
                    f"its {getattr(match, key)!r}"
                )
    if problems:
        raise ProtocolError(
            f"{where}: cells_of = '{value}': these cells are not that protocol's: "
            + "; ".join(problems)
        )
