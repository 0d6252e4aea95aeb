"""Benchmark protocols as data: a TOML file that expands into independent cells.

A protocol (``benchmarks/protocols/<name>.toml``, shipped as the package
``irl_bench.protocols``) lists layout seeds, data kinds, settings, algorithms and
the number of trials.  This module reads and checks protocol files; the
:class:`Protocol` they build and the cells it expands into (every :class:`Cell` one
run with a stable id that seeds it) are :mod:`irl_bench.experiment.cells`, whose
names are importable from here too.

File format::

    [protocol]
    name = "smoke"                   # must equal the file's stem for packaged files
    description = "..."
    env = "Grid16-seed{seed}"        # environment id template; {seed} is its only field
    seeds = [140, 180]               # layout seeds
    data = ["myopic", "boltzmann"]   # data kinds (expert policies)
    algos = ["meirl-det", "meirl-em", "meirl-em-exact"]  # baselines are added by the runner
    trials = 3                       # J
    horizon = 20                     # trajectory length T_i
    budget = 100000                  # optional: environment steps per interactive fit
    tuned = "digiovanni2020"         # optional: fit algorithms with their tuned settings
    cells_of = "digiovanni2020"      # optional: another protocol whose cells these are

    [budgets]                        # optional: per interactive algorithm, replaces budget
    airl = 300000

    [configs.meirl-em]               # optional config overrides per algorithm
    n_eps = 50

    [variants.meirl-em-exact]        # optional: an algorithm under another name
    algo = "meirl-em"                # the registered algorithm it builds
    config = { log_z = "exact" }     # its overrides (optional)

    [defaults]                       # n_demos, sigma2, omega, mu0 (any subset)
    n_demos = 20

    [[settings]]                     # one table per setting; changes to the defaults
    name = "mu0=-1"
    mu0 = -1.0
    # optional: demos_path = "...", and [settings.configs.<algo>] overrides

Variants
--------
A ``[variants.<name>]`` table defines an estimator ``<name>`` that builds the
algorithm ``algo`` with the overrides ``config``, so one protocol compares
configurations of one algorithm.  List the name in ``algos`` to fit it (a variant
that is not listed is an error).  Its config is, in order: the defaults of ``algo``,
the overrides of ``algo`` (``[configs.<algo>]``, then the setting's), then the
variant's own (``config``, ``[configs.<name>]``, then the setting's
``configs.<name>``); it is the same as ``algo`` in every cell except where it says
otherwise.  Its rows have ``algo = "<name>"`` and the full config in ``config``; its
trials draw from generators keyed by ``<name>``, so adding a variant leaves every
other estimator's rows bit for bit unchanged.

Budgets
-------
``budget`` is the step budget of every fit of an algorithm that learns from interaction
(:class:`~irl_bench.algorithms.base.InteractiveIRLAlgorithm`; without it, each
algorithm's ``default_budget``); ``[budgets]`` gives one estimator its own.  Algorithms
fitted on the model ignore ``budget``; ``[budgets]`` may name only interactive
estimators of ``algos`` (checked when the algorithm can be loaded).  A budget is part of
the estimator's config: rows fitted with another budget are other rows.
Tuned settings
--------------
``tuned`` names a tuning set: a folder of the shipped ones (``benchmarks/tuning/<set>/``,
written by ``irl-bench tune``) or, in a protocol file outside the package, a folder's
path relative to the file (``"./tuning/mine"``).  Every algorithm with a ``<algo>.toml``
there is fitted with its chosen settings, under the protocol's own overrides
(``[configs]``, the settings', ``--config``), also when ``sweep --algo`` adds it.  The
settings enter the rows' ``config``, so tuned rows never pair with default ones.  A set
tuned on a layout seed this protocol scores is refused (docs/tuning.md).

Shared cells
------------
``cells_of`` names another protocol (a packaged name, or a file's path relative to this
one) whose cells this protocol's are: every cell ``<name>/<data>/<setting>/seed<n>`` takes
the seed of ``<cells_of>/<data>/<setting>/seed<n>``, so the same demonstrations,
initialisation and start states; the ids, and so the rows' ``run_id``, stay this
protocol's.  Every setting, data kind and layout seed must be one of the other
protocol's, with the same parameters, environment template and horizon (checked when the
file is read).  The leaderboard then reports this protocol's estimators beside the other
protocol's on the shared cells (:func:`irl_bench.reports.shared.with_shared_rows`).

Validation
----------
:func:`load_protocol` checks everything before any cell is built and raises
:class:`ProtocolError` naming the file, the key and the rule: unknown tables and
keys (with a suggestion), data settings by the rules of
:class:`irl_bench.defaults.DataSettings` (``sigma2 > 0``, ``omega >= 0``, ``mu0``
finite, ``n_demos`` a positive integer), templates whose only field is ``{seed}``,
``[configs.<name>]`` only for an estimator of ``algos`` or a variant's algorithm,
every config value by its algorithm's config class (field names, types and bounds,
:func:`irl_bench.algorithms.bounds.check_config`, and the config's own rules), variant
names that are not registered algorithms, seeds in ``[0, 2**63)``, text that is not
UTF-8, TOML nested deeper than :data:`MAX_DEPTH`, files larger than
:data:`MAX_FILE_BYTES`, and protocols larger than :data:`MAX_CELLS` cells,
:data:`MAX_TRIALS` trials or :data:`MAX_FITS` fits (cells x trials x estimators, each
one row of the results).  The algorithm names and environments are checked against the
registries by the sweep (:func:`irl_bench.experiment.sweep.validate_protocol`).
"""

