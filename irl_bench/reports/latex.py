r"""The leaderboard's LaTeX: one file per table, and ``tables.tex`` holding them all.

Files (``-<protocol>`` and ``-<data kind>`` with every character but letters, digits,
``_ . -`` replaced by ``_``):

- ``table-<protocol>-all.tex``: the tables' metric (``--metric``, default the total
  reward ``paper_total``) over every setting and data kind;
- ``table-<protocol>-<data kind>.tex``: the same per setting, one table per data kind;
- ``table-<protocol>-statistics.tex``: the paper statistics of the normalised return;
- ``table-<protocol>-reproduction.tex``: the study's comparison with the published means
  (:func:`irl_bench.studies.digiovanni2020.report.latex_table`), unless
  ``--no-reproduction``;
- ``tables.tex``: every table above, in this order, one after the other (the files'
  bytes concatenated, without their repeated header), so ``\input{tables}`` needs no path
  to the others.

Every table is set by :mod:`irl_bench.reports.latex_layout` in ``table*`` floats no wider
than ``article``'s text (long ones split over several floats); estimators are in the
leaderboard's order (``--algos``) under their display names
(:func:`irl_bench.reports.tables.label`).  All captions are written by :func:`caption`.
"""

from __future__ import annotations

import math
import re

import pandas as pd

from irl_bench import evaluation
from irl_bench.defaults import BASELINES
from irl_bench.reports import escape
from irl_bench.reports.access import access_cells
from irl_bench.reports.generated import GENERATED
from irl_bench.reports.latex_layout import Column, Row, Table, render
from irl_bench.reports.outputs import Report
from irl_bench.reports.tables import (
    ALL,
    TABLE_METRIC,
    data_kinds,
    estimators,
    label,
    lookup,
    marks_of,
    stat_block,
)
from irl_bench.reports.text import ALPHA, BASELINE_NAMES, LEVEL, power_note, tex_setting
from irl_bench.studies.digiovanni2020 import report as study
from irl_bench.studies.digiovanni2020.paper import PROTOCOL as STUDY

LEVEL_TEX = LEVEL.replace("%", "\\%")
"""The coverage of the intervals in LaTeX (``95\\%``)."""

HEADER = [f"% {GENERATED}", "% requires \\usepackage{booktabs}", ""]
"""The first lines of every file."""

METRIC_NAMES = {
    "paper_total": "total reward",
    "expected_return": "expected return",
    "normalized_return": "normalised return",
    "regret": "regret",
    "policy_agreement": "policy agreement",
    "epic": "EPIC distance",
    "reward_corr": "reward correlation",
}
"""How captions name the built-in metrics (others: their column name)."""


def metric_name(metric: str) -> str:
    """The metric in a caption (LaTeX)."""
    return METRIC_NAMES.get(metric, f"\\texttt{{{escape.latex(metric)}}}")


def _lower(metric: str) -> str:
    """``" (lower is better; bold: the lowest)"`` for a metric better when lower."""
    return "" if evaluation.higher_is_better(metric) else " (lower is better; bold: the lowest)"


def caption(kind: str, protocol: str, **facts: object) -> str:
    """Every caption of the leaderboard's tables (LaTeX), by ``kind``:

    - ``"settings"``: a metric table (``metric``; ``data``: a data kind or ``all``;
      ``counts``: per row, its runs and the size of its Holm family);
    - ``"statistics"``: the paper statistics (``n_runs``: the runs all estimators share,
      ``family``: the Holm family's size, ``reference`` and ``best``).
    """
    where = f"protocol \\texttt{{{escape.latex(protocol)}}}"
    if kind == "settings":
        data, metric = str(facts["data"]), str(facts["metric"])
        counts = list(facts.get("counts", []))  # type: ignore[call-overload]
        what = "every setting and data kind" if data == ALL else f"{escape.latex(data)} data"
        unit = "layout seeds" if data == ALL else "runs"
        return (
            f"Mean {metric_name(metric)}{_lower(metric)} over {unit}, {what}, {where}; Runs: "
            "the runs every "
            "estimator of the row has, the only ones compared, by every comparison of the "
            f"row. {_tex_how(counts, bool(facts.get('baselines', True)))}"
        )
    if kind == "statistics":
        n_runs, family = int(facts["n_runs"]), int(facts["family"])  # type: ignore[call-overload]
        reference, best = str(facts["reference"]), str(facts["best"])
        return (
            "Normalised return (1 = optimal policy, 0 = uniform policy), "
            f"{where}, over the {n_runs} runs all estimators share, used by every comparison: "
            f"mean and interquartile mean (IQM) with {LEVEL_TEX} stratified bootstrap "
            f"intervals, the mean per-run difference to {escape.latex(label(reference))} with "
            f"its {LEVEL_TEX} paired stratified bootstrap interval, and the two-sided Wilcoxon "
            f"signed-rank $p$ of that difference, Holm-corrected over the {family} comparisons "
            "of the IRL estimators"
            + (
                f" (the {escape.latex(BASELINE_NAMES)} baselines are not in the family)"
                if facts.get("baselines", True)
                else ""
            )
            + ". Bold: best IRL estimator by mean; $^{\\dagger}$: not significantly "
            f"different from it ($p \\ge {ALPHA}$ after the same correction"
            + (
                ")."
                if best == reference
                else f"; those $p$ against {escape.latex(label(best))} are "
                "\\texttt{p\\_holm\\_vs\\_best} in \\texttt{statistics.csv})."
            )
            + "".join(
                " " + escape.latex(n) for n in [power_note([n_runs], family, tie="a dagger")] if n
            )
        )
    raise ValueError(f"no caption of kind {kind!r}")


