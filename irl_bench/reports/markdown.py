"""The leaderboard's ``README.md``: sources and sweep logs, how every number is computed,
per protocol the mean total reward tables and the paper statistics, the study's figures and
reproduction (:mod:`irl_bench.studies.digiovanni2020.report`), and the hand-written notes."""

from __future__ import annotations

import math
from collections.abc import Sequence
from pathlib import Path

import pandas as pd

from irl_bench import stats
from irl_bench.experiment.sweep import sweep_log_path
from irl_bench.reports import escape
from irl_bench.reports.access import access_cells, access_lines
from irl_bench.reports.figure_data import FIGURE_CAPTIONS, figure_key
from irl_bench.reports.generated import GENERATED
from irl_bench.reports.outputs import Report
from irl_bench.reports.rows import read_sweep_log
from irl_bench.reports.tables import (
    ALL,
    STAT_METRICS,
    PaperStatistics,
    data_kinds,
    estimators,
    label,
    lookup,
    ordered_groups,
    stat_block,
    summary_means,
)
from irl_bench.reports.text import (
    ALPHA,
    FAMILY,
    LEVEL,
    NOT_APPLICABLE,
    PAIRED,
    STATS_METHODS,
    TIE_SIGN,
    fmt,
    markdown_table,
    marked,
    paired,
    power_note,
)
from irl_bench.studies.digiovanni2020 import report as study


def name(algo: str) -> str:
    """An estimator's display name (:func:`~irl_bench.reports.tables.label`) as Markdown text."""
    return escape.markdown(label(algo))


def render_readme(
    summary: pd.DataFrame,
    repro: pd.DataFrame | None,
    *,
    protocol: str | None,
    sources: Sequence[Path],
    n_rows: int,
    dropped: int,
    rows: pd.DataFrame,
    figures: dict[str, str],
    notes: str | None,
    notes_name: str = "NOTES.md",
    paper: PaperStatistics | None = None,
) -> str:
    """The leaderboard README (markdown)."""
    parts = [
        f"<!-- {GENERATED} -->",
        "# irl_bench leaderboard",
        "",
        f"*This file is {GENERATED}: rerun `python -m irl_bench leaderboard --results ... "
        "--out <this folder>` to update it."
        + (
            f" Hand-written notes live in {escape.markdown_code(notes_name)} and are copied "
            "below verbatim.*"
            if notes
            else "*"
        ),
        "",
        "## Sources",
        "",
        f"{n_rows} result rows from "
        + ", ".join(escape.markdown_code(p.as_posix()) for p in sources)
        + ".",
    ]
    if dropped:
        parts.append(f"{dropped} duplicate rows (same run_id, trial and algo) were dropped.")
    versions = sorted(set(rows["irl_bench_version"].astype(str)) - {""})
    shas = sorted({s[:10] for s in rows["git_sha"].astype(str)} - {""})
    parts.append(
        f"irl_bench versions: {escape.markdown(', '.join(versions)) or 'unknown'}; "
        f"commits: {escape.markdown(', '.join(shas)) or 'unknown'}."
    )
    for source in sources:
        log = sweep_log_path(source)
        if log.is_file():
            runs = [r for r in read_sweep_log(log) if r.get("completed")]
            if runs:
                parts += [
                    "",
                    f"Sweeps that wrote {escape.markdown_code(source.as_posix())} "
                    f"(from {escape.markdown_code(log.name)}):",
                    "",
                ]
                parts.append(
                    markdown_table(
                        [
                            "protocol",
                            "executor",
                            "workers",
                            "CPUs",
                            "cells run",
                            "skipped",
                            "failed",
                            "wall time (s)",
                        ],
                        [
                            [
                                escape.markdown(r["protocol"]),
                                escape.markdown(r["executor"]),
                                str(r["workers"]),
                                str(r.get("cpu_count", "")),
                                str(r["completed"]),
                                str(r["skipped"]),
                                str(r["failed"]),
                                f"{r['wall_seconds']:.1f}",
                            ]
                            for r in runs
                        ],
                    )
                )
    parts += [
        "",
        "## How the numbers are computed",
        "",
        study.score_definition() + " A run is one layout, one data set and J trials. Means "
        "are over runs (each the mean of its J trials). `summary.csv` holds every figure, "
        "and the other metrics' means, with 2 standard errors over runs and a "
        f"{LEVEL} percentile bootstrap interval ({stats.N_BOOTSTRAP} resamples of runs, "
        "seeded); the tables below print instead each estimator's paired difference to the "
        "best, since the spread between layouts, common to all estimators, dominates those. "
        "The `all` aggregate weighs every run equally and uses the layout seed as "
        "the unit (a seed's value is the mean of its runs). "
        "Every table compares its estimators on the runs they all have (the `runs` column), "
        f"every comparison of the table on the same runs; in each, **bold** is the best IRL "
        f"estimator by mean and {TIE_SIGN} marks an estimator not significantly different "
        "from it (Holm-corrected Wilcoxon signed-rank test on the paired run scores, "
        f"p >= {ALPHA}; {FAMILY}).",
        "",
        STATS_METHODS,
    ]
    stats_table = paper.table if paper is not None else None
    for proto in summary["protocol"].unique():
        parts += protocol_section(summary, proto, stats_table)
        parts += access_lines(rows, proto)
        if paper is not None:
            parts += stats_section(paper, proto, figures)
    if paper is not None and paper.skipped:
        parts += ["", "Tables without statistics (no run shared by all their estimators):", ""]
        parts += [f"- {line}" for line in paper.skipped]
    if protocol is not None:
        parts += study.readme_figures(protocol, figures)
    if repro is not None:
        parts += study.readme_section(repro, protocol)
    if notes:
        parts += [
            "",
            "## Notes",
            "",
            f"<!-- copied verbatim from {notes_name} -->",
            "",
            notes.rstrip(),
        ]
    return "\n".join(parts) + "\n"