from __future__ import annotations

import difflib
import re
import string
import sys
from collections.abc import Mapping, Sequence
from pathlib import Path
from typing import Any

from irl_bench import defaults
from irl_bench._resources import data_files
from irl_bench.algorithms import get
from irl_bench.algorithms.bounds import ConfigError, check_config
from irl_bench.experiment.cells import (
    MAX_CELLS,
    MAX_FITS,
    MAX_TRIALS,
    PAPER_DEFAULTS,
    SEED_MASK,
    SETTING_KEYS,
    Cell,
    Protocol,
    ProtocolError,
    Setting,
    cell_seed,
    check_size,
    setting_label,
)
from irl_bench.experiment.protocol_budgets import protocol_budgets
from irl_bench.experiment.protocol_shared import check_shared_cells, shared_protocol
from irl_bench.experiment.tuned import TuningError, opted_in

if sys.version_info >= (3, 11):
    import tomllib
else:  # pragma: no cover - exercised on Python 3.10 only
    import tomli as tomllib

PROTOCOL_PACKAGE = "irl_bench.protocols"
"""Package holding the shipped protocol files (``benchmarks/protocols`` in the source tree)."""

DATA_POLICIES = defaults.PAPER_POLICIES
"""Data kinds a protocol may list (the paper's expert policies, eqs. 1 and 2)."""

MAX_FILE_BYTES = 1 << 20
"""Largest protocol file read (1 MiB; the paper's protocol is 1.5 kB)."""
MAX_DEPTH = 32
"""Deepest nesting of tables and arrays accepted (the format needs 4)."""

TABLES = ("protocol", "configs", "variants", "defaults", "settings", "budgets")
"""Top-level keys of a protocol file."""
PROTOCOL_KEYS = (
    "name",
    "description",
    "env",
    "seeds",
    "data",
    "algos",
    "trials",
    "horizon",
    "budget",
    "tuned",
    "cells_of",
)
"""Keys of the ``[protocol]`` table."""
VARIANT_KEYS = ("algo", "config")
"""Keys of a ``[variants.<name>]`` table."""

_NAME = re.compile(r"[a-z][a-z0-9]*(?:-[a-z0-9]+)*")

__all__ = [
    "DATA_POLICIES",
    "MAX_CELLS",
    "MAX_DEPTH",
    "MAX_FILE_BYTES",
    "MAX_FITS",
    "MAX_TRIALS",
    "PAPER_DEFAULTS",
    "PROTOCOL_KEYS",
    "PROTOCOL_PACKAGE",
    "SETTING_KEYS",
    "TABLES",
    "VARIANT_KEYS",
    "Cell",
    "Protocol",
    "ProtocolError",
    "Setting",
    "available_protocols",
    "cell_seed",
    "check_size",
    "load_protocol",
    "parse_protocol",
    "setting_label",
]


