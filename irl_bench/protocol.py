"""Benchmark protocols as data: a TOML file that expands into independent cells.

A protocol (``benchmarks/protocols/<name>.toml``, shipped as the package
``irl_bench.protocols``) lists layout seeds, data kinds, settings, algorithms and
the number of trials.  :meth:`Protocol.cells` expands it into the cross product
``settings x data kinds x seeds``; every :class:`Cell` is one run of
:func:`irl_bench.runner.execute_run` with a stable id such as
``"digiovanni2020/boltzmann/omega=0.05/seed140"``.  The run's seed is derived from
that id alone (:func:`cell_seed`), so a cell gives the same rows whichever process,
machine or executor runs it and whatever else the sweep contains.

File format::

    [protocol]
    name = "smoke"                   # must equal the file's stem for packaged files
    description = "..."
    env = "Grid16-seed{seed}"        # environment id template
    seeds = [140, 180]               # layout seeds
    data = ["myopic", "boltzmann"]   # data kinds (expert policies)
    algos = ["meirl-det", "meirl-unif", "meirl-em"]  # baselines are added by the runner
    trials = 3                       # J
    horizon = 20                     # trajectory length T_i

    [configs.meirl-em]               # optional config overrides per algorithm
    n_samples = 50

    [defaults]                       # n_demos, omega, sigma2, mu0 (any subset)
    n_demos = 20

    [[settings]]                     # one table per setting; changes to the defaults
    name = "mu0=-1"
    mu0 = -1.0
    # optional: demos_path = "...", and [settings.configs.<algo>] overrides
"""

from __future__ import annotations

import difflib
import fnmatch
import hashlib
import sys
from collections.abc import Mapping, Sequence
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

from irl_bench._resources import data_files

if sys.version_info >= (3, 11):
    import tomllib
else:  # pragma: no cover - exercised on Python 3.10 only
    import tomli as tomllib

PROTOCOL_PACKAGE = "irl_bench.protocols"
"""Package holding the shipped protocol files (``benchmarks/protocols`` in the source tree)."""

DATA_POLICIES = ("myopic", "boltzmann")
"""Data kinds a protocol may list (the expert policies of SPEC section 2)."""

SETTING_KEYS = ("n_demos", "omega", "sigma2", "mu0")
"""Experiment parameters a setting may change, with the types of the RunSpec fields."""

PAPER_DEFAULTS: dict[str, float | int] = {"n_demos": 100, "omega": 0.01, "sigma2": 0.1, "mu0": 0.0}
"""The paper's default setting (SPEC section 5)."""

_SEED_MASK = (1 << 63) - 1


class ProtocolError(ValueError):
    """A protocol that cannot be found or read; the message says what to fix."""


def cell_seed(cell_id: str) -> int:
    """The run seed of a cell: the first 8 bytes of SHA-256 of its id, as a 63-bit int.

    Stable across processes, machines and Python versions (unlike ``hash``), and
    non-negative, so it is a valid ``numpy.random.SeedSequence`` entropy.
    """
    digest = hashlib.sha256(cell_id.encode("utf-8")).digest()
    return int.from_bytes(digest[:8], "big") & _SEED_MASK


@dataclass(frozen=True)
class Setting:
    """One combination of experiment parameters, named as it appears in cell ids."""

    name: str
    """Label used in cell ids and tables, e.g. ``"defaults"`` or ``"omega=0.05"``."""
    n_demos: int
    """N, the number of data points (one trajectory per expert each)."""
    omega: float
    """Precision of the experts' expertise RBFs."""
    sigma2: float
    """Variance of the per-step rationality draws."""
    mu0: float
    """Intercept of the experts' rationality features."""
    demos_path: str | None = None
    """Demonstrations file to load instead of generating data (rarely used)."""
    configs: Mapping[str, Mapping[str, Any]] = field(default_factory=dict)
    """Config overrides per algorithm for this setting, on top of the protocol's."""


