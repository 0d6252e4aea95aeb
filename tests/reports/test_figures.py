"""The leaderboard's figures: one colour per estimator in every figure (the paper's
Fig. 2 and Fig. 4 included), the interval plot draws the stratified bootstrap intervals of
``statistics.csv``, the heat map the P(X > Y) of :mod:`irl_bench.stats`, the profiles their
bands, every normalised-return axis shows 0 to 1, and the outputs are registered."""

from __future__ import annotations

from pathlib import Path

import numpy as np
import pandas as pd
import pytest
from matplotlib.colors import to_hex

from irl_bench import stats
from irl_bench.reports import figures, outputs
from irl_bench.reports.figure_data import improvement_matrix, report_styles
from irl_bench.reports.outputs import Report
from irl_bench.reports.plots import plot_performance_profiles
from irl_bench.reports.rows import load_rows
from irl_bench.reports.tables import label, paper_statistics, summarize
from irl_bench.studies.digiovanni2020 import figures as paper_figures

FIXTURE = Path(__file__).resolve().parents[1] / "data" / "leaderboard_fixture.csv"
PLUGIN = "zz-plugin"


def make_report(rows: pd.DataFrame, n_boot: int = 100, summary: pd.DataFrame | None = None):
    return Report(
        rows=rows,
        dropped=0,
        sources=(),
        summary=pd.DataFrame() if summary is None else summary,
        protocol="digiovanni2020",
        reproduction=None,
        statistics=paper_statistics(rows, n_boot=n_boot),
        notes=None,
        notes_name="NOTES.md",
        n_boot=n_boot,
    )


@pytest.fixture(scope="module")
def fixture_report() -> Report:
    """The fixture's 72 rows plus a plugin: meirl-det's rows, 0.05 better and noisier."""
    rows, _ = load_rows([FIXTURE])
    plugin = rows[rows["algo"] == "meirl-det"].copy()
    plugin["algo"] = PLUGIN
    wobble = np.random.default_rng(5).normal(0.0, 0.05, len(plugin))
    plugin["normalized_return"] += 0.05 + wobble
    plugin["paper_total"] += 25.0 + 500 * wobble
    rows = pd.concat([rows, plugin], ignore_index=True)
    return make_report(rows, summary=summarize(rows, n_boot=100))


def small_rows() -> pd.DataFrame:
    """Four estimators (two built-ins, a baseline, a plugin) on 2 settings x 3 layouts x 2
    trials of one protocol, normal scores from a seeded generator."""
    rng = np.random.default_rng(7)
    records = []
    for setting in ("a", "b"):
        for seed in (1, 2, 3):
            for algo, centre in (("meirl-det", 0.6), ("mce-irl", 0.5), ("true-theta", 1.0)):
                for trial in (0, 1):
                    records.append((setting, seed, algo, trial, centre + rng.normal(0, 0.1)))
            for trial in (0, 1):
                records.append((setting, seed, PLUGIN, trial, 0.7 + rng.normal(0, 0.1)))
    rows = pd.DataFrame.from_records(
        records, columns=["setting", "seed", "algo", "trial", "normalized_return"]
    )
    rows["protocol"] = "p"
    rows["data_policy"] = "myopic"
    rows["run_id"] = "p/myopic/" + rows["setting"] + "/seed" + rows["seed"].astype(str)
    rows["paper_total"] = 1000.0 * rows["normalized_return"]
    return rows


@pytest.fixture(scope="module")
def small_report() -> Report:
    return make_report(small_rows(), n_boot=100)


class Capture:
    """Stands in for ``figure_files``: keeps every figure by key instead of rendering it."""

    def __init__(self) -> None:
        self.figures: dict = {}

    def __call__(self, fig, key, *, pdf_metadata=None):
        self.figures[key] = fig
        return {f"{key}.png": b"", f"{key}.pdf": b""}


@pytest.fixture
def captured(monkeypatch) -> Capture:
    capture = Capture()
    monkeypatch.setattr(figures, "figure_files", capture)
    monkeypatch.setattr(paper_figures, "figure_files", capture)
    return capture


def hex_of(colour) -> str:
    return to_hex(colour, keep_alpha=False).lower()


# --------------------------------------------------------------------------- colours


