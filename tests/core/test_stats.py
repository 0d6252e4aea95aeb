"""irl_bench.stats against values worked by hand, scipy, and nominal coverage."""

from __future__ import annotations

import math

import numpy as np
import pandas as pd
import pytest
import scipy.stats

from irl_bench import stats
from irl_bench.stats import RunScores


def make_rows(table: dict[tuple[str, str, str], dict[str, list[float]]]) -> pd.DataFrame:
    """Rows from ``{(run_id, data_policy, setting): {algo: [trial scores]}}``."""
    records = []
    for (run, data, setting), algos in table.items():
        for algo, values in algos.items():
            for trial, value in enumerate(values):
                records.append(
                    {
                        "run_id": run,
                        "data_policy": data,
                        "setting": setting,
                        "layout_seed": int(run.split("seed")[-1]),
                        "algo": algo,
                        "trial": trial,
                        "normalized_return": value,
                        "paper_total": 1000.0 * value,
                    }
                )
    return pd.DataFrame.from_records(records)


def direct_scores(values: np.ndarray, strata: np.ndarray, algos: tuple[str, ...]) -> RunScores:
    """RunScores of one trial per run from ``values[a, r]`` (skips pandas in loops)."""
    runs = tuple(f"r{i:04d}" for i in range(values.shape[1]))
    labels = tuple((int(c),) for c in np.unique(strata))
    return RunScores(
        "normalized_return",
        ("stratum",),
        algos,
        runs,
        strata.astype(np.int64),
        labels,
        values[:, :, None].astype(float),
    )


# Two settings x two layouts, three estimators; "plugin" lacks the run seed40 of mu0.
FIXTURE = {
    ("p/myopic/defaults/seed20", "myopic", "defaults"): {
        "det": [0.8, 0.6],
        "em": [0.5, 0.3],
        "plugin": [0.9, 0.9],
    },
    ("p/myopic/defaults/seed40", "myopic", "defaults"): {
        "det": [0.4, 0.4],
        "em": [0.4, 0.2],
        "plugin": [0.1, 0.5],
    },
    ("p/myopic/mu0/seed20", "myopic", "mu0"): {
        "det": [1.0, 0.8],
        "em": [0.9, 0.9],
        "plugin": [0.7, 0.7],
    },
    ("p/myopic/mu0/seed40", "myopic", "mu0"): {"det": [0.2, 0.0], "em": [0.1, 0.5]},
}


def random_rows() -> pd.DataFrame:
    """Three settings x ten layouts, three estimators, four trials, normal scores."""
    rng = np.random.default_rng(5)
    table = {}
    for setting in ("defaults", "mu0", "N=20"):
        for seed in range(20, 220, 20):
            table[(f"p/myopic/{setting}/seed{seed}", "myopic", setting)] = {
                algo: list(rng.normal(shift, 0.3, size=4))
                for algo, shift in (("det", 0.6), ("em", 0.5), ("unif", 0.55))
            }
    return make_rows(table)


@pytest.fixture()
def rows() -> pd.DataFrame:
    return make_rows(FIXTURE)


# --------------------------------------------------------------------------- IQM, means


def test_iqm_by_hand() -> None:
    # n = 8: drop 2 from each end, mean of 3, 4, 5, 6
    assert stats.iqm(np.array([7, 1, 100, 3, 5, 2, 6, 4.0])) == 4.5
    # n = 5: floor(5/4) = 1 from each end: mean of 2, 3, 10
    assert stats.iqm(np.array([10, 1, 3, 2, 50.0])) == 5.0
    # n = 3: nothing trimmed
    assert stats.iqm(np.array([1, 2, 9.0])) == 4.0


@pytest.mark.parametrize("n", range(1, 14))
def test_iqm_is_scipy_trim_mean(n: int) -> None:
    x = np.random.default_rng(n).standard_normal((3, n))
    np.testing.assert_allclose(
        stats.iqm(x, axis=1), scipy.stats.trim_mean(x, 0.25, axis=1), rtol=0, atol=1e-14
    )