def stats_section(paper: PaperStatistics, protocol: str, figures: dict[str, str]) -> list[str]:
    """README: the pooled statistics, the IQM per data kind x setting, P(X > Y)."""
    table = paper.table[paper.table["protocol"] == protocol]
    parts: list[str] = []
    for metric in STAT_METRICS:
        pooled = table[
            (table["metric"] == metric) & (table["setting"] == ALL) & (table["data_policy"] == ALL)
        ]
        if pooled.empty:
            continue
        digits = 3 if metric == "normalized_return" else 0
        n_runs = int(pooled["n_runs"].iloc[0])
        best = str(pooled["best"].iloc[0])
        reference = str(pooled["reference"].iloc[0])
        family = int(pooled["holm_family"].iloc[0])
        parts += [
            "",
            f"### Statistics of {escape.markdown_code(metric)} over the {n_runs} runs all "
            "estimators share",
            "",
            f"Every comparison of this table uses the same {n_runs} runs. {LEVEL} stratified "
            f"bootstrap intervals in brackets; differences are to the best, {name(best)}"
            + ("" if reference == best else f", and to the reference, {name(reference)}")
            + f"; the interval of a difference is a {PAIRED}; p is the two-sided Wilcoxon "
            f"signed-rank p, Holm-corrected over the {family} comparisons of the family; "
            f"{FAMILY}.",
            "",
        ]
        header = ["estimator", "runs", "mean", "IQM", f"difference to {name(best)}", "Holm p"]
        if reference != best:
            header += [f"difference to {name(reference)}", "Holm p vs reference"]
        body = []
        for record in pooled.itertuples(index=False):
            row = [
                marked(name(record.algo), record.mark),
                str(record.n_runs),
                f"{fmt(record.mean, digits)} [{fmt(record.mean_low, digits)}, "
                f"{fmt(record.mean_high, digits)}]",
                f"{fmt(record.iqm, digits)} [{fmt(record.iqm_low, digits)}, "
                f"{fmt(record.iqm_high, digits)}]",
            ]
            for target in ("best", "reference") if reference != best else ("best",):
                row += [
                    paired(
                        getattr(record, f"diff_vs_{target}"),
                        getattr(record, f"diff_vs_{target}_low"),
                        getattr(record, f"diff_vs_{target}_high"),
                        digits,
                    ),
                    p_text(getattr(record, f"p_holm_vs_{target}"), record.baseline),
                ]
            body.append(row)
        parts.append(markdown_table(header, body))
        note = power_note([n_runs], family)
        if note:
            parts += ["", note]
        if metric != "normalized_return":
            continue
        groups = table[(table["metric"] == metric) & (table["setting"] != ALL)]
        if not groups.empty:
            algos = estimators(groups)
            parts += [
                "",
                f"IQM of {escape.markdown_code(metric)} [{LEVEL} interval] per data kind and "
                "setting, on the runs the estimators of each row share (`runs`; every "
                f"comparison of a row uses them); marks against the row's best; {FAMILY}:",
                "",
            ]
            body = []
            counts = []
            for (data, setting), block in ordered_groups(groups):
                by_algo = block.set_index("algo")
                row = [escape.markdown(data), escape.markdown(setting)]
                row.append(str(int(block["n_runs"].iloc[0])))
                counts.append((int(block["n_runs"].iloc[0]), int(block["holm_family"].iloc[0])))
                for algo in algos:
                    if algo not in by_algo.index:
                        row.append("–")
                        continue
                    hit = by_algo.loc[algo]
                    row.append(
                        marked(
                            f"{fmt(hit['iqm'], 3)} [{fmt(hit['iqm_low'], 3)}, "
                            f"{fmt(hit['iqm_high'], 3)}]",
                            hit["mark"],
                        )
                    )
                body.append(row)
            parts.append(markdown_table(["data", "setting", "runs", *map(name, algos)], body))
            parts += power_notes(counts, " (rows with that count)")
        pairs = paper.improvement
        pairs = pairs[
            (pairs["protocol"] == protocol)
            & (pairs["metric"] == metric)
            & (pairs["setting"] == ALL)
            & (pairs["data_policy"] == ALL)
        ]
        if not pairs.empty:
            algos = estimators(pooled)
            lookup = {(r.algo_x, r.algo_y): r for r in pairs.itertuples(index=False)}
            counts = sorted(set(pairs["n_runs"].astype(int)))
            runs = (
                f"each pair on the {counts[0]} runs it shares"
                if len(counts) == 1
                else "each pair on the runs it shares (the count beside each value)"
            )
            parts += [
                "",
                f"P(row > column) on `normalized_return` [{LEVEL} interval], {runs}:",
                "",
            ]
            body = []
            for x in algos:
                row = [name(x)]
                for y in algos:
                    hit = lookup.get((x, y))
                    row.append(
                        "–"
                        if hit is None
                        else f"{hit.prob:.2f} [{hit.low:.2f}, {hit.high:.2f}]"
                        + ("" if len(counts) == 1 else f" ({hit.n_runs} runs)")
                    )
                body.append(row)
            parts.append(markdown_table(["P(X > Y)", *map(name, algos)], body))
    for kind, what in FIGURE_CAPTIONS.items():
        key = figure_key(kind, protocol)
        if key in figures:
            parts += ["", f"![{what} of {escape.markdown(protocol)}]({figures[key]})"]
    return parts