def bar_name(fig, bar) -> str:
    """The estimator of an interval bar: the label of the nearest tick of the shared y axis
    (the first panel carries the labels)."""
    ticks = fig.axes[0].get_yticks()
    names = [t.get_text() for t in fig.axes[0].get_yticklabels()]
    y = bar.get_y() + bar.get_height() / 2
    return names[int(np.argmin(np.abs(np.asarray(ticks) - y)))]


def drawn_colours(key: str, fig) -> dict[str, str]:
    """Display name -> the colour an estimator is drawn in, read back from the figure."""
    found: dict[str, str] = {}
    for ax in fig.axes:
        if key.startswith("aggregates"):
            for bar in ax.patches:
                found[bar_name(fig, bar)] = hex_of(bar.get_facecolor())
        elif key.startswith("profiles"):
            for line in ax.get_lines():
                if not line.get_label().startswith("_"):
                    found[line.get_label()] = hex_of(line.get_color())
        elif key.startswith("fig2"):
            names = [t.get_text() for t in ax.get_xticklabels()]
            for name, bar in zip(names, ax.patches, strict=True):
                found[name] = hex_of(bar.get_facecolor())
        elif key.startswith("fig4"):
            for container in ax.containers:
                name = str(container.get_label()).rsplit(", ", 1)[0]
                if not name.startswith("_"):
                    found[name] = hex_of(container.lines[0].get_color())
    return found


@pytest.mark.slow
def test_every_estimator_has_one_colour_in_every_figure(fixture_report, captured) -> None:
    figures.aggregate_figures(fixture_report)
    figures.profile_figures(fixture_report)
    paper_figures.output_files(fixture_report)
    assert {"aggregates-digiovanni2020", "profiles-digiovanni2020", "fig2a", "fig4a"} <= set(
        captured.figures
    )
    styles = report_styles(fixture_report)
    expected = {label(algo): style.colour.lower() for algo, style in styles.items()}
    seen: dict[str, set[str]] = {}
    for key, fig in captured.figures.items():
        colours = drawn_colours(key, fig)
        assert set(colours) == set(expected), key  # every estimator drawn, each identified
        for name, colour in colours.items():
            seen.setdefault(name, set()).add(colour)
    assert seen == {name: {colour} for name, colour in expected.items()}
    # The plugin has its own colour, not the one every estimator outside the paper shared.
    assert len(set(expected.values())) == len(expected)


# --------------------------------------------------------------------------- aggregates


def stratified_rows() -> pd.DataFrame:
    """Two strata whose runs agree within a stratum: x scores 0.2 on both runs of setting a
    and 0.8 on both of b; y 0.1 and 0.5.  Resampling runs within strata keeps two of each,
    so every resample's mean is exactly 0.5 (x) and 0.3 (y); resampling across strata
    would draw anything from 0.2 to 0.8."""
    records = []
    for setting, seeds, x, y in (("a", (1, 2), 0.2, 0.1), ("b", (3, 4), 0.8, 0.5)):
        for seed in seeds:
            for algo, value in (("x", x), ("y", y)):
                records.append(
                    {
                        "protocol": "p",
                        "run_id": f"p/myopic/{setting}/seed{seed}",
                        "data_policy": "myopic",
                        "setting": setting,
                        "algo": algo,
                        "trial": 0,
                        "normalized_return": value,
                        "paper_total": 1000.0 * value,
                    }
                )
    return pd.DataFrame.from_records(records)


def aggregate_bars(fig) -> dict[tuple[str, str], tuple[float, float]]:
    """(panel title, estimator) -> (left, right) of its interval bar."""
    bars = {}
    for ax in fig.axes:
        for bar in ax.patches:
            bars[(ax.get_title(), bar_name(fig, bar))] = (
                bar.get_x(),
                bar.get_x() + bar.get_width(),
            )
    return bars


def test_the_interval_plot_resamples_runs_within_strata(captured) -> None:
    rows = stratified_rows()
    report = make_report(rows, n_boot=200)
    figures.aggregate_figures(report)
    bars = aggregate_bars(captured.figures["aggregates-p"])
    for panel in ("Mean", "IQM (interquartile mean)"):
        assert bars[(panel, "x")] == pytest.approx((0.5, 0.5), abs=1e-12)
        assert bars[(panel, "y")] == pytest.approx((0.3, 0.3), abs=1e-12)
    # The same runs resampled across strata: a wide interval, so the test can tell.
    scores = rows[rows["algo"] == "x"]["normalized_return"].to_numpy()
    draws = stats.seeded_rng("unstratified").integers(0, scores.size, (200, scores.size))
    low, high = np.percentile(scores[draws].mean(axis=1), [2.5, 97.5])
    assert high - low > 0.3