@dataclass(frozen=True)
class Cell:
    """One independent unit of a sweep: one run of the runner."""

    id: str
    """Stable id ``"<protocol>/<data kind>/<setting>/seed<layout seed>"``; also the run_id."""
    protocol: str
    """Name of the protocol the cell belongs to."""
    setting: str
    """Name of the cell's setting."""
    data_policy: str
    """Data kind: ``"myopic"`` or ``"boltzmann"``."""
    layout_seed: int
    """Grid16 layout seed."""
    spec: Any
    """The :class:`irl_bench.runner.RunSpec` to execute."""
    expected_rows: int
    """Rows a complete cell writes: trials x (algorithms + 2 baselines)."""


@dataclass(frozen=True)
class Protocol:
    """A benchmark protocol read from a TOML file."""

    name: str
    """Protocol name, the first part of every cell id."""
    description: str
    """One line shown by ``sweep`` and the leaderboard."""
    env: str
    """Environment id template with ``{seed}``."""
    seeds: tuple[int, ...]
    """Layout seeds."""
    data_policies: tuple[str, ...]
    """Data kinds."""
    algos: tuple[str, ...]
    """Algorithms (the runner adds ``true-theta`` and ``random-theta``)."""
    trials: int
    """J, trials per run."""
    horizon: int
    """Trajectory length T_i."""
    settings: tuple[Setting, ...]
    """Settings in file order."""
    configs: Mapping[str, Mapping[str, Any]] = field(default_factory=dict)
    """Config overrides per algorithm for every cell."""
    source: str = ""
    """Where the protocol was read from."""

    def cells(self, pattern: str | None = None) -> list[Cell]:
        """All cells in a fixed order (setting, data kind, seed); optionally only ids matching
        the shell-style ``pattern`` (``fnmatch``, e.g. ``"*/myopic/*"``)."""
        from irl_bench.runner import RunSpec

        cells = []
        n_estimators = len(self.algos) + 2
        for setting in self.settings:
            configs = _merge_configs(self.configs, setting.configs)
            for data_policy in self.data_policies:
                for seed in self.seeds:
                    cell_id = f"{self.name}/{data_policy}/{setting.name}/seed{seed}"
                    if pattern is not None and not fnmatch.fnmatchcase(cell_id, pattern):
                        continue
                    spec = RunSpec(
                        env=self.env.format(seed=seed),
                        algos=self.algos,
                        policy=data_policy,
                        n_demos=setting.n_demos,
                        sigma2=setting.sigma2,
                        omega=setting.omega,
                        mu0=setting.mu0,
                        horizon=self.horizon,
                        trials=self.trials,
                        seed=cell_seed(cell_id),
                        run_id=cell_id,
                        demos_path=setting.demos_path,
                        configs=configs,
                    )
                    cells.append(
                        Cell(
                            id=cell_id,
                            protocol=self.name,
                            setting=setting.name,
                            data_policy=data_policy,
                            layout_seed=seed,
                            spec=spec,
                            expected_rows=self.trials * n_estimators,
                        )
                    )
        return cells


def available_protocols() -> list[str]:
    """Names of the protocols shipped with the package."""
    root = data_files(PROTOCOL_PACKAGE)
    return sorted(
        entry.name[: -len(".toml")] for entry in root.iterdir() if entry.name.endswith(".toml")
    )