def _tex_how(counts: list[tuple[int, int]], baselines: bool = True) -> str:
    """Caption text shared by the comparison tables: the paired interval, the marks, the
    Holm family (naming the baselines left out of it when the table has them) and, where
    the runs cannot reach significance, the note saying so."""
    notes = [
        power_note([n for n, f in counts if f == family], family, tie="a dagger")
        for family in sorted({f for _, f in counts})
    ]
    return (
        f"Beside each mean: the {LEVEL_TEX} interval of its mean per-run difference to the "
        "row's best, a paired stratified bootstrap (not corrected for the number of "
        "comparisons). Bold: "
        "best IRL estimator by mean; $^{\\dagger}$: not significantly different from it "
        f"(two-sided Wilcoxon signed-rank test on paired run scores, $p \\ge {ALPHA}$ after "
        "Holm's correction over the IRL estimators' comparisons"
        + (
            f"; the {escape.latex(BASELINE_NAMES)} baselines are not in the family)."
            if baselines
            else ")."
        )
        + "".join(" " + escape.latex(note) for note in notes if note)
    )


def digits_for(values: pd.Series) -> int:
    """Decimals of a table's numbers, from the largest: none from 100 up (total rewards),
    one from 10, two from 2, three below (normalised returns, correlations, EPIC)."""
    finite = values[values.notna()].abs()
    largest = float(finite.max()) if len(finite) else 0.0
    return 0 if largest >= 100 else 1 if largest >= 10 else 2 if largest >= 2 else 3


def marked_cell(
    mean: float, se2: float, mark: str, digits: int, stat: pd.Series | None = None
) -> str:
    r"""``$mean$`` (bold for the best, a dagger for a tie) and, but for the best, beside it
    in small type the interval of its paired difference to the best (``stat``: the
    estimator's row of the statistics table); without ``stat``, ``$mean \pm se2$``.  The
    point difference is left out: it is the mean less the best's."""
    if math.isnan(mean):
        return "--"
    body = f"{mean:.{digits}f}"
    if stat is None and not math.isnan(se2):
        body += f" \\pm {se2:.{digits}f}"
    if mark == "best":
        body = f"\\mathbf{{{body}}}"
    elif mark == "tie":
        body = f"{body}^{{\\dagger}}"
    if stat is None or mark == "best" or math.isnan(stat["diff_vs_best"]):
        return f"${body}$"
    low, high = stat["diff_vs_best_low"], stat["diff_vs_best_high"]
    return f"${body}$\\,{{\\scriptsize$[{low:+.{digits}f}, {high:+.{digits}f}]$}}"


def setting_table(
    summary: pd.DataFrame,
    stats_table: pd.DataFrame | None,
    protocol: str,
    data: str,
    metric: str = TABLE_METRIC,
) -> Table:
    """One protocol and data kind: settings x estimators, the mean of ``metric`` with the
    paired interval of its difference to the row's best (best in bold, ties with a
    dagger, from ``stats_table``; without statistics, 2 s.e.)."""
    part = summary[summary["protocol"] == protocol]
    algos = estimators(part)
    block = part[part["data_policy"] == data]
    mean, se2 = f"mean_{metric}", f"se2_{metric}"
    digits = digits_for(block[mean])
    access = access_cells(summary, protocol, algos)
    rows = [Row(("Access", ""), tuple(access))] if access else []
    counts: list[tuple[int, int]] = []
    for setting in dict.fromkeys(block["setting"]):
        marks = marks_of(stats_table, protocol, metric, data, setting)
        stat = stat_block(stats_table, protocol, metric, data, setting)
        if len(stat):
            counts.append((int(stat["n_runs"].iloc[0]), int(stat["holm_family"].iloc[0])))
        cells = []
        for algo in algos:
            hit = lookup(summary, protocol, setting, data, algo)
            cells.append(
                "--"
                if hit is None
                else marked_cell(
                    float(hit[mean]),
                    float(hit.get(se2, math.nan)),
                    marks.get(algo, ""),
                    digits,
                    stat.loc[algo] if algo in stat.index else None,
                )
            )
        n_runs = int(block[block["setting"] == setting]["n_runs"].max())
        rows.append(Row((tex_setting(setting), str(n_runs)), tuple(cells)))
    return Table(
        keys=(Column("Setting", "l"), Column("Runs", "r")),
        columns=tuple(Column(escape.latex(label(a))) for a in algos),
        rows=tuple(rows),
        caption=caption(
            "settings",
            protocol,
            data=data,
            metric=metric,
            counts=counts,
            baselines=any(a in BASELINES for a in algos),
        ),
        label=f"tab:{escape.latex_label(protocol)}-{escape.latex_label(data)}",
    )


