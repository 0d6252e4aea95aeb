"""The paper's Fig. 2 (mean total reward per estimator, with the published means) and
Fig. 4 (mean total reward per layout seed), redrawn from the rows, each estimator in its
colour of every leaderboard figure (:func:`irl_bench.reports.figures.report_styles`)."""

from __future__ import annotations

import math

import numpy as np
import pandas as pd

from irl_bench.reports import escape
from irl_bench.reports.figure_data import report_styles
from irl_bench.reports.figures import REPRODUCIBLE_PDF, figure_files
from irl_bench.reports.outputs import Report
from irl_bench.reports.palette import Style, estimator_styles
from irl_bench.reports.tables import estimators, label, run_means
from irl_bench.studies.digiovanni2020.paper import DATA_ORDER, FIG4_PANELS
from irl_bench.studies.digiovanni2020.report import fig2_columns, published_summary


def output_files(report: Report) -> dict[str, bytes]:
    """The Fig. 2 and Fig. 4 outputs, for the report's main protocol (none without one)."""
    if report.protocol is None:
        return {}
    return draw_figures(report.rows, report.summary, report.protocol, styles=report_styles(report))


def draw_figures(
    rows: pd.DataFrame,
    summary: pd.DataFrame,
    protocol: str,
    *,
    styles: dict[str, Style] | None = None,
) -> dict[str, bytes]:
    """The paper's Fig. 2 (a-c) and Fig. 4 (a-e) for ``protocol``, PNG and PDF, for the
    panels whose settings are in the rows: ``{"fig2a.png": ..., "fig2a.pdf": ...}``;
    ``styles`` (default: those of every estimator of ``rows``) gives the colours."""
    import matplotlib

    matplotlib.use("Agg")
    colours = {
        algo: style.colour
        for algo, style in (styles or estimator_styles(rows["algo"].astype(str))).items()
    }
    files: dict[str, bytes] = {}
    published = published_summary()
    for key, setting, data in fig2_columns(summary, protocol):
        fig = _draw_fig2(summary, published, protocol, setting, data, key, colours)
        files.update(figure_files(fig, f"fig2{key[1]}", pdf_metadata=REPRODUCIBLE_PDF))
    runs = run_means(rows[rows["protocol"] == protocol])
    for panel, spec in FIG4_PANELS.items():
        fig = _draw_fig4(runs, panel, spec, colours)
        if fig is not None:
            files.update(figure_files(fig, f"fig4{panel}", pdf_metadata=REPRODUCIBLE_PDF))
    return files


def _draw_fig2(summary, published, protocol, setting, data, title, colours):
    import matplotlib.pyplot as plt

    part = summary[
        (summary["protocol"] == protocol)
        & (summary["setting"] == setting)
        & (summary["data_policy"] == data)
    ]
    algos = estimators(part)
    fig, ax = plt.subplots(figsize=(max(4.2, 0.55 * len(algos) + 1.5), 3.6), dpi=120)
    x = np.arange(len(algos))
    means, errors, targets = [], [], []
    for algo in algos:
        hit = part[part["algo"] == algo].iloc[0]
        means.append(hit["mean_paper_total"])
        errors.append(0.0 if math.isnan(hit["se2_paper_total"]) else hit["se2_paper_total"])
        pub = published[
            (published["setting"] == setting)
            & (published["data_policy"] == data)
            & (published["algo"] == algo)
        ]
        targets.append(pub["published_mean"].iloc[0] if not pub.empty else math.nan)
    ax.bar(x, means, yerr=errors, capsize=4, color=[colours[a] for a in algos])
    if not all(math.isnan(t) for t in targets):
        # White diamonds edged in black read on every bar colour, the oracle's black too.
        ax.plot(
            x,
            targets,
            "D",
            markerfacecolor="white",
            markeredgecolor="black",
            markersize=5,
            linestyle="none",
            label="published mean",
        )
        ax.legend(
            loc="lower right", bbox_to_anchor=(1.0, 1.0), fontsize=8, frameon=False, borderaxespad=0
        )
    labels = [escape.mathtext(label(a)) for a in algos]
    # Rotated labels once there are more than five estimators or a long name.
    crowded = len(algos) > 5 or max(map(len, labels), default=0) > 7
    ax.set_xticks(x, labels, rotation=35 if crowded else 0, ha="right" if crowded else "center")
    ax.tick_params(labelsize=8)
    ax.set_ylabel("mean total reward")
    ax.set_title(title, fontsize=10)
    # Bars start at zero (a bar's length is its mean); a negative mean hangs below the line.
    if min(m - e for m, e in zip(means, errors, strict=True)) >= 0:
        ax.set_ylim(bottom=0.0)
    else:
        ax.axhline(0.0, color="black", linewidth=0.8)
    fig.tight_layout()
    return fig