def available_protocols() -> list[str]:
    """Names of the protocols shipped with the package."""
    root = data_files(PROTOCOL_PACKAGE)
    return sorted(
        entry.name[: -len(".toml")] for entry in root.iterdir() if entry.name.endswith(".toml")
    )


def protocol_of_file(path: str | Path) -> str | None:
    """The protocol of a results file ``<protocol>[-<algos>].csv[.gz]``: the longest
    packaged protocol name that fits, or None."""
    stem = Path(path).name.split(".")[0]
    names = [n for n in available_protocols() if stem == n or stem.startswith(n + "-")]
    return max(names, key=len) if names else None


def load_protocol(name_or_path: str | Path) -> Protocol:
    """Read a packaged protocol by name (``"smoke"``) or a protocol file by path."""
    text_name = str(name_or_path)
    looks_like_path = text_name.endswith(".toml") or "/" in text_name or "\\" in text_name
    if looks_like_path:
        path = Path(text_name)
        source = str(path)
        try:
            if not path.is_file():
                raise ProtocolError(f"protocol file '{path}' does not exist")
            if path.stat().st_size > MAX_FILE_BYTES:
                raise ProtocolError(
                    f"protocol {source} is {path.stat().st_size:,} bytes; a protocol file may "
                    f"hold at most {MAX_FILE_BYTES:,} "
                    "(irl_bench.experiment.protocol.MAX_FILE_BYTES)"
                )
            raw = path.read_bytes()
        except (OSError, ValueError) as error:
            if isinstance(error, ProtocolError):
                raise
            raise ProtocolError(f"cannot read protocol file '{path}': {error}") from None
    else:
        names = available_protocols()
        if text_name not in names:
            close = difflib.get_close_matches(text_name, names, n=1, cutoff=0.5)
            hint = f"; did you mean '{close[0]}'?" if close else ";"
            raise ProtocolError(
                f"unknown protocol '{text_name}'{hint} available: {', '.join(names)} "
                "(or give the path of a .toml file)"
            )
        raw = (data_files(PROTOCOL_PACKAGE) / f"{text_name}.toml").read_bytes()
        source = f"{PROTOCOL_PACKAGE}/{text_name}.toml"
    folder = Path(text_name).parent if looks_like_path else None
    protocol = parse_protocol(_parse_toml(raw, source), source=source, folder=folder)
    if not looks_like_path and protocol.name != text_name:
        raise ProtocolError(f"protocol {source} names itself '{protocol.name}'; rename one")
    return protocol


def _parse_toml(raw: bytes, source: str) -> dict[str, Any]:
    try:
        text = raw.decode("utf-8")
    except UnicodeDecodeError as error:
        line = raw[: error.start].count(b"\n") + 1
        raise ProtocolError(
            f"protocol {source} is not UTF-8 text: byte 0x{raw[error.start]:02x} on line {line}"
        ) from None
    try:
        data = tomllib.loads(text)
    except ValueError as error:  # TOMLDecodeError, or an integer of more than 4300 digits
        raise ProtocolError(f"protocol {source} is not valid TOML: {error}") from None
    except RecursionError:
        raise ProtocolError(
            f"protocol {source} nests tables or arrays too deeply (at most {MAX_DEPTH} levels)"
        ) from None
    _check_depth(data, f"protocol {source}")
    return data


def _check_depth(value: Any, where: str, path: str = "", depth: int = 0) -> None:
    if depth > MAX_DEPTH:
        raise ProtocolError(
            f"{where}: '{path[:60]}...' nests tables or arrays deeper than {MAX_DEPTH} "
            "levels (irl_bench.experiment.protocol.MAX_DEPTH)"
        )
    if isinstance(value, dict):
        for key, child in value.items():
            _check_depth(child, where, f"{path}.{key}" if path else str(key), depth + 1)
    elif isinstance(value, list):
        for index, child in enumerate(value):
            _check_depth(child, where, f"{path}[{index}]", depth + 1)


