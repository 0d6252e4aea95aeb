"""The leaderboard's numbers, computed from merged rows (:mod:`irl_bench.reports.rows`):
per-group summaries and the paper statistics of every table.  Renderers
(:mod:`~irl_bench.reports.markdown`, :mod:`~irl_bench.reports.latex`,
:mod:`~irl_bench.reports.html`, :mod:`~irl_bench.reports.figures`) only format them.

Summaries
---------
A *run* (one ``run_id``: one layout, one data set, J trials) is the unit: trials of a run
share the data and the initialisation, so they are not independent.  For a group
(protocol x setting x data kind x estimator) with run means ``x_1..x_n`` (each the mean
of its trials' ``paper_total``): ``mean``, ``se2`` (2 standard errors) and the percentile
bootstrap interval of the mean resampling runs (:func:`irl_bench.stats.mean_se2`,
:func:`irl_bench.stats.bootstrap_interval`, seeded from the group's key, so an interval
does not depend on what else is in the file).  The ``all`` rows (every setting and data
kind) weigh every run equally and take the *layout seed* as the unit (a seed's value is
the mean of its runs), since runs on one layout are correlated.

Tables are ordered as the reference study presents them
(:mod:`irl_bench.studies.digiovanni2020.paper`); other names follow alphabetically.
"""

from __future__ import annotations

import functools
from collections.abc import Iterable, Iterator, Sequence
from dataclasses import dataclass

import numpy as np
import pandas as pd

from irl_bench import evaluation, stats
from irl_bench.defaults import BASELINES
from irl_bench.reports.order import preferred as preferred_estimators
from irl_bench.reports.rows import LeaderboardError
from irl_bench.studies.digiovanni2020.paper import (
    DATA_ORDER,
    SETTING_ORDER,
    SHORT_NAMES,
)

ALL = "all"
"""Setting and data-kind label of the aggregate over every setting and data kind."""


def summary_columns() -> tuple[str, ...]:
    """Metrics whose mean over runs is reported beside ``paper_total``: the registry's
    summary metrics (:func:`irl_bench.evaluation.summary_metrics`, a metric registered at
    run time included), then ``fit_seconds``."""
    return (*evaluation.summary_metrics(), "fit_seconds")


def summary_means() -> tuple[str, ...]:
    """:func:`summary_columns` in the order of ``summary.csv``: the headline metric
    (:data:`irl_bench.stats.DEFAULT_METRIC`) first, then the others."""
    columns = summary_columns()
    lead = stats.DEFAULT_METRIC
    return (lead, *(c for c in columns if c != lead)) if lead in columns else columns


# --------------------------------------------------------------------------- summaries


def run_means(rows: pd.DataFrame) -> pd.DataFrame:
    """Per (run, estimator): trial counts, means of the metrics and 2 s.e. over trials."""
    keys = ["protocol", "setting", "data_policy", "layout_seed", "run_id", "algo"]
    grouped = rows.groupby(keys, sort=False)
    frame = grouped[["paper_total", *summary_means()]].mean()
    frame["n_trials"] = grouped.size()
    sd = grouped["paper_total"].std(ddof=1).fillna(0.0)
    frame["se2_trials"] = 2.0 * sd / np.sqrt(frame["n_trials"])
    return frame.reset_index()


def shared_runs(runs: pd.DataFrame) -> pd.DataFrame:
    """The rows of :func:`run_means` whose run every estimator of its group has
    (group: protocol, setting, data kind), so that estimators are compared on the same
    runs only."""
    keys = ["protocol", "setting", "data_policy"]
    n_algos = runs.groupby(keys)["algo"].transform("nunique")
    n_have = runs.groupby([*keys, "run_id"])["algo"].transform("nunique")
    return runs[n_have == n_algos]


TABLE_METRIC = "paper_total"
"""The metric the leaderboard's tables report by default (the paper's total reward);
``irl-bench leaderboard --metric`` chooses another (:func:`table_metrics`)."""