def _interval(value: float, low: float, high: float, mark: str = "") -> str:
    if mark == "best":
        text = f"\\mathbf{{{value:.3f}}}"
    elif mark == "tie":
        text = f"{value:.3f}^{{\\dagger}}"
    else:
        text = f"{value:.3f}"
    return f"${text}\\ [{low:.3f}, {high:.3f}]$"


def statistics_table(stats_table: pd.DataFrame | None, protocol: str) -> Table | None:
    """The pooled paper statistics of the normalised return of one protocol, or None."""
    if stats_table is None or stats_table.empty:
        return None
    part = stats_table[
        (stats_table["protocol"] == protocol)
        & (stats_table["metric"] == "normalized_return")
        & (stats_table["setting"] == ALL)
        & (stats_table["data_policy"] == ALL)
    ]
    if part.empty:
        return None
    reference = str(part["reference"].iloc[0])
    rows = []
    for record in part.itertuples(index=False):
        is_reference = record.algo == reference
        rows.append(
            Row(
                (escape.latex(label(record.algo)),),
                (
                    _interval(record.mean, record.mean_low, record.mean_high, record.mark),
                    _interval(record.iqm, record.iqm_low, record.iqm_high),
                    "--"
                    if is_reference
                    else _interval(
                        record.diff_vs_reference,
                        record.diff_vs_reference_low,
                        record.diff_vs_reference_high,
                    ),
                    "--" if is_reference else _tex_p(record.p_holm_vs_reference, record.baseline),
                ),
            )
        )
    return Table(
        keys=(Column("Estimator", "l"),),
        columns=(
            Column("Mean"),
            Column("IQM"),
            Column("Difference to " + escape.latex(label(reference))),
            Column("$p$"),
        ),
        rows=tuple(rows),
        caption=caption(
            "statistics",
            protocol,
            n_runs=int(part["n_runs"].iloc[0]),
            family=int(part["holm_family"].iloc[0]),
            reference=reference,
            best=str(part["best"].iloc[0]),
            baselines=bool(part["algo"].isin(list(BASELINES)).any()),
        ),
        label=f"tab:{escape.latex_label(protocol)}-statistics",
    )


def _tex_p(p: float, baseline: bool) -> str:
    """A Holm p-value in a LaTeX cell: ``--`` for none or a baseline (outside the family)."""
    return "--" if baseline or math.isnan(p) else f"{p:.2g}"


def file_key(text: str) -> str:
    """A protocol or data kind as part of a file name."""
    return re.sub(r"[^A-Za-z0-9_.-]", "_", text)


def tables(report: Report) -> dict[str, Table]:
    """File name -> table, in the order of ``tables.tex``."""
    summary, stats_table = report.summary, report.statistics.table
    out: dict[str, Table] = {}

    def add(protocol: str, part: str, table: Table | None) -> None:
        if table is None:
            return
        name = f"table-{file_key(protocol)}-{file_key(part)}.tex"
        number = 2
        while name in out:  # two names that differ only in replaced characters
            name = f"table-{file_key(protocol)}-{file_key(part)}-{number}.tex"
            number += 1
        out[name] = table

    for protocol in summary["protocol"].unique():
        part = summary[summary["protocol"] == protocol]
        for data in [d for d in (ALL, *data_kinds(part)) if d in set(part["data_policy"])]:
            add(protocol, data, setting_table(summary, stats_table, protocol, data, report.metric))
        add(protocol, "statistics", statistics_table(stats_table, protocol))
    if report.reproduction is not None:
        add(STUDY, "reproduction", study.latex_table(report.reproduction))
    return out


def output_files(report: Report) -> dict[str, bytes]:
    """``tables.tex`` and one ``table-*.tex`` per table."""
    bodies = {name: render(table) for name, table in tables(report).items()}
    files = {name: "\n".join([*HEADER, *body]).encode("utf-8") for name, body in bodies.items()}
    every = [line for body in bodies.values() for line in body]
    return {"tables.tex": "\n".join([*HEADER, *every]).encode("utf-8"), **files}