def test_run_scores_are_trial_means(rows: pd.DataFrame) -> None:
    scores = stats.run_scores(rows.sample(frac=1.0, random_state=3))
    assert scores.algos == ("det", "em", "plugin")
    det = scores.scores[scores.index("det")]
    by_run = dict(zip(scores.runs, det, strict=True))
    assert by_run["p/myopic/defaults/seed20"] == pytest.approx(0.7)
    assert by_run["p/myopic/mu0/seed40"] == pytest.approx(0.1)
    plugin = dict(zip(scores.runs, scores.n_trials[scores.index("plugin")], strict=True))
    assert plugin["p/myopic/mu0/seed40"] == 0
    assert scores.shared().sum() == 3
    assert scores.shared(["det", "em"]).sum() == 4


def test_aggregates_on_shared_runs_by_hand(rows: pd.DataFrame) -> None:
    table = stats.aggregate_table(stats.run_scores(rows), n_boot=500).set_index("algo")
    # shared runs: defaults/20, defaults/40, mu0/20 (plugin lacks mu0/40)
    assert (table["n_runs"] == 3).all()
    assert table.loc["det", "mean"] == pytest.approx((0.7 + 0.4 + 0.9) / 3)
    assert table.loc["em", "mean"] == pytest.approx((0.4 + 0.3 + 0.9) / 3)
    assert table.loc["plugin", "mean"] == pytest.approx((0.9 + 0.3 + 0.7) / 3)
    # three runs: nothing trimmed, the IQM is the mean
    assert table.loc["det", "iqm"] == pytest.approx(table.loc["det", "mean"])
    own = stats.aggregate_table(stats.run_scores(rows), shared=False, n_boot=500)
    own = own.set_index("algo")
    assert own.loc["det", "n_runs"] == 4
    assert own.loc["det", "mean"] == pytest.approx((0.7 + 0.4 + 0.9 + 0.1) / 4)


def test_aggregate_refuses_when_no_run_is_shared() -> None:
    rows = make_rows(
        {
            ("p/a/s/seed1", "a", "s"): {"x": [1.0]},
            ("p/a/s/seed2", "a", "s"): {"y": [1.0]},
        }
    )
    with pytest.raises(ValueError, match="no run has every estimator"):
        stats.aggregate_table(stats.run_scores(rows))


# --------------------------------------------------------------------------- bootstrap


def test_stratified_resamples_stay_in_their_strata() -> None:
    strata = np.array([2, 0, 0, 1, 0, 1, 2, 2, 2])
    index = stats.stratified_indices(strata, 400, np.random.default_rng(1))
    assert index.shape == (400, strata.size)
    # every drawn run belongs to its column's stratum, so every count per stratum is kept
    np.testing.assert_array_equal(strata[index], np.broadcast_to(strata, index.shape))
    for code, size in zip(*np.unique(strata, return_counts=True), strict=True):
        assert np.all(np.sum(strata[index] == code, axis=1) == size)
    # and within a stratum the draws do vary (with replacement)
    assert len({tuple(row) for row in index}) > 300
    assert np.any(np.array([len(set(row)) for row in index]) < strata.size)


def test_intervals_are_reproducible_and_keyed() -> None:
    scores = stats.run_scores(random_rows())
    first = stats.aggregate_table(scores, n_boot=300, seed_key="k")
    again = stats.aggregate_table(scores, n_boot=300, seed_key="k")
    other = stats.aggregate_table(scores, n_boot=300, seed_key="other")
    pd.testing.assert_frame_equal(first, again, check_exact=True)
    assert not np.array_equal(first["mean_low"], other["mean_low"])


def test_everything_is_invariant_to_row_order() -> None:
    rows = random_rows()
    base = stats.compare(rows, n_boot=400, seed_key="order")
    assert (base.aggregates["mean_high"] > base.aggregates["mean_low"]).all()
    for seed in range(3):
        shuffled = rows.sample(frac=1.0, random_state=seed).reset_index(drop=True)
        again = stats.compare(shuffled, n_boot=400, seed_key="order")
        for name in ("aggregates", "improvement", "differences", "marks", "profiles"):
            pd.testing.assert_frame_equal(
                getattr(base, name), getattr(again, name), check_exact=True
            )