FIG4_MAX_WIDTH = 12.0
"""Widest panel of Fig. 4, in inches (1,440 px at the figures' 120 dpi)."""


def _draw_fig4(runs: pd.DataFrame, panel: str, spec: tuple[str, str, str], colours):
    import matplotlib.pyplot as plt

    kind, first, second = spec
    if kind == "data":
        groups = [[("myopic", first, "myopic"), ("boltzmann", first, "boltzmann")]]
        titles = [f"({panel}) defaults: myopic vs Boltzmann data"]
    else:
        groups = [[(first, first, data), (second, second, data)] for data in DATA_ORDER]
        titles = [f"({panel}) {data} data: {first} vs {second}" for data in DATA_ORDER]
    available = set(zip(runs["setting"], runs["data_policy"], strict=True))
    groups_kept, titles_kept = [], []
    for group, title in zip(groups, titles, strict=True):
        if all((setting, data) in available for _, setting, data in group):
            groups_kept.append(group)
            titles_kept.append(title)
    if not groups_kept:
        return None
    algos = estimators(runs)
    # Panels are stacked (one per row) and a panel is at most FIG4_MAX_WIDTH wide, so the
    # figure fits a page's width however many estimators it holds.
    width = min(
        FIG4_MAX_WIDTH, max(6.5, 0.45 * len(set(runs["layout_seed"])) * max(1, len(algos) / 3))
    )
    fig, axes = plt.subplots(
        len(groups_kept),
        1,
        figsize=(width, 3.4 * len(groups_kept)),
        dpi=120,
        squeeze=False,
    )
    for ax, group, title in zip(axes[:, 0], groups_kept, titles_kept, strict=True):
        seeds = sorted(set(runs["layout_seed"]))
        position = {seed: i for i, seed in enumerate(seeds)}
        width = 0.8 / (len(algos) * 2)
        for c, (kind, setting, data) in enumerate(group):
            block = runs[(runs["setting"] == setting) & (runs["data_policy"] == data)]
            for a, algo in enumerate(algos):
                sel = block[block["algo"] == algo]
                offset = -0.4 + width * (2 * a + c + 0.5)
                ax.errorbar(
                    [position[s] + offset for s in sel["layout_seed"]],
                    sel["paper_total"],
                    yerr=sel["se2_trials"],
                    fmt="o" if c == 0 else "^",
                    markersize=4,
                    color=colours[algo],
                    markerfacecolor=colours[algo] if c == 0 else "white",
                    capsize=2,
                    linewidth=0.8,
                    label=f"{escape.mathtext(label(algo))}, {kind}",
                )
        ax.set_xticks(range(len(seeds)), [str(s) for s in seeds])
        ax.tick_params(axis="x", labelsize=8)
        # Light bands separate the seeds, so the jittered points read as one group each.
        for i in range(0, len(seeds), 2):
            ax.axvspan(i - 0.5, i + 0.5, color="#f0f0f0", zorder=0, linewidth=0)
        ax.set_xlim(-0.5, len(seeds) - 0.5)
        ax.set_xlabel("layout seed")
        ax.set_ylabel("mean total reward")
        ax.set_title(title, fontsize=10)
    axes[0][0].legend(
        fontsize=8,
        ncol=1 if len(algos) <= 5 else 2,
        loc="center left",
        bbox_to_anchor=(1.01, 0.5),
        frameon=False,
    )
    fig.tight_layout()
    return fig