def test_the_interval_plot_draws_the_statistics_table(small_report, captured) -> None:
    figures.aggregate_figures(small_report)
    fig = captured.figures["aggregates-p"]
    bars = aggregate_bars(fig)
    table = small_report.statistics.table
    lead = table[(table["metric"] == "normalized_return") & (table["setting"] == "all")]
    assert len(lead) == 4
    for r in lead.itertuples(index=False):
        for panel, column in (("Mean", "mean"), ("IQM (interquartile mean)", "iqm")):
            low, point, high = (getattr(r, f"{column}{s}") for s in ("_low", "", "_high"))
            # each interval holds its point estimate (to rounding: 1e-12)
            assert low - 1e-12 <= point <= high + 1e-12
            assert bars[(panel, label(r.algo))] == pytest.approx((low, high), abs=1e-12)
    # Estimators top to bottom in the report's order; the axis shows 0 and 1.
    height = {
        t.get_text(): y
        for t, y in zip(fig.axes[0].get_yticklabels(), fig.axes[0].get_yticks(), strict=True)
    }
    assert sorted(height, key=height.get, reverse=True) == [label(a) for a in lead["algo"]]
    assert list(lead["algo"]) == ["true-theta", "meirl-det", "mce-irl", PLUGIN]
    left, right = fig.axes[0].get_xlim()
    assert left <= 0.0 and right >= 1.0
    assert "normalised return" in fig.get_supxlabel()


def test_intervals_hold_their_point_estimates_on_noisy_rows(small_report) -> None:
    table = small_report.statistics.table
    for column in ("mean", "iqm"):
        assert (table[f"{column}_low"] <= table[column] + 1e-12).all()
        assert (table[column] <= table[f"{column}_high"] + 1e-12).all()


# --------------------------------------------------------------------------- P(X > Y)


def test_the_heat_map_shows_probability_of_improvement(small_report, captured) -> None:
    figures.improvement_figures(small_report)
    fig = captured.figures["improvement-p"]
    ax = fig.axes[0]
    rows = small_report.rows
    expected = stats.probability_of_improvement(stats.run_scores(rows), n_boot=50)
    assert len(expected) == 12
    order = ["true-theta", "meirl-det", "mce-irl", PLUGIN]  # the report's order
    assert [t.get_text() for t in ax.get_yticklabels()] == [label(a) for a in order]
    shown = np.ma.filled(ax.images[0].get_array(), np.nan)
    texts = {
        (round(t.get_position()[1]), round(t.get_position()[0])): t.get_text() for t in ax.texts
    }
    for r in expected.itertuples(index=False):
        i, j = order.index(r.algo_x), order.index(r.algo_y)
        assert shown[i, j] == pytest.approx(r.prob, abs=1e-12)
        assert texts[(i, j)] == f"{r.prob:.2f}"
    assert np.isnan(np.diag(shown)).all() and {texts[(k, k)] for k in range(4)} == {"–"}
    # Centred on 0.5: the colour scale runs from 0 to 1.
    assert ax.images[0].get_clim() == (0.0, 1.0)


def test_improvement_matrix_orders_and_mirrors() -> None:
    pairs = pd.DataFrame(
        {
            "algo_x": ["a", "b", "a", "c"],
            "algo_y": ["b", "a", "c", "a"],
            "n_runs": [5, 5, 3, 3],
            "prob": [0.7, 0.3, 0.4, 0.6],
            "low": [0.5, 0.1, 0.2, 0.4],
            "high": [0.9, 0.5, 0.6, 0.8],
        }
    )
    matrix = improvement_matrix(pairs, ["c", "a", "b"])
    assert matrix.prob[1, 2] == 0.7 and matrix.prob[2, 1] == 0.3 and matrix.prob[0, 1] == 0.6
    assert np.isnan(matrix.prob[0, 2]) and matrix.n_runs[0, 2] == 0  # no rows for (c, b)
    assert matrix.runs_text() == "0-5 runs"