@pytest.mark.slow  # over a second: the default suite stays under 90 s
def test_mean_interval_covers_at_nominal_rate_with_strata() -> None:
    """Strata far apart: the stratified interval covers the true mean about 95% of the
    time (about 0.94 expected: the percentile interval of 20 runs a stratum is a little
    short); an unstratified resample would mix strata and cover every time."""
    strata = np.repeat([0, 1, 2], 20)
    centres = np.array([0.0, 10.0, 20.0])[strata]
    rng = np.random.default_rng(2021)
    hits = 0
    replications = 300
    for rep in range(replications):
        values = centres + rng.standard_normal(strata.size)
        scores = direct_scores(values[None, :], strata, ("x",))
        row = stats.aggregate_table(scores, n_boot=1000, seed_key=f"cover{rep}").iloc[0]
        hits += row["mean_low"] <= 10.0 <= row["mean_high"]
    assert 0.90 <= hits / replications <= 0.99


@pytest.mark.slow  # over a second: the default suite stays under 90 s
def test_iqm_interval_covers_at_nominal_rate() -> None:
    strata = np.zeros(40, dtype=int)
    rng = np.random.default_rng(2108)
    hits = 0
    replications = 300
    for rep in range(replications):
        values = 3.0 + rng.standard_normal(strata.size)  # symmetric: population IQM = 3
        scores = direct_scores(values[None, :], strata, ("x",))
        row = stats.aggregate_table(scores, n_boot=1000, seed_key=f"iqm{rep}").iloc[0]
        hits += row["iqm_low"] <= 3.0 <= row["iqm_high"]
    assert 0.88 <= hits / replications <= 0.99


# --------------------------------------------------------------------------- improvement


def test_mann_whitney_probability_by_hand() -> None:
    # 1 vs 2, 2: 0 + 0; 2 vs 2, 2: ties 1/2 + 1/2; 3 vs 2, 2: 1 + 1 -> 3 / 6
    assert stats.mann_whitney_probability(np.array([1, 2, 3.0]), np.array([2, 2.0])) == 0.5
    # 3 vs 1, 3, 4: 1 + 1/2 + 0; 5 vs 1, 3, 4: 3 -> 4.5 / 6
    x, y = np.array([3, 5.0]), np.array([1, 3, 4.0])
    assert stats.mann_whitney_probability(x, y) == 0.75
    u = scipy.stats.mannwhitneyu(x, y, alternative="greater").statistic
    assert stats.mann_whitney_probability(x, y) == u / (x.size * y.size)


def test_probability_of_improvement_averages_runs() -> None:
    rows = make_rows(
        {
            ("p/a/s/seed1", "a", "s"): {"x": [3.0, 5.0], "y": [1.0, 3.0, 4.0], "z": [0.0]},
            ("p/a/s/seed2", "a", "s"): {"x": [0.0], "y": [1.0]},
        }
    )
    table = stats.probability_of_improvement(stats.run_scores(rows), n_boot=200)
    table = table.set_index(["algo_x", "algo_y"])
    assert table.loc[("x", "y"), "prob"] == pytest.approx((0.75 + 0.0) / 2)
    assert table.loc[("y", "x"), "prob"] == pytest.approx((0.25 + 1.0) / 2)
    assert table.loc[("x", "y"), "n_runs"] == 2
    # z shares one run: x beats z's 0 with both trials, y with all three
    assert table.loc[("x", "z"), "n_runs"] == 1
    assert table.loc[("x", "z"), "prob"] == 1.0
    # the interval over two runs spans the two per-run values
    assert table.loc[("x", "y"), "low"] == pytest.approx(0.0)
    assert table.loc[("x", "y"), "high"] == pytest.approx(0.75)
    assert table.loc[("y", "x"), "low"] == pytest.approx(1 - 0.75)


# --------------------------------------------------------------------------- paired tests


def test_holm_by_hand() -> None:
    # sorted: 0.005 * 4 = 0.02; 0.01 * 3 = 0.03; 0.03 * 2 = 0.06; 0.04 * 1 -> max(0.06)
    adjusted = stats.holm([0.01, 0.04, 0.03, 0.005])
    np.testing.assert_allclose(adjusted, [0.03, 0.06, 0.06, 0.02], rtol=1e-12)
    # a NaN stays NaN and does not count: m = 2
    adjusted = stats.holm([0.02, math.nan, 0.5])
    np.testing.assert_allclose(adjusted[[0, 2]], [0.04, 0.5], rtol=1e-12)
    assert math.isnan(adjusted[1])
    # capped at 1
    assert stats.holm([0.6, 0.7]).tolist() == [1.0, 1.0]