def load_protocol(name_or_path: str | Path) -> Protocol:
    """Read a packaged protocol by name (``"smoke"``) or a protocol file by path."""
    text_name = str(name_or_path)
    looks_like_path = text_name.endswith(".toml") or "/" in text_name or "\\" in text_name
    if looks_like_path:
        path = Path(text_name)
        if not path.is_file():
            raise ProtocolError(f"protocol file '{path}' does not exist")
        text = path.read_text(encoding="utf-8")
        source = str(path)
    else:
        names = available_protocols()
        if text_name not in names:
            close = difflib.get_close_matches(text_name, names, n=1, cutoff=0.5)
            hint = f"; did you mean '{close[0]}'?" if close else ";"
            raise ProtocolError(
                f"unknown protocol '{text_name}'{hint} available: {', '.join(names)} "
                "(or give the path of a .toml file)"
            )
        resource = data_files(PROTOCOL_PACKAGE) / f"{text_name}.toml"
        text = resource.read_text(encoding="utf-8")
        source = f"{PROTOCOL_PACKAGE}/{text_name}.toml"
    try:
        data = tomllib.loads(text)
    except tomllib.TOMLDecodeError as error:
        raise ProtocolError(f"protocol {source} is not valid TOML: {error}") from error
    protocol = parse_protocol(data, source=source)
    if not looks_like_path and protocol.name != text_name:
        raise ProtocolError(f"protocol {source} names itself '{protocol.name}'; rename one")
    return protocol


def parse_protocol(data: Mapping[str, Any], *, source: str = "<data>") -> Protocol:
    """Build and check a :class:`Protocol` from parsed TOML."""
    where = f"protocol {source}"
    head = _table(data, "protocol", where)
    name = _required(head, "name", str, where)
    if not name or "/" in name or name != name.strip():
        raise ProtocolError(f"{where}: name {name!r} must be non-empty and contain no '/'")
    env = _required(head, "env", str, where)
    if "{seed}" not in env:
        raise ProtocolError(
            f"{where}: env {env!r} must contain '{{seed}}', e.g. 'Grid16-seed{{seed}}'"
        )
    seeds = tuple(_int_list(head, "seeds", where))
    data_policies = tuple(_str_list(head, "data", where))
    for policy in data_policies:
        if policy not in DATA_POLICIES:
            raise ProtocolError(
                f"{where}: data kind '{policy}' is not one of {', '.join(DATA_POLICIES)}"
            )
    algos = tuple(_str_list(head, "algos", where))
    trials = _required(head, "trials", int, where)
    horizon = _required(head, "horizon", int, where)
    if trials < 1 or horizon < 1:
        raise ProtocolError(f"{where}: trials and horizon must be >= 1")
    for key, values in (("seeds", seeds), ("data", data_policies), ("algos", algos)):
        if len(set(values)) != len(values):
            raise ProtocolError(f"{where}: [protocol] {key} lists a value twice: {list(values)}")
    configs = _configs(data.get("configs", {}), f"{where} [configs]")

    defaults = dict(PAPER_DEFAULTS)
    for key, value in _table(data, "defaults", where, required=False).items():
        defaults[key] = _setting_value(key, value, f"{where} [defaults]")
    raw_settings = data.get("settings")
    if not isinstance(raw_settings, list) or not raw_settings:
        raise ProtocolError(f"{where}: needs at least one [[settings]] table")
    settings = []
    for index, raw in enumerate(raw_settings):
        at = f"{where} [[settings]] #{index + 1}"
        setting_name = _required(raw, "name", str, at)
        if not setting_name or "/" in setting_name:
            raise ProtocolError(f"{at}: name {setting_name!r} must be non-empty without '/'")
        setting_values = dict(defaults)
        demos_path = None
        setting_configs: dict[str, dict[str, Any]] = {}
        for key, value in raw.items():
            if key == "name":
                continue
            if key == "demos_path":
                demos_path = str(value)
            elif key == "configs":
                setting_configs = _configs(value, f"{at} configs")
            else:
                setting_values[key] = _setting_value(key, value, at)
        settings.append(
            Setting(
                name=setting_name,
                n_demos=int(setting_values["n_demos"]),
                omega=float(setting_values["omega"]),
                sigma2=float(setting_values["sigma2"]),
                mu0=float(setting_values["mu0"]),
                demos_path=demos_path,
                configs=setting_configs,
            )
        )
    names = [setting.name for setting in settings]
    if len(set(names)) != len(names):
        raise ProtocolError(f"{where}: two settings share a name: {names}")
    return Protocol(
        name=name,
        description=str(head.get("description", "")),
        env=env,
        seeds=seeds,
        data_policies=data_policies,
        algos=algos,
        trials=trials,
        horizon=horizon,
        settings=tuple(settings),
        configs=configs,
        source=source,
    )