def p_text(p: float, baseline: bool) -> str:
    """A Holm p-value as a table prints it: ``–`` for none, ``baseline`` for an estimator
    outside the Holm family."""
    if baseline:
        return "baseline"
    return "–" if p is None or math.isnan(p) else f"{p:.2g}"


def power_notes(counts: Sequence[tuple[int, int]], where: str = "") -> list[str]:
    """README lines: :func:`~irl_bench.reports.text.power_note` for each Holm family size
    among ``counts`` ((runs, family size) of each row); none when every row can reject."""
    lines = []
    for family in sorted({f for _, f in counts}):
        note = power_note([n for n, f in counts if f == family], family, where)
        if note:
            lines += ["", note]
    return lines


def paired_cell(mean: float, stat: pd.Series | None, digits: int = 0) -> str:
    """A comparison table's cell: the mean, then (but for the best) the paired difference
    to the best with its interval, marked (bold best, dagger tie)."""
    if stat is None:
        return fmt(mean, digits)
    text = fmt(mean, digits)
    if stat["mark"] != "best" and not math.isnan(stat["diff_vs_best"]):
        low, high = stat["diff_vs_best_low"], stat["diff_vs_best_high"]
        text += f" ({paired(stat['diff_vs_best'], low, high, digits)})"
    return marked(text, stat["mark"])


def _stat_of(block: pd.DataFrame, algo: str) -> pd.Series | None:
    return block.loc[algo] if algo in block.index else None