def parse_protocol(
    data: Mapping[str, Any], *, source: str = "<data>", folder: Path | None = None
) -> Protocol:
    """Build and check a :class:`Protocol` from parsed TOML; ``folder`` holds the file (a
    path ``tuned`` is relative to it; None for a packaged protocol)."""
    where = f"protocol {source}"
    _known_keys(data, TABLES, where, "top-level key")
    head = _table(data, "protocol", where)
    at = f"{where} [protocol]"
    _known_keys(head, PROTOCOL_KEYS, at, "key")
    name = _required(head, "name", str, at)
    if not name or "/" in name or name != name.strip():
        raise ProtocolError(f"{at}: name {name!r} must be non-empty and contain no '/'")
    description = head.get("description", "")
    if not isinstance(description, str):
        raise ProtocolError(f"{at}: 'description' must be a string, got {description!r}")
    env = _env_template(_required(head, "env", str, at), at)
    seeds = tuple(_int_list(head, "seeds", at))
    for seed in seeds:
        if not 0 <= seed <= SEED_MASK:
            raise ProtocolError(f"{at}: 'seeds' must lie in [0, 2**63), got {defaults.shown(seed)}")
    data_policies = tuple(_str_list(head, "data", at))
    for policy in data_policies:
        if policy not in DATA_POLICIES:
            raise ProtocolError(
                f"{at}: data kind '{policy}' is not one of {', '.join(DATA_POLICIES)}"
            )
    algos = tuple(_str_list(head, "algos", at))
    trials = _required(head, "trials", int, at)
    horizon = _required(head, "horizon", int, at)
    if trials < 1 or horizon < 1:
        raise ProtocolError(f"{at}: trials and horizon must be >= 1")
    for key, values in (("seeds", seeds), ("data", data_policies), ("algos", algos)):
        if len(set(values)) != len(values):
            raise ProtocolError(f"{at}: {key} lists a value twice: {list(values)}")
    configs = _configs(data.get("configs", {}), f"{where} [configs]")
    variants = _variants(data.get("variants", {}), algos, configs, f"{where} [variants]")
    budget, budgets = protocol_budgets(
        head.get("budget"), data.get("budgets", {}), algos, variants, where
    )

    setting_defaults = dict(PAPER_DEFAULTS)
    for key, value in _table(data, "defaults", where, required=False).items():
        setting_defaults[key] = _setting_value(key, value, f"{where} [defaults]")
    raw_settings = data.get("settings")
    if not isinstance(raw_settings, list) or not raw_settings:
        raise ProtocolError(f"{where}: needs at least one [[settings]] table")
    settings = [
        _setting(raw, setting_defaults, f"{where} [[settings]] #{index + 1}")
        for index, raw in enumerate(raw_settings)
    ]
    names = [setting.name for setting in settings]
    if len(set(names)) != len(names):
        raise ProtocolError(f"{where}: two settings share a name: {names}")
    tuned_set = head.get("tuned", "")
    tuned = _tuned(tuned_set, env, seeds, folder, at)
    shared = shared_protocol(head.get("cells_of", ""), name, folder, at, load_protocol)
    protocol = Protocol(
        name=name,
        description=description,
        env=env,
        seeds=seeds,
        data_policies=data_policies,
        algos=algos,
        trials=trials,
        horizon=horizon,
        settings=tuple(settings),
        configs=configs,
        source=source,
        variants=variants,
        budget=budget,
        budgets=budgets,
        tuned=tuned,
        tuned_set=tuned_set,
        cells_of="" if shared is None else shared.name,
    )
    if shared is not None:
        check_shared_cells(protocol, shared, head["cells_of"], at)
    _check_config_targets(protocol)
    _check_config_values(protocol)
    check_size(protocol)
    return protocol