def table_metrics() -> tuple[str, ...]:
    """The metrics the tables can report: :data:`TABLE_METRIC` and every summary metric
    of the registry (:func:`irl_bench.evaluation.summary_metrics`).  The marks go to the
    best mean: the highest, or the lowest for a metric registered as better when lower
    (``regret``, ``epic``: :attr:`irl_bench.evaluation.Metric.higher_is_better`)."""
    return tuple(dict.fromkeys((TABLE_METRIC, *evaluation.summary_metrics())))


def summarize(
    rows: pd.DataFrame, n_boot: int = stats.N_BOOTSTRAP, metric: str = TABLE_METRIC
) -> pd.DataFrame:
    """The leaderboard: one row per protocol x setting x data kind x estimator, plus the
    ``all`` x ``all`` aggregate per protocol (see the module docstring).  Each group
    uses only the runs every estimator of the group has (:func:`shared_runs`), and the
    ``all`` rows of a protocol only the runs every estimator of the protocol has.  The
    tables' ``metric`` gets a ``se2_<metric>`` column beside its mean (``paper_total``
    always has one)."""
    runs = run_means(rows)
    records = []
    for (protocol, setting, data, algo), group in shared_runs(runs).groupby(
        ["protocol", "setting", "data_policy", "algo"], sort=False
    ):
        records.append(_summary_record(protocol, setting, data, algo, group, group, n_boot, metric))
    every = shared_runs(runs.assign(setting=ALL, data_policy=ALL)).index
    pooled = runs.loc[every]
    for (protocol, algo), group in pooled.groupby(["protocol", "algo"], sort=False):
        units = group.groupby("layout_seed")[["paper_total", *summary_means()]].mean()
        records.append(_summary_record(protocol, ALL, ALL, algo, group, units, n_boot, metric))
    return sort_groups(pd.DataFrame.from_records(records))


def _summary_record(protocol, setting, data, algo, runs, units, n_boot, metric) -> dict:
    values = units["paper_total"].to_numpy(dtype=float)
    mean, se2 = stats.mean_se2(values)
    low, high = stats.bootstrap_interval(values, f"{protocol}/{data}/{setting}/{algo}", n_boot)
    record = {
        "protocol": protocol,
        "setting": setting,
        "data_policy": data,
        "algo": algo,
        "n_units": int(values.size),
        "n_runs": int(len(runs)),
        "n_rows": int(runs["n_trials"].sum()),
        "mean_paper_total": mean,
        "se2_paper_total": se2,
        "ci_low": low,
        "ci_high": high,
    }
    for name in summary_means():
        record[f"mean_{name}"] = float(units[name].mean())
    if metric != "paper_total":
        record[f"se2_{metric}"] = stats.mean_se2(units[metric].to_numpy(dtype=float))[1]
    return record


# --------------------------------------------------------------------------- order, labels


def ranks(values: Iterable[str], preferred: Sequence[str]) -> dict[str, int]:
    """Name -> rank: ``preferred`` in its order, others alphabetically after, ``all`` first."""
    order = {name: i for i, name in enumerate(preferred)}
    extra = sorted(v for v in set(values) if v not in order and v != ALL)
    order.update({name: len(preferred) + i for i, name in enumerate(extra)})
    order[ALL] = -1
    return order


def sort_groups(frame: pd.DataFrame) -> pd.DataFrame:
    """Rows sorted by protocol, then setting, data kind and estimator in the study's order
    (estimators: :func:`irl_bench.reports.order.preferred`)."""
    settings = ranks(frame["setting"], SETTING_ORDER)
    data = ranks(frame["data_policy"], DATA_ORDER)
    algos = ranks(frame["algo"], preferred_estimators())
    key = pd.DataFrame(
        {
            "p": frame["protocol"],
            "s": frame["setting"].map(settings),
            "d": frame["data_policy"].map(data),
            "a": frame["algo"].map(algos),
        }
    )
    order = key.sort_values(["p", "s", "d", "a"], kind="stable").index
    return frame.loc[order].reset_index(drop=True)