def protocol_section(
    summary: pd.DataFrame, protocol: str, stats_table: pd.DataFrame | None = None
) -> list[str]:
    part = summary[summary["protocol"] == protocol]
    algos = estimators(part)
    access = access_cells(summary, protocol, algos)
    parts = ["", f"## Protocol {escape.markdown_code(protocol)}", ""]
    how = (
        f"in parentheses the paired difference to the best with its {LEVEL} interval, a "
        f"{PAIRED}; "
        f"**bold** the best IRL estimator by mean, {TIE_SIGN} not significantly different "
        f"from it (Holm-corrected two-sided Wilcoxon signed-rank p >= {ALPHA}; {FAMILY})"
    )
    columns = study.fig2_columns(summary, protocol)
    if columns:
        blocks = [
            stat_block(stats_table, protocol, "paper_total", data, setting)
            for _, setting, data in columns
        ]
        parts += [f"Mean total reward as in the paper's Fig. 2; {how}:", ""]
        body = [["runs"] + [str(int(b["n_runs"].iloc[0])) if len(b) else "–" for b in blocks]]
        for algo in algos:
            row = [name(algo)]
            for (_, setting, data), block in zip(columns, blocks, strict=True):
                hit = lookup(summary, protocol, setting, data, algo)
                row.append(
                    "–"
                    if hit is None
                    else paired_cell(hit["mean_paper_total"], _stat_of(block, algo))
                )
            body.append(row)
        parts += [markdown_table(["estimator", *[c[0] for c in columns]], body)]
        parts += power_notes(_counts(blocks), " (columns with that count)") + [""]
    for data in data_kinds(part):
        block = part[part["data_policy"] == data]
        settings = list(dict.fromkeys(block["setting"]))
        kind = escape.markdown(data)
        parts += [
            f"### {kind} data: mean total reward, paired difference to the best",
            "",
            f"Mean total reward per setting on the runs every estimator of the row has (`runs`, "
            f"used by every comparison of the row); {how}. Means ± 2 s.e. over runs and "
            "their bootstrap intervals are in `summary.csv`.",
            "",
        ]
        body = [["access", "", *access]] if access else []
        blocks = []
        for setting in settings:
            stat = stat_block(stats_table, protocol, "paper_total", data, setting)
            blocks.append(stat)
            n_runs = int(block[block["setting"] == setting]["n_runs"].max())
            row = [escape.markdown(setting), str(n_runs)]
            for algo in algos:
                hit = lookup(summary, protocol, setting, data, algo)
                row.append(
                    "–"
                    if hit is None
                    else paired_cell(hit["mean_paper_total"], _stat_of(stat, algo))
                )
            body.append(row)
        parts += [markdown_table(["setting", "runs", *map(name, algos)], body)]
        parts += power_notes(_counts(blocks), " (rows with that count)") + [""]
        parts += [f"{kind} data: mean normalized return (1 = optimal, 0 = uniform policy)", ""]
        body = [["access", *access]] if access else []
        for setting in settings:
            row = [escape.markdown(setting)]
            for algo in algos:
                hit = lookup(summary, protocol, setting, data, algo)
                row.append("–" if hit is None else fmt(hit["mean_normalized_return"], 3))
            body.append(row)
        parts += [markdown_table(["setting", *map(name, algos)], body), ""]
    return parts + metrics_section(summary, protocol, algos)


def metrics_section(summary: pd.DataFrame, protocol: str, algos: Sequence[str]) -> list[str]:
    """README: the mean of every summary metric over all of a protocol's shared runs, one
    row per estimator; :data:`~irl_bench.reports.text.NOT_APPLICABLE` where a metric does
    not apply (the reward metrics of an estimator that learns only a policy)."""
    metrics = summary_means()
    body = []
    for algo in algos:
        hit = lookup(summary, protocol, ALL, ALL, algo)
        if hit is not None:
            body.append([name(algo), *(fmt(hit[f"mean_{m}"], 3) for m in metrics)])
    if not body:
        return []
    return [
        f"Mean of every metric over all runs ({NOT_APPLICABLE}: the metric does not apply to "
        "the estimate, e.g. the reward metrics of an estimator that learns a policy and no "
        "reward):",
        "",
        markdown_table(["estimator", *map(escape.markdown_code, metrics)], body),
        "",
    ]


def _counts(blocks: Sequence[pd.DataFrame]) -> list[tuple[int, int]]:
    """(runs, Holm family size) of each statistics block that has rows."""
    return [(int(b["n_runs"].iloc[0]), int(b["holm_family"].iloc[0])) for b in blocks if len(b)]


def output_files(report: Report) -> dict[str, bytes]:
    """The ``README.md`` output."""
    text = render_readme(
        report.summary,
        report.reproduction,
        protocol=report.protocol,
        sources=report.sources,
        n_rows=len(report.rows),
        dropped=report.dropped,
        rows=report.rows,
        figures=report.figures,
        notes=report.notes,
        notes_name=report.notes_name,
        paper=report.statistics,
    )
    return {"README.md": text.encode("utf-8")}