@pytest.mark.slow
def test_wilcoxon_p_value_is_scipys_on_the_run_differences() -> None:
    rng = np.random.default_rng(11)
    table = {}
    for seed in range(1, 13):
        det = list(rng.normal(0.6, 0.2, size=3))
        table[(f"p/a/s/seed{seed}", "a", "s")] = {"det": det, "em": list(rng.normal(0.5, 0.2, 3))}
    # one run where the two agree exactly: a zero difference
    table[("p/a/s/seed99", "a", "s")] = {"det": [0.5, 0.7], "em": [0.6, 0.6]}
    rows = make_rows(table)
    result = stats.paired_differences(stats.run_scores(rows), "det", n_boot=300).iloc[0]
    by_hand = []
    for algos in table.values():
        by_hand.append(np.mean(algos["em"]) - np.mean(algos["det"]))
    d = np.array(by_hand)
    expected = scipy.stats.wilcoxon(d, zero_method="wilcox")
    assert result["n_runs"] == 13
    assert result["n_zero"] == int(np.sum(d == 0.0)) == 1
    assert result["p_value"] == pytest.approx(expected.pvalue, rel=1e-12)
    assert result["statistic"] == pytest.approx(expected.statistic, rel=1e-12)
    assert result["mean_diff"] == pytest.approx(d.mean())
    assert result["low"] <= result["mean_diff"] <= result["high"]


def test_all_zero_differences_mean_no_evidence() -> None:
    assert stats.wilcoxon_test(np.zeros(5)) == (0.0, 1.0)
    assert all(math.isnan(v) for v in stats.wilcoxon_test(np.zeros(0)))


def test_paired_interval_is_paired() -> None:
    """y = x + 0.1 on every run: the paired interval is exactly [0.1, 0.1], however
    spread the runs are (an unpaired resample would be wide)."""
    rng = np.random.default_rng(4)
    base = rng.normal(0.0, 5.0, size=15)
    table = {
        (f"p/a/s/seed{i}", "a", "s"): {"x": [float(v)], "y": [float(v) + 0.1]}
        for i, v in enumerate(base)
    }
    result = stats.paired_differences(stats.run_scores(make_rows(table)), "x").iloc[0]
    assert result["low"] == pytest.approx(0.1, abs=1e-12)
    assert result["high"] == pytest.approx(0.1, abs=1e-12)
    assert result["p_value"] < 0.001


def test_reference_must_exist(rows: pd.DataFrame) -> None:
    with pytest.raises(ValueError, match="estimator 'nope' is not in the results; available"):
        stats.paired_differences(stats.run_scores(rows), "nope")
    with pytest.raises(ValueError, match="'nope'"):
        stats.compare(rows, reference="nope")


def test_mark_best_and_ties() -> None:
    """best beats worse on all 10 runs (exact p = 2 / 2^10); close alternates around best
    (-0.002 on even runs, +0.001 on odd ones: a lower mean, W+ = 15, W- = 40, p ~ 0.2)."""
    table = {}
    for i in range(10):
        table[(f"p/a/s/seed{i}", "a", "s")] = {
            "best": [0.5 + 0.01 * i],
            "close": [0.5 + 0.01 * i + (0.001 if i % 2 else -0.002)],
            "worse": [0.1 + 0.01 * i],
        }
    marks = stats.mark_best(stats.run_scores(make_rows(table)), n_boot=200).set_index("algo")
    assert marks.loc["best", "mark"] == stats.MARK_BEST
    assert marks.loc["close", "mark"] == stats.MARK_TIE
    assert marks.loc["worse", "mark"] == ""
    # Holm over two comparisons: worse's exact p doubled
    assert marks.loc["worse", "p_holm"] == pytest.approx(2 * 2 / 2**10)
    assert 0.05 < marks.loc["close", "p_holm"] < 0.5
    assert (marks["n_runs"] == 10).all()


