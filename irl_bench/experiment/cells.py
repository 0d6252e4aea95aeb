"""A benchmark protocol as data: the :class:`Protocol` value and the cells it expands into.

:meth:`Protocol.cells` expands a protocol into the cross product ``settings x data kinds x
seeds``; every :class:`Cell` is one run of :func:`irl_bench.experiment.runner.execute_run`
with a stable id such as ``"digiovanni2020/boltzmann/omega=0.05/seed140"``.  The run's
seed is derived from that id alone (:func:`cell_seed`), so a cell gives the same rows
whichever process, machine or executor runs it and whatever else the sweep contains.
Reading and checking protocol files is :mod:`irl_bench.experiment.protocol`'s job.
"""

from __future__ import annotations

import dataclasses
import fnmatch
import hashlib
from collections.abc import Mapping, Sequence
from dataclasses import dataclass, field
from typing import Any

from irl_bench import defaults

SETTING_KEYS: tuple[str, ...] = tuple(
    name for name in defaults.FIELDS if name not in ("policy", "horizon")
)
"""Data settings a setting may change (``policy`` is the data kind, ``horizon`` is global)."""

PAPER_DEFAULTS: dict[str, float | int] = {
    name: getattr(defaults.PAPER, name) for name in SETTING_KEYS
}
"""The paper's default setting, from :data:`irl_bench.defaults.PAPER`."""

MAX_CELLS = 10_000
"""Most cells a protocol may expand into (the paper's has 180)."""
MAX_TRIALS = 10_000
"""Most trials per estimator (the paper uses 20)."""
MAX_FITS = 2_000_000
"""Most fits, cells x trials x estimators, each one row of the results (the paper's
protocol has 18,000 and its results take 106 MB of CSV)."""

SEED_MASK = (1 << 63) - 1
"""Seeds are non-negative 63-bit integers (what a results file's int64 column holds)."""


class ProtocolError(ValueError):
    """A protocol that cannot be found or read; the message says what to fix."""


def cell_seed(cell_id: str) -> int:
    """The run seed of a cell: the first 8 bytes of SHA-256 of its id, as a 63-bit int.

    Stable across processes, machines and Python versions (unlike ``hash``), and
    non-negative, so it is a valid ``numpy.random.SeedSequence`` entropy.
    """
    digest = hashlib.sha256(cell_id.encode("utf-8")).digest()
    return int.from_bytes(digest[:8], "big") & SEED_MASK