def ordered_groups(frame: pd.DataFrame) -> Iterator[tuple[tuple[str, str], pd.DataFrame]]:
    """((data kind, setting), rows) groups of ``frame`` in the study's order."""
    settings = ranks(frame["setting"], SETTING_ORDER)
    data = ranks(frame["data_policy"], DATA_ORDER)
    keys = sorted(
        set(zip(frame["data_policy"], frame["setting"], strict=True)),
        key=lambda k: (data[k[0]], settings[k[1]]),
    )
    for key in keys:
        yield key, frame[(frame["data_policy"] == key[0]) & (frame["setting"] == key[1])]


def data_kinds(frame: pd.DataFrame) -> list[str]:
    """The data kinds of ``frame`` (without ``all``): the study's first, then the others."""
    present = set(frame["data_policy"])
    return [d for d in DATA_ORDER if d in present] + sorted(present - set(DATA_ORDER) - {ALL})


def estimators(frame: pd.DataFrame) -> list[str]:
    """The estimators of ``frame`` in the leaderboard's order
    (:func:`irl_bench.reports.order.preferred`: ``--algos``, by default the study's), then
    the others by name."""
    present = set(frame["algo"])
    first = preferred_estimators()
    return [a for a in first if a in present] + sorted(present - set(first))


@functools.cache
def label(algo: str) -> str:
    """The estimator's name in tables and figures: the algorithm class's ``display_name``
    (every built-in sets one, a plugin may), else the paper's label for its estimators
    (:data:`~irl_bench.studies.digiovanni2020.paper.SHORT_NAMES`), else its name."""
    from irl_bench.algorithms import get  # the registry loads plugins: only when needed

    fallback = SHORT_NAMES.get(algo, algo)
    try:
        cls = get(algo)
    except Exception:  # not installed here, a variant, or a plugin that fails to load
        return fallback
    return str(getattr(cls, "display_name", "") or fallback)


def lookup(summary: pd.DataFrame, protocol: str, setting: str, data: str, algo: str):
    """The summary row of one group, or None."""
    hit = summary[
        (summary["protocol"] == protocol)
        & (summary["setting"] == setting)
        & (summary["data_policy"] == data)
        & (summary["algo"] == algo)
    ]
    return None if hit.empty else hit.iloc[0]


def main_protocol(summary: pd.DataFrame, preferred: str) -> str | None:
    """The protocol the figures and the reproduction are drawn for: ``preferred`` if the
    rows have it, else the first protocol (never ``adhoc``), else None."""
    protocols = [p for p in summary["protocol"].unique() if p != "adhoc"]
    if preferred in protocols:
        return preferred
    return protocols[0] if protocols else None


# --------------------------------------------------------------------------- paper statistics

STAT_METRICS = ("normalized_return", "paper_total")
"""Metrics of the paper statistics: the normalised return (comparable across protocols)
and the paper's own total reward."""

STAT_COLUMNS = (
    "protocol",
    "metric",
    "data_policy",
    "setting",
    "algo",
    "baseline",
    "n_runs",
    "n_strata",
    "mean",
    "mean_low",
    "mean_high",
    "iqm",
    "iqm_low",
    "iqm_high",
    "best",
    "n_runs_vs_best",
    "diff_vs_best",
    "diff_vs_best_low",
    "diff_vs_best_high",
    "p_value_vs_best",
    "p_holm_vs_best",
    "mark",
    "reference",
    "n_runs_vs_reference",
    "diff_vs_reference",
    "diff_vs_reference_low",
    "diff_vs_reference_high",
    "p_value_vs_reference",
    "p_holm_vs_reference",
    "holm_family",
    "smallest_p_holm",
)
"""Columns of ``statistics.csv``: one row per protocol x metric x table x estimator.

Every comparison of a table uses its ``n_runs`` runs (those all its estimators have):
``*_vs_best`` against the table's best IRL estimator by mean (the marks), ``*_vs_reference``
against ``reference`` (``--reference``, default the best); ``diff_*`` is the mean per-run
difference with its paired stratified bootstrap interval, ``p_value_*`` the raw two-sided
Wilcoxon signed-rank p-value, ``p_holm_*`` Holm's correction over the family of the IRL
estimators' comparisons (NaN for a ``baseline`` row, which is not in the family).
``holm_family`` is the size of the family against the best, ``smallest_p_holm`` the
smallest Holm-corrected p-value ``n_runs`` runs can give in it
(:func:`irl_bench.stats.smallest_holm_p`): at least ``alpha``, no estimator can differ
significantly from the best."""