def _tuned(
    value: Any, env: str, seeds: Sequence[int], folder: Path | None, where: str
) -> dict[str, dict[str, Any]]:
    """The chosen settings of the tuning set ``value`` ("" opts out), each checked by its
    algorithm's config (:func:`irl_bench.experiment.tuned.opted_in`)."""
    try:
        found = opted_in(value, env, seeds, relative_to=folder)
    except TuningError as error:
        raise ProtocolError(f"{where}: tuned: {error}") from None
    for algo, settings in found.items():
        _check_overrides(f"{where} tuned ({settings.source})", algo, settings.config)
    return {algo: dict(settings.config) for algo, settings in found.items()}


def _config_class(algorithm: str) -> type | None:
    """The config class of the registered ``algorithm``; None if it is not registered (the
    sweep names it: :func:`irl_bench.experiment.sweep.validate_protocol`)."""
    try:
        return get(algorithm).Config
    except Exception:  # unknown, or a plugin that fails to load
        return None


def _check_overrides(where: str, algorithm: str, overrides: Mapping[str, Any]) -> None:
    """``overrides`` by the field types and bounds of ``algorithm``'s config."""
    config_cls = _config_class(algorithm)
    if config_cls is None:
        return
    try:
        check_config(config_cls, overrides)
    except ConfigError as error:
        raise ProtocolError(f"{where}: {error}") from None


def _check_config_values(protocol: Protocol) -> None:
    """Every config table by its algorithm's config class (field names, types, bounds),
    then every estimator's merged config of every setting as the runner builds it (so a
    rule between fields, such as ``n_starts = 0`` without ``warm_start``, is refused here,
    not in every cell)."""
    source = f"protocol {protocol.source}"

    def algorithm_of(name: str) -> str:
        return protocol.variants.get(name, name)

    for name, overrides in protocol.configs.items():
        _check_overrides(f"{source} [configs.{name}]", algorithm_of(name), overrides)
    for index, setting in enumerate(protocol.settings):
        at = f"{source} [[settings]] #{index + 1} configs.{{name}}"
        for name, overrides in setting.configs.items():
            _check_overrides(at.format(name=name), algorithm_of(name), overrides)
    for index, setting in enumerate(protocol.settings):
        for name in protocol.algos:
            algorithm = algorithm_of(name)
            config_cls = _config_class(algorithm)
            if config_cls is None:
                continue
            merged = dict(protocol.tuned.get(algorithm, {}))  # as Protocol.cells merges
            for estimator in (algorithm, name) if algorithm != name else (name,):
                for table in (protocol.configs, setting.configs):
                    merged.update(table.get(estimator, {}))
            try:
                config_cls(**merged)
            except (TypeError, ValueError) as error:
                raise ProtocolError(
                    f"{source} [[settings]] #{index + 1} ({setting.name}): config of {name}: "
                    f"{error}"
                ) from None


def _check_config_targets(protocol: Protocol) -> None:
    """Every ``[configs.<name>]`` configures an estimator of the protocol or a variant's
    algorithm (the runner would refuse every cell otherwise)."""
    targets = {*defaults.BASELINES, *protocol.algos, *protocol.variants.values()}
    tables = [(f"protocol {protocol.source} [configs]", protocol.configs)]
    tables += [
        (f"protocol {protocol.source} [[settings]] #{i + 1} configs", setting.configs)
        for i, setting in enumerate(protocol.settings)
    ]
    for where, configs in tables:
        for name in configs:
            if name not in targets:
                raise ProtocolError(
                    f"{where}: '{name}' is not in [protocol] algos (nor a variant's algo); "
                    "add it there or drop its overrides"
                )


def _known_keys(table: Mapping[str, Any], known: Sequence[str], where: str, what: str) -> None:
    for key in table:
        if key not in known:
            close = difflib.get_close_matches(key, known, n=1)
            hint = f" (did you mean '{close[0]}'?)" if close else ""
            raise ProtocolError(
                f"{where}: unknown {what} '{key}'{hint}; expected {', '.join(known)}"
            )