def shared_cell_id(protocol: str, cell_id: str) -> str:
    """The id of the cell of ``protocol`` that the cell ``cell_id`` of another protocol
    shares (same data kind, setting and layout seed): its first part replaced."""
    return f"{protocol}/{cell_id.split('/', 1)[1]}"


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
    """The :class:`irl_bench.experiment.runner.RunSpec` to execute."""
    expected_rows: int
    """Rows a complete cell writes: trials x (algorithms + baselines)."""
    seed_id: str = ""
    """The id the cell's seed is derived from: :attr:`id`, or the id of the cell of
    :attr:`Protocol.cells_of` it shares ("" is read as :attr:`id`)."""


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
    """Estimators: algorithms and variants (the runner adds the baselines)."""
    trials: int
    """J, trials per run."""
    horizon: int
    """Trajectory length T_i."""
    settings: tuple[Setting, ...]
    """Settings in file order."""
    configs: Mapping[str, Mapping[str, Any]] = field(default_factory=dict)
    """Config overrides per algorithm or variant for every cell (a variant's ``config``
    included)."""
    source: str = ""
    """Where the protocol was read from."""
    variants: Mapping[str, str] = field(default_factory=dict)
    """Variant name -> the algorithm it builds (module docstring)."""

    baselines: bool = True
    """Whether every cell fits the baselines (False for :meth:`with_algorithms`)."""
    budget: int | None = None
    """Environment steps of every interactive fit (None: each algorithm's default)."""
    budgets: Mapping[str, int] = field(default_factory=dict)
    """Per interactive estimator, a budget that replaces :attr:`budget`."""
    tuned: Mapping[str, Mapping[str, Any]] = field(default_factory=dict)
    """Algorithm -> the tuned settings it is fitted with when the protocol opts in
    (``[protocol] tuned``, :mod:`irl_bench.experiment.tuned`): under every override."""
    tuned_set: str = ""
    """The tuning set those settings come from ("" when the protocol does not opt in)."""
    cells_of: str = ""
    """Another protocol whose cells these are (``[protocol] cells_of``): each cell's seed,
    so its data, initialisation and start states, is that of the other protocol's cell
    with the same data kind, setting and layout seed; the ids stay this protocol's.
    "" for a protocol with cells of its own."""

    @property
    def n_estimators(self) -> int:
        """Estimators per cell: the algorithms and variants, and the baselines."""
        baselines = defaults.BASELINES if self.baselines else ()
        return len(dict.fromkeys((*baselines, *self.algos)))

    def with_algorithms(
        self,
        algos: Sequence[str],
        *,
        configs: Mapping[str, Mapping[str, Any]] | None = None,
        variants: Mapping[str, str] | None = None,
        trials: int | None = None,
    ) -> Protocol:
        """The same cells (ids, data, initialisation, start states) fitting only ``algos``,
        without the baselines: what ``irl-bench sweep PROTOCOL --algo ...`` runs to add
        algorithms to a protocol's committed rows.  The protocol's own config overrides of
        these algorithms apply, then ``configs``; ``variants`` adds variant names.
        ``trials`` fits fewer (or more) trials per cell than the protocol's: trial ``j`` of
        an algorithm is the same whatever the count (its stream is keyed by ``j``)."""
        algos = tuple(dict.fromkeys(algos))
        if not algos:
            raise ProtocolError("name at least one algorithm to add")
        if trials is not None and (
            isinstance(trials, bool) or not isinstance(trials, int) or not 1 <= trials <= MAX_TRIALS
        ):
            raise ProtocolError(f"trials must be an integer in [1, {MAX_TRIALS}]; got {trials!r}")
        every_variant = {**self.variants, **(variants or {})}
        fitted = set(algos) | {every_variant.get(a, a) for a in algos}

        def keep(table: Mapping[str, Mapping[str, Any]]) -> dict[str, dict[str, Any]]:
            return {name: dict(fields) for name, fields in table.items() if name in fitted}

        merged = keep(self.configs)
        for name, fields in (configs or {}).items():
            merged.setdefault(name, {}).update(fields)
        return dataclasses.replace(
            self,
            algos=algos,
            configs=merged,
            variants={v: a for v, a in every_variant.items() if v in algos},
            budgets={name: steps for name, steps in self.budgets.items() if name in fitted},
            settings=tuple(
                dataclasses.replace(setting, configs=keep(setting.configs))
                for setting in self.settings
            ),
            baselines=False,
            trials=self.trials if trials is None else trials,
        )

    def cells(self, pattern: str | None = None) -> list[Cell]:
        """All cells in a fixed order (setting, data kind, seed); optionally only ids matching
        the shell-style ``pattern`` (``fnmatch``, e.g. ``"*/myopic/*"``)."""
        # The runner loads pandas: imported when cells are built, so that reading a protocol
        # (`irl-bench sweep --list`, the command line's start) does not.
        from irl_bench.experiment.runner import RunSpec, RunSpecError

        cells = []
        fitted = {*self.algos, *(self.variants.get(name, name) for name in self.algos)}
        for setting in self.settings:
            configs = _merge_configs(self.configs, setting.configs)
            for name in sorted(fitted & set(self.tuned)):  # tuned settings, then overrides
                configs[name] = {**self.tuned[name], **configs.get(name, {})}
            for data_policy in self.data_policies:
                for seed in self.seeds:
                    cell_id = f"{self.name}/{data_policy}/{setting.name}/seed{seed}"
                    seed_id = shared_cell_id(self.cells_of, cell_id) if self.cells_of else cell_id
                    if pattern is not None and not fnmatch.fnmatchcase(cell_id, pattern):
                        continue
                    try:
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
                            seed=cell_seed(seed_id),
                            run_id=cell_id,
                            demos_path=setting.demos_path,
                            configs=configs,
                            variants=dict(self.variants),
                            baselines=self.baselines,
                            budget=self.budget,
                            budgets=dict(self.budgets),
                        )
                    except RunSpecError as error:  # parse_protocol checks what RunSpec does
                        raise ProtocolError(
                            f"protocol {self.source}: cell {cell_id}: {error}"
                        ) from None
                    cells.append(
                        Cell(
                            id=cell_id,
                            protocol=self.name,
                            setting=setting.name,
                            data_policy=data_policy,
                            layout_seed=seed,
                            spec=spec,
                            expected_rows=self.trials * len(spec.estimators),
                            seed_id=seed_id,
                        )
                    )
        return cells


def check_size(protocol: Protocol) -> None:
    """Refuse a protocol of more than :data:`MAX_CELLS` cells, :data:`MAX_TRIALS` trials
    or :data:`MAX_FITS` fits, with the estimate, before anything is built."""
    n_cells = len(protocol.settings) * len(protocol.data_policies) * len(protocol.seeds)
    fits = n_cells * protocol.trials * protocol.n_estimators
    estimate = (
        f"{len(protocol.settings):,} settings x {len(protocol.data_policies)} data kinds x "
        f"{len(protocol.seeds):,} seeds = {n_cells:,} cells, x {_count(protocol.trials)} trials "
        f"x {protocol.n_estimators} estimators = {_count(fits)} fits"
    )
    if protocol.trials > MAX_TRIALS:
        raise ProtocolError(
            f"protocol {protocol.source} [protocol]: trials = {_count(protocol.trials)}: "
            f"{estimate}; at most {MAX_TRIALS:,} trials (irl_bench.experiment.protocol.MAX_TRIALS)"
        )
    if n_cells > MAX_CELLS:
        raise ProtocolError(
            f"protocol {protocol.source}: {estimate}; at most {MAX_CELLS:,} cells "
            "(irl_bench.experiment.protocol.MAX_CELLS): split it into several protocols"
        )
    if fits > MAX_FITS:
        raise ProtocolError(
            f"protocol {protocol.source}: {estimate}; at most {MAX_FITS:,} fits (results "
            "rows, irl_bench.experiment.protocol.MAX_FITS): split it into several protocols"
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


def _count(n: int) -> str:
    """``1,000,000,000``; a number of hundreds of digits is described instead."""
    return f"{n:,}" if n.bit_length() <= 64 else defaults.shown(n)


def _format_number(value: float) -> str:
    return str(int(value)) if value == int(value) else repr(value)


def _merge_configs(
    base: Mapping[str, Mapping[str, Any]], extra: Mapping[str, Mapping[str, Any]]
) -> dict[str, dict[str, Any]]:
    merged = {algo: dict(values) for algo, values in base.items()}
    for algo, values in extra.items():
        merged.setdefault(algo, {}).update(values)
    return merged