@dataclass(frozen=True)
class PaperStatistics:
    """The statistics of :mod:`irl_bench.stats` for every table of the leaderboard."""

    table: pd.DataFrame
    """:data:`STAT_COLUMNS` (``statistics.csv``)."""
    improvement: pd.DataFrame
    """P(X > Y) for every ordered pair of every table (``improvement.csv``)."""
    profiles: dict[str, pd.DataFrame]
    """Protocol -> performance profiles of the normalised return over all its shared runs."""
    skipped: tuple[str, ...]
    """Tables with no run shared by all their estimators (no statistics)."""


def check_reference(rows: pd.DataFrame, reference: str | None) -> None:
    """Refuse a ``--reference`` estimator that no row has."""
    if reference is None:
        return
    present = sorted(set(rows["algo"].astype(str)))
    if reference not in present:
        raise LeaderboardError(
            f"reference estimator '{reference}' is not in the results; available: "
            + ", ".join(present)
        )


def paper_statistics(
    rows: pd.DataFrame,
    *,
    reference: str | None = None,
    n_boot: int = stats.N_BOOTSTRAP,
    metrics: Sequence[str] = STAT_METRICS,
) -> PaperStatistics:
    """Mean and IQM with stratified bootstrap intervals, paired differences against the
    best IRL estimator by mean (the marks) and against ``reference`` (default, and where
    the reference lacks the table's runs: that best), with raw and Holm-corrected Wilcoxon
    p-values (the Holm family: the IRL estimators' comparisons, the true-theta and
    random-theta baselines excluded), P(X > Y) and profiles
    (:func:`irl_bench.stats.compare`) for each protocol x metric, per data kind x setting
    and over all of a protocol's runs (``all``), each on the runs its estimators share;
    ``metrics``: the metrics computed (by default :data:`STAT_METRICS`; the leaderboard
    adds the tables' metric)."""
    check_reference(rows, reference)
    tables, pairs, skipped = [], [], []
    profiles: dict[str, pd.DataFrame] = {}
    for protocol in sorted(set(rows["protocol"])):
        part = rows[rows["protocol"] == protocol]
        groups = [(ALL, ALL, part)] + [
            (data, setting, block)
            for (data, setting), block in part.groupby(["data_policy", "setting"], sort=True)
        ]
        for metric in metrics:
            for data, setting, block in groups:
                algos = set(block["algo"])
                ref = reference if reference in algos else None
                # The baselines bound the scale; the marks and the default reference go
                # to the best IRL estimator.
                candidates = sorted(algos - set(BASELINES)) or None
                try:
                    result = stats.compare(
                        block,
                        metric,
                        reference=ref,
                        candidates=candidates,
                        n_boot=n_boot,
                        seed_key=f"{protocol}/{data}/{setting}",
                        higher_is_better=evaluation.higher_is_better(metric),
                    )
                except ValueError as error:
                    skipped.append(f"{protocol}/{data}/{setting} ({metric}): {error}")
                    continue
                where = {
                    "protocol": protocol,
                    "metric": metric,
                    "data_policy": data,
                    "setting": setting,
                }
                tables.append(_stat_records(result, where))
                pairs.append(result.improvement.assign(**where))
                if data == ALL and metric == "normalized_return":
                    # in the leaderboard's order, which the figures' legends follow
                    rank = ranks(result.profiles["algo"], preferred_estimators())
                    order = np.argsort(result.profiles["algo"].map(rank).to_numpy(), kind="stable")
                    profiles[protocol] = result.profiles.iloc[order].reset_index(drop=True)
    table = (
        pd.concat(tables, ignore_index=True) if tables else pd.DataFrame(columns=list(STAT_COLUMNS))
    )
    improvement = pd.concat(pairs, ignore_index=True) if pairs else pd.DataFrame()
    if not improvement.empty:
        front = ["protocol", "metric", "data_policy", "setting"]
        improvement = improvement[front + [c for c in improvement.columns if c not in front]]
    return PaperStatistics(table, improvement, profiles, tuple(skipped))