# --------------------------------------------------------------------------- profiles, axes


def test_profiles_have_bands_on_thresholds_from_zero(small_report, captured) -> None:
    figures.profile_figures(small_report)
    ax = captured.figures["profiles-p"].axes[0]
    assert len(ax.collections) == 4  # one band per estimator
    left, right = ax.get_xlim()
    assert left <= 0.0 < 1.0 <= right
    drawn = figures.drawn_profiles(
        small_report, "p", ["true-theta", "meirl-det", "mce-irl", PLUGIN]
    )
    assert drawn["tau"].min() == 0.0 and drawn["tau"].max() >= 1.0
    assert (drawn["low"] <= drawn["share"] + 1e-12).all()
    assert (drawn["share"] <= drawn["high"] + 1e-12).all()
    line = next(line for line in ax.get_lines() if line.get_label() == "Det")
    det = drawn[drawn["algo"] == "meirl-det"]
    np.testing.assert_allclose(line.get_ydata(), det["share"], rtol=0, atol=1e-12)


@pytest.mark.slow
def test_fig2_bars_start_at_zero(fixture_report, captured) -> None:
    paper_figures.output_files(fixture_report)
    for key in ("fig2a", "fig2b", "fig2c"):
        assert captured.figures[key].axes[0].get_ylim()[0] == 0.0


# --------------------------------------------------------------------------- registry


def test_the_figures_are_registered_outputs() -> None:
    for name in ("aggregates-garnet.png", "improvement-p.pdf", "profiles-p.png"):
        assert outputs.is_generated(name)
    figure_outputs = {o.name for o in outputs.OUTPUTS.values() if o.figure}
    assert {"aggregates-PROTOCOL.png/.pdf", "improvement-PROTOCOL.png/.pdf"} <= figure_outputs
    # --no-plots renders none of them.
    assert not figure_outputs & {o.name for o in outputs.selected(False)}


@pytest.mark.slow  # seconds of CPU: the default suite stays under 90 s
def test_profile_plot_is_a_png_with_ten_estimators(tmp_path: Path) -> None:
    # (moved from tests/core/test_stats.py with the plotting code)
    from matplotlib.image import imread

    rng = np.random.default_rng(3)
    rows = pd.DataFrame(
        {
            "run_id": [f"r{r:02d}" for _ in range(10) for r in range(30)],
            "algo": [f"plugin-{a}" for a in range(10) for _ in range(30)],
            "trial": 0,
            "normalized_return": rng.random(300),
            "data_policy": "myopic",
            "setting": "defaults",
        }
    )
    profile = stats.performance_profiles(stats.run_scores(rows), np.linspace(0, 1, 51), n_boot=200)
    path = plot_performance_profiles(profile, tmp_path / "profile.png", labels={"plugin-0": "P0"})
    assert path.read_bytes()[:8] == b"\x89PNG\r\n\x1a\n"
    image = imread(path)
    assert image.shape[0] > 300 and image.shape[1] > 600
    assert np.unique(image.reshape(-1, image.shape[2]), axis=0).shape[0] > 10


@pytest.mark.slow  # over a second: the default suite stays under 90 s
def test_fig4_fits_a_page_width_with_many_estimators(captured) -> None:
    """Fig. 4's panels are stacked, each at most FIG4_MAX_WIDTH wide, however many
    estimators it holds (14 here; side by side it was 36 inches)."""
    rows, _ = load_rows([FIXTURE])
    extra = []
    for number in range(11):
        copy = rows[rows["algo"] == "meirl-det"].copy()
        copy["algo"] = f"zz-plugin-{number}"
        extra.append(copy)
    rows = pd.concat([rows, *extra], ignore_index=True)
    assert rows["algo"].nunique() >= 14
    paper_figures.draw_figures(rows, summarize(rows, n_boot=20), "digiovanni2020")
    drawn = {key: fig for key, fig in captured.figures.items() if key.startswith("fig4")}
    assert drawn
    for key, fig in drawn.items():
        width, height = fig.get_size_inches()
        assert width <= paper_figures.FIG4_MAX_WIDTH, key
        tops = [ax.get_position().y0 for ax in fig.axes]
        lefts = {round(ax.get_position().x0, 6) for ax in fig.axes}
        assert len(lefts) == 1 and len(set(tops)) == len(fig.axes), key  # one column