def test_candidates_keep_an_oracle_out_of_the_marks() -> None:
    """With ``candidates``, the best and the ties are chosen among them: an oracle that
    beats everyone is neither best nor tie, and the default reference is the best
    candidate."""
    table = {}
    for i in range(10):
        table[(f"p/a/s/seed{i}", "a", "s")] = {
            "oracle": [0.9 + 0.01 * i],
            "best": [0.5 + 0.01 * i],
            "close": [0.5 + 0.01 * i + (0.001 if i % 2 else -0.002)],
            "worse": [0.1 + 0.01 * i],
        }
    scores = stats.run_scores(make_rows(table))
    everyone = stats.mark_best(scores, n_boot=200).set_index("algo")
    assert everyone.loc["oracle", "mark"] == stats.MARK_BEST
    marks = stats.mark_best(scores, n_boot=200, candidates=["best", "close", "worse"])
    marks = marks.set_index("algo")
    assert marks.loc["oracle", "mark"] == "" and marks.loc["best", "mark"] == stats.MARK_BEST
    assert marks.loc["close", "mark"] == stats.MARK_TIE and marks.loc["worse", "mark"] == ""
    comparison = stats.compare(make_rows(table), candidates=["best", "close", "worse"], n_boot=200)
    assert comparison.reference == "best"


# --------------------------------------------------------------------------- profiles


def test_performance_profile_by_hand() -> None:
    values = np.array([[0.1, 0.5, 0.5, 0.9], [0.0, 0.0, 1.0, 1.0]])
    scores = direct_scores(values, np.zeros(4, dtype=int), ("x", "y"))
    taus = [0.0, 0.5, 0.6, 1.0]
    profile = stats.performance_profiles(scores, taus, n_boot=500)
    x = profile[profile["algo"] == "x"]
    np.testing.assert_array_equal(x["share"], [1.0, 0.75, 0.25, 0.0])
    y = profile[profile["algo"] == "y"]
    np.testing.assert_array_equal(y["share"], [1.0, 0.5, 0.5, 0.5])
    assert (profile["low"] <= profile["share"]).all()
    assert (profile["share"] <= profile["high"]).all()
    # every x >= 0: every resample too; x's band at 0.5 is strictly wide
    assert x["low"].iloc[0] == x["high"].iloc[0] == 1.0
    assert x["low"].iloc[1] < 0.75 < x["high"].iloc[1]


def test_profile_bands_match_a_loop_over_resamples() -> None:
    rng = np.random.default_rng(8)
    strata = np.repeat([0, 1], [5, 7])
    values = rng.standard_normal((2, strata.size))
    scores = direct_scores(values, strata, ("x", "y"))
    taus = np.linspace(-1, 1, 9)
    profile = stats.performance_profiles(scores, taus, n_boot=300, seed_key="loop")
    index = stats.stratified_indices(strata, 300, stats.seeded_rng("loop/profile"))
    shares = np.array([[np.mean(values[0, row] >= t) for t in taus] for row in index])
    low, high = np.percentile(shares, [2.5, 97.5], axis=0)
    x = profile[profile["algo"] == "x"]
    np.testing.assert_allclose(x["low"], low, rtol=0, atol=1e-12)
    np.testing.assert_allclose(x["high"], high, rtol=0, atol=1e-12)


# --------------------------------------------------------------------------- bad input


def test_bad_rows_are_refused(rows: pd.DataFrame) -> None:
    with pytest.raises(ValueError, match="two rows for run"):
        stats.run_scores(pd.concat([rows, rows.iloc[:1]]))
    broken = rows.copy()
    broken.loc[3, "normalized_return"] = math.nan
    with pytest.raises(ValueError, match="normalized_return is not finite"):
        stats.run_scores(broken)
    with pytest.raises(ValueError, match="lack the column"):
        stats.run_scores(rows.drop(columns=["setting"]))
    moved = rows.copy()
    moved.loc[0, "setting"] = "elsewhere"
    with pytest.raises(ValueError, match="more than one stratum"):
        stats.run_scores(moved)