def _env_template(env: str, where: str) -> str:
    """``env`` once ``{seed}`` is its only replacement field (``{{`` and ``}}`` are braces)."""
    rule = "must contain '{seed}' and no other '{...}' field, e.g. 'Grid16-seed{seed}'"
    try:
        fields = [item for item in string.Formatter().parse(env) if item[1] is not None]
    except ValueError as error:  # an unmatched brace
        raise ProtocolError(f"{where}: env {env!r} {rule} ({error})") from None
    if not fields or any(name != "seed" or spec or conv for _, name, spec, conv in fields):
        raise ProtocolError(f"{where}: env {env!r} {rule}")
    return env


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


def _setting(raw: Any, base: Mapping[str, float | int], at: str) -> Setting:
    if not isinstance(raw, dict):
        raise ProtocolError(f'{at}: must be a table, e.g. [[settings]] with name = "..."')
    name = _required(raw, "name", str, at)
    if not name or "/" in name:
        raise ProtocolError(f"{at}: name {name!r} must be non-empty without '/'")
    values = dict(base)
    demos_path = None
    configs: dict[str, dict[str, Any]] = {}
    for key, value in raw.items():
        if key == "name":
            continue
        if key == "demos_path":
            if not isinstance(value, str) or not value:
                raise ProtocolError(f"{at}: 'demos_path' must be a file name, got {value!r}")
            demos_path = value
        elif key == "configs":
            configs = _configs(value, f"{at} configs")
        else:
            values[key] = _setting_value(key, value, at)
    return Setting(
        name=name,
        n_demos=int(values["n_demos"]),
        omega=float(values["omega"]),
        sigma2=float(values["sigma2"]),
        mu0=float(values["mu0"]),
        demos_path=demos_path,
        configs=configs,
    )


def _setting_value(key: str, value: Any, where: str) -> float | int:
    """``value`` of the data setting ``key`` by the rule of its DataSettings field."""
    if key not in SETTING_KEYS:
        close = difflib.get_close_matches(key, SETTING_KEYS, n=1)
        hint = f" (did you mean '{close[0]}'?)" if close else ""
        raise ProtocolError(
            f"{where}: unknown key '{key}'{hint}; settings may change {', '.join(SETTING_KEYS)}, "
            "demos_path and configs"
        )
    try:
        checked: float | int = defaults.check(key, value)
    except defaults.SettingsError as error:
        raise ProtocolError(f"{where}: '{key}' {error.rule}, got {defaults.shown(value)}") from None
    return checked


def _configs(value: Any, where: str) -> dict[str, dict[str, Any]]:
    if not isinstance(value, dict) or not all(isinstance(v, dict) for v in value.values()):
        raise ProtocolError(f"{where}: must be tables of overrides, e.g. [configs.meirl-em]")
    return {algo: dict(overrides) for algo, overrides in value.items()}


def _variants(
    value: Any, algos: Sequence[str], configs: dict[str, dict[str, Any]], where: str
) -> dict[str, str]:
    """Variant name -> algorithm; each variant's ``config`` goes into ``configs``."""
    if not isinstance(value, dict) or not all(isinstance(v, dict) for v in value.values()):
        raise ProtocolError(
            f'{where}: must be tables such as [variants.meirl-em-exact] with algo = "meirl-em"'
        )
    variants: dict[str, str] = {}
    for name, table in value.items():
        at = f"{where}.{name}"
        if not _NAME.fullmatch(name):
            raise ProtocolError(f"{at}: a variant name must be kebab-case, e.g. meirl-em-exact")
        _known_keys(table, VARIANT_KEYS, at, "key")
        algo = _required(table, "algo", str, at)
        if algo == name or algo in value:
            raise ProtocolError(f"{at}: 'algo' must name a registered algorithm, got {algo!r}")
        if name not in algos:
            raise ProtocolError(
                f"{at}: variant '{name}' is not in [protocol] algos; add it there to fit it"
            )
        if _config_class(name) is not None:
            raise ProtocolError(
                f"{at}: variant '{name}' has the name of a registered algorithm; choose another"
            )
        own = _configs({name: table.get("config", {})}, at)[name]
        _check_overrides(f"{at} config", algo, own)
        configs[name] = {**own, **configs.get(name, {})}
        variants[name] = algo
    return variants