def setting_label(n_demos: int, omega: float, sigma2: float, mu0: float) -> str:
    """The name the paper's protocol gives a parameter combination: ``"defaults"`` or the
    changes from the paper defaults, e.g. ``"omega=0.05"`` or ``"N=20,mu0=-1"``."""
    changes = []
    if int(n_demos) != PAPER_DEFAULTS["n_demos"]:
        changes.append(f"N={int(n_demos)}")
    for key, value in (("omega", omega), ("sigma2", sigma2), ("mu0", mu0)):
        if float(value) != float(PAPER_DEFAULTS[key]):
            changes.append(f"{key}={_format_number(float(value))}")
    return ",".join(changes) if changes else "defaults"


def _format_number(value: float) -> str:
    return str(int(value)) if value == int(value) else repr(value)


def _merge_configs(
    base: Mapping[str, Mapping[str, Any]], extra: Mapping[str, Mapping[str, Any]]
) -> dict[str, dict[str, Any]]:
    merged = {algo: dict(values) for algo, values in base.items()}
    for algo, values in extra.items():
        merged.setdefault(algo, {}).update(values)
    return merged


def _table(data: Mapping[str, Any], key: str, where: str, required: bool = True) -> dict:
    value = data.get(key)
    if value is None and not required:
        return {}
    if not isinstance(value, dict):
        raise ProtocolError(f"{where}: needs a [{key}] table")
    return value


def _required(table: Mapping[str, Any], key: str, kind: type, where: str) -> Any:
    if key not in table:
        raise ProtocolError(f"{where}: missing '{key}'")
    value = table[key]
    if kind is int and (isinstance(value, bool) or not isinstance(value, int)):
        raise ProtocolError(f"{where}: '{key}' must be an integer, got {value!r}")
    if kind is str and not isinstance(value, str):
        raise ProtocolError(f"{where}: '{key}' must be a string, got {value!r}")
    return value


def _int_list(table: Mapping[str, Any], key: str, where: str) -> list[int]:
    values = table.get(key)
    if not isinstance(values, list) or not values:
        raise ProtocolError(f"{where}: '{key}' must be a non-empty list of integers")
    for value in values:
        if isinstance(value, bool) or not isinstance(value, int):
            raise ProtocolError(f"{where}: '{key}' must hold integers, got {value!r}")
    return values


def _str_list(table: Mapping[str, Any], key: str, where: str) -> Sequence[str]:
    values = table.get(key)
    if not isinstance(values, list) or not values or not all(isinstance(v, str) for v in values):
        raise ProtocolError(f"{where}: '{key}' must be a non-empty list of strings")
    return values


def _setting_value(key: str, value: Any, where: str) -> float | int:
    if key not in SETTING_KEYS:
        close = difflib.get_close_matches(key, SETTING_KEYS, n=1)
        hint = f" (did you mean '{close[0]}'?)" if close else ""
        raise ProtocolError(
            f"{where}: unknown key '{key}'{hint}; settings may change {', '.join(SETTING_KEYS)}, "
            "demos_path and configs"
        )
    if isinstance(value, bool) or not isinstance(value, int | float):
        raise ProtocolError(f"{where}: '{key}' must be a number, got {value!r}")
    if key == "n_demos":
        if value != int(value) or value < 1:
            raise ProtocolError(f"{where}: n_demos must be a positive integer, got {value!r}")
        return int(value)
    return float(value)


def _configs(value: Any, where: str) -> dict[str, dict[str, Any]]:
    if not isinstance(value, dict) or not all(isinstance(v, dict) for v in value.values()):
        raise ProtocolError(f"{where}: must be tables of overrides, e.g. [configs.meirl-em]")
    return {algo: dict(overrides) for algo, overrides in value.items()}