def test_single_run_strata_are_counted_and_add_no_width() -> None:
    """Strata of settings x layouts inside one (data kind, setting) table hold one run
    each: the resample can only redraw each run, so the interval has no width, and the
    table says how many strata were single."""
    rows = random_rows()
    part = rows[rows["setting"] == "defaults"]
    single = stats.aggregate_table(
        stats.run_scores(part, strata=("setting", "layout_seed")), n_boot=300
    )
    assert (single["n_strata"] == 10).all() and (single["n_single_run_strata"] == 10).all()
    np.testing.assert_allclose(single["mean_low"], single["mean"], rtol=0, atol=1e-12)
    np.testing.assert_allclose(single["mean_high"], single["mean"], rtol=0, atol=1e-12)
    pooled = stats.aggregate_table(stats.run_scores(part), n_boot=300)
    assert (pooled["n_strata"] == 1).all() and (pooled["n_single_run_strata"] == 0).all()
    assert (pooled["mean_high"] - pooled["mean_low"] > 0.05).all()


@pytest.mark.parametrize(  # seed 0 in the default run; the default suite stays under 90 s
    "seed", [0, *(pytest.param(seed, marks=pytest.mark.slow) for seed in range(1, 8))]
)
def test_the_fast_exact_wilcoxon_with_ties_equals_scipys(seed: int) -> None:
    """Small samples with ties: the enumerated null distribution gives scipy's p-value
    (and statistic) to the last bit of a dyadic fraction."""
    rng = np.random.default_rng(seed)
    n = int(rng.integers(3, stats.EXACT_TIES_MAX + 1))
    d = np.round(rng.standard_normal(n), 1)
    d[0] = d[1] if n > 1 else d[0]  # at least one tie
    d = d[d != 0] if np.any(d != 0) else np.array([0.5, 0.5, -0.5])
    import scipy.stats

    expected = scipy.stats.wilcoxon(d, zero_method="wilcox", alternative="two-sided")
    statistic, p = stats.wilcoxon_test(d)
    assert p == pytest.approx(float(expected.pvalue), rel=1e-12)
    assert statistic == pytest.approx(float(expected.statistic))


# --------------------------------------------------------------------------- plain summaries


def test_mean_se2_is_two_scipy_standard_errors() -> None:
    values = np.array([3.0, 9.0, 4.0, 20.0, 1.0, 8.0])
    mean, se2 = stats.mean_se2(values)
    assert mean == pytest.approx(values.mean(), rel=1e-15)
    assert se2 == pytest.approx(2.0 * scipy.stats.sem(values), rel=1e-13)
    single_mean, single_se2 = stats.mean_se2(np.array([7.0]))
    assert single_mean == 7.0 and math.isnan(single_se2)
    assert all(math.isnan(v) for v in stats.mean_se2(np.array([])))


def test_bootstrap_interval_by_hand() -> None:
    # Two values a, b: resampled means are a, (a+b)/2, b with probabilities 1/4, 1/2, 1/4.
    assert stats.bootstrap_interval(np.array([10.0, 30.0]), "key") == (10.0, 30.0)
    # A single value: no spread; none: no interval.
    assert stats.bootstrap_interval(np.array([7.0]), "key") == (7.0, 7.0)
    assert all(math.isnan(v) for v in stats.bootstrap_interval(np.array([]), "key"))
    # Seeded by the key: the same key gives the same interval, another key another one,
    # and it lies inside the range of the data around the mean.
    values = np.array([3.0, 9.0, 4.0, 20.0, 1.0, 8.0])
    low, high = stats.bootstrap_interval(values, "k1")
    assert stats.bootstrap_interval(values, "k1") == (low, high)
    assert stats.bootstrap_interval(values, "k2") != (low, high)
    assert values.min() < low < values.mean() < high < values.max()


def test_bootstrap_interval_does_not_depend_on_the_order_of_the_values() -> None:
    values = np.array([3.0, 9.0, 4.0, 20.0, 1.0, 8.0, 13.0])
    rng = np.random.default_rng(0)
    intervals = {stats.bootstrap_interval(rng.permutation(values), "key") for _ in range(5)}
    assert len(intervals) == 1


def test_bootstrap_interval_covers_the_mean_at_its_nominal_rate() -> None:
    # 300 samples of 30 normal values: the 95% percentile interval of the mean covers the
    # true mean about 95% of the time (binomial sd 1.3%; percentile intervals undercover
    # slightly at n = 30).
    rng = np.random.default_rng(11)
    hits = 0
    for rep in range(300):
        low, high = stats.bootstrap_interval(rng.normal(5.0, 2.0, size=30), f"c{rep}", 500)
        hits += low <= 5.0 <= high
    assert 0.88 <= hits / 300 <= 0.99