def _stat_records(result: stats.Comparison, where: dict) -> pd.DataFrame:
    """One frame of :data:`STAT_COLUMNS` for one :class:`irl_bench.stats.Comparison`."""
    frame = result.aggregates.copy()
    frame["baseline"] = frame["algo"].isin(list(BASELINES))
    against = {
        "best": result.marks.set_index("algo"),
        "reference": result.differences.set_index("algo"),
    }
    for target, tests in against.items():
        other = result.marks["best"].iloc[0] if target == "best" else result.reference
        frame[target] = other
        mine = frame["algo"] != other
        n_runs = tests["n_runs"] if target == "reference" else frame.set_index("algo")["n_runs"]
        frame[f"n_runs_vs_{target}"] = frame["algo"].map(n_runs).where(mine)
        frame[f"diff_vs_{target}"] = frame["algo"].map(tests["mean_diff"]).where(mine)
        frame[f"diff_vs_{target}_low"] = frame["algo"].map(tests["low"]).where(mine)
        frame[f"diff_vs_{target}_high"] = frame["algo"].map(tests["high"]).where(mine)
        frame[f"p_value_vs_{target}"] = frame["algo"].map(tests["p_value"]).where(mine)
        frame[f"p_holm_vs_{target}"] = frame["algo"].map(tests["p_holm"]).where(mine)
    frame["mark"] = frame["algo"].map(result.marks.set_index("algo")["mark"]).fillna("")
    family = int(result.marks["n_family"].iloc[0])
    frame["holm_family"] = family
    frame["smallest_p_holm"] = [stats.smallest_holm_p(int(n), family) for n in frame["n_runs"]]
    for key, value in where.items():
        frame[key] = value
    order = ranks(frame["algo"], preferred_estimators())
    frame = frame.iloc[np.argsort(frame["algo"].map(order).to_numpy(), kind="stable")]
    return frame[list(STAT_COLUMNS)].reset_index(drop=True)


def marks_of(
    stats_table: pd.DataFrame | None, protocol: str, metric: str, data: str, setting: str
) -> dict[str, str]:
    """Estimator -> mark ("best", "tie" or "") of one statistics table."""
    if stats_table is None or stats_table.empty:
        return {}
    part = stats_table[
        (stats_table["protocol"] == protocol)
        & (stats_table["metric"] == metric)
        & (stats_table["data_policy"] == data)
        & (stats_table["setting"] == setting)
    ]
    return dict(zip(part["algo"], part["mark"], strict=True))


def stat_block(
    stats_table: pd.DataFrame | None, protocol: str, metric: str, data: str, setting: str
) -> pd.DataFrame:
    """The rows of one statistics table, indexed by estimator (empty if there is none)."""
    if stats_table is None or stats_table.empty:
        return pd.DataFrame(columns=list(STAT_COLUMNS)).set_index("algo")
    part = stats_table[
        (stats_table["protocol"] == protocol)
        & (stats_table["metric"] == metric)
        & (stats_table["data_policy"] == data)
        & (stats_table["setting"] == setting)
    ]
    return part.set_index("algo")
