"""The comparisons of :mod:`irl_bench.stats`: aggregates with intervals, the probability
of improvement, paired tests with Holm's correction, marks, performance profiles, and
:func:`compare`, which computes all of them for one table."""

from __future__ import annotations

import dataclasses
import math
from collections.abc import Sequence
from dataclasses import dataclass

import numpy as np
import pandas as pd
import scipy.stats

from irl_bench.stats.resampling import (
    ALPHA,
    CONFIDENCE,
    DEFAULT_METRIC,
    DEFAULT_STRATA,
    MARK_BEST,
    MARK_TIE,
    N_BOOTSTRAP,
    RunScores,
    iqm,
    percentile_interval,
    run_scores,
    seeded_rng,
    strata_summary,
    stratified_indices,
)
from irl_bench.type_aliases import FloatArray

# --------------------------------------------------------------------------- aggregates


def aggregate_table(
    scores: RunScores,
    *,
    shared: bool = True,
    n_boot: int = N_BOOTSTRAP,
    confidence: float = CONFIDENCE,
    seed_key: str = "",
) -> pd.DataFrame:
    """Mean and IQM of each estimator's run scores with stratified bootstrap intervals.

    With ``shared`` (the default) every estimator is measured on the runs all of them
    have, and one set of resamples serves every estimator; otherwise each estimator on
    its own runs (its resamples seeded from ``seed_key`` and its name).  Columns:
    ``algo, n_runs, n_strata, n_single_run_strata, mean, mean_low, mean_high, iqm,
    iqm_low, iqm_high``.  ``ValueError`` if ``shared`` and no run has every estimator.
    """
    values = scores.scores  # values[a, r]
    records = []
    if shared:
        mask = scores.shared()
        if not mask.any():
            raise ValueError(
                "no run has every estimator ("
                + ", ".join(scores.algos)
                + "): compare fewer estimators or run the missing cells"
            )
        groups = [(list(range(len(scores.algos))), mask, f"{seed_key}/aggregate")]
    else:
        groups = [
            ([a], scores.n_trials[a] > 0, f"{seed_key}/aggregate/{algo}")
            for a, algo in enumerate(scores.algos)
        ]
    for picks, mask, key in groups:
        strata = scores.strata[mask]
        chosen = values[picks][:, mask]  # chosen[a, n]
        index = stratified_indices(strata, n_boot, seeded_rng(key))  # index[b, n]
        resampled = chosen[:, index]  # resampled[a, b, n]
        mean_low, mean_high = percentile_interval(resampled.mean(axis=2).T, confidence)
        iqm_low, iqm_high = percentile_interval(iqm(resampled, axis=2).T, confidence)
        n_strata, n_single = strata_summary(strata)
        point_iqm = iqm(chosen, axis=1)
        for i, a in enumerate(picks):
            records.append(
                {
                    "algo": scores.algos[a],
                    "n_runs": int(mask.sum()),
                    "n_strata": n_strata,
                    "n_single_run_strata": n_single,
                    "mean": float(chosen[i].mean()),
                    "mean_low": float(mean_low[i]),
                    "mean_high": float(mean_high[i]),
                    "iqm": float(point_iqm[i]),
                    "iqm_low": float(iqm_low[i]),
                    "iqm_high": float(iqm_high[i]),
                }
            )
    return pd.DataFrame.from_records(records)


# --------------------------------------------------------------------------- improvement


def mann_whitney_probability(x: FloatArray, y: FloatArray) -> float:
    """``P(X > Y)`` between two samples: the share of pairs ``(x_i, y_j)`` with
    ``x_i > y_j``, ties counting one half (``U / (n_x n_y)`` of Mann and Whitney)."""
    x = np.asarray(x, dtype=float)
    y = np.asarray(y, dtype=float)
    if x.size == 0 or y.size == 0:
        raise ValueError("P(X > Y) needs at least one score on each side")
    return float(_improvement_per_run(x[None, :], y[None, :])[0])


def _improvement_per_run(x: FloatArray, y: FloatArray) -> FloatArray:
    """``[R]`` Mann-Whitney ``P(X > Y)`` over the trials of each run; ``x[R, Tx]`` and
    ``y[R, Ty]`` are NaN-padded (NaN pairs are not counted)."""
    xi = x[:, :, None]  # xi[r, i, 1]
    yj = y[:, None, :]  # yj[r, 1, j]
    wins = np.sum(xi > yj, axis=(1, 2)) + 0.5 * np.sum(xi == yj, axis=(1, 2))
    pairs = np.sum(~np.isnan(xi) & ~np.isnan(yj), axis=(1, 2))
    return wins / pairs


def probability_of_improvement(
    scores: RunScores,
    *,
    n_boot: int = N_BOOTSTRAP,
    confidence: float = CONFIDENCE,
    seed_key: str = "",
) -> pd.DataFrame:
    """``P(X > Y)`` for every ordered pair of estimators on the runs they share, with a
    stratified bootstrap interval over those runs.

    Columns ``algo_x, algo_y, n_runs, prob, low, high``.  ``P(Y > X) = 1 - P(X > Y)``
    exactly, with mirrored intervals (one set of resamples per pair).  A pair without
    shared runs has ``n_runs = 0`` and NaN values.
    """
    records = []
    algos = scores.algos
    for a in range(len(algos)):
        for b in range(a + 1, len(algos)):
            mask = scores.shared([algos[a], algos[b]])
            n_runs = int(mask.sum())
            if n_runs == 0:
                prob = low = high = math.nan
            else:
                per_run = _improvement_per_run(
                    scores.trials[a, mask], scores.trials[b, mask]
                )  # per_run[n]
                key = f"{seed_key}/improvement/{algos[a]}/{algos[b]}"
                index = stratified_indices(scores.strata[mask], n_boot, seeded_rng(key))
                low_arr, high_arr = percentile_interval(per_run[index].mean(axis=1), confidence)
                prob, low, high = float(per_run.mean()), float(low_arr), float(high_arr)
            records.append(
                {
                    "algo_x": algos[a],
                    "algo_y": algos[b],
                    "n_runs": n_runs,
                    "prob": prob,
                    "low": low,
                    "high": high,
                }
            )
            records.append(
                {
                    "algo_x": algos[b],
                    "algo_y": algos[a],
                    "n_runs": n_runs,
                    "prob": 1.0 - prob,
                    "low": 1.0 - high,
                    "high": 1.0 - low,
                }
            )
    columns = ["algo_x", "algo_y", "n_runs", "prob", "low", "high"]
    return pd.DataFrame.from_records(records, columns=columns)


# --------------------------------------------------------------------------- paired tests


def holm(p_values: Sequence[float] | FloatArray) -> FloatArray:
    """Holm's step-down adjusted p-values, in the input order.

    With the ``m`` defined p-values sorted, ``p_(1) <= ... <= p_(m)``, the adjusted
    ``p~_(i) = max_{j <= i} min(1, (m - j + 1) p_(j))``; a hypothesis is rejected at
    level alpha when ``p~ <= alpha``.  NaN p-values stay NaN and do not count in ``m``.
    """
    p = np.asarray(p_values, dtype=float)
    adjusted = np.full(p.shape, np.nan)
    defined = np.flatnonzero(~np.isnan(p))
    m = defined.size
    if m == 0:
        return adjusted
    order = defined[np.argsort(p[defined], kind="stable")]
    scaled = np.minimum(1.0, (m - np.arange(m)) * p[order])
    adjusted[order] = np.maximum.accumulate(scaled)
    return adjusted


#: Largest sample with ties whose Wilcoxon null distribution is enumerated here (scipy's
#: exact path for small samples with ties, :func:`wilcoxon_test`).
EXACT_TIES_MAX = 13


def wilcoxon_test(differences: FloatArray) -> tuple[float, float]:
    """Two-sided Wilcoxon signed-rank test of paired differences: (statistic, p-value).

    ``scipy.stats.wilcoxon(d, zero_method="wilcox")``: zero differences are dropped
    before ranking.  Every difference zero: ``(0.0, 1.0)`` (no evidence of a difference;
    scipy would warn).  No differences: ``(nan, nan)``.
    """
    d = np.asarray(differences, dtype=float)
    if d.size == 0:
        return math.nan, math.nan
    if not np.any(d != 0.0):
        return 0.0, 1.0
    nonzero = d[d != 0.0]
    ranks = scipy.stats.rankdata(np.abs(nonzero))
    if nonzero.size <= EXACT_TIES_MAX and np.unique(ranks).size < ranks.size:
        # Ties in a small sample: scipy enumerates the exact null distribution through
        # its generic permutation test, about 0.15 s a call; the same enumeration over
        # the 2^n sign vectors, vectorised, gives the same p-value in well under 1 ms.
        w_plus = float(ranks[nonzero > 0].sum())
        w_minus = float(ranks.sum()) - w_plus
        signs = (np.arange(2**ranks.size)[:, None] >> np.arange(ranks.size)) & 1  # [2^n, n]
        null = signs @ ranks  # W+ under every assignment of signs
        centre = ranks.sum() / 2.0
        extreme = np.abs(null - centre) >= abs(w_plus - centre) - 1e-9 * max(1.0, centre)
        return min(w_plus, w_minus), float(extreme.mean())
    result = scipy.stats.wilcoxon(d, zero_method="wilcox", alternative="two-sided")
    return float(result.statistic), float(result.pvalue)


def paired_differences(
    scores: RunScores,
    reference: str,
    *,
    alpha: float = ALPHA,
    n_boot: int = N_BOOTSTRAP,
    confidence: float = CONFIDENCE,
    seed_key: str = "",
    family: Sequence[str] | None = None,
) -> pd.DataFrame:
    """Every other estimator against ``reference``, each on the runs the two share.

    Columns ``algo, reference, n_runs, n_zero, mean_diff, low, high, statistic, p_value,
    in_family, n_family, p_holm, significant``: ``mean_diff`` is the mean of
    ``score(algo) - score(reference)`` over the shared runs, ``low``/``high`` its paired
    stratified bootstrap interval, ``n_zero`` the zero differences (dropped by the
    Wilcoxon test), ``p_value`` the raw two-sided Wilcoxon p-value.  ``p_holm`` is Holm's
    correction across the rows whose estimator is in ``family`` (default: every row;
    the others, such as the oracle and random baselines, keep their raw p-value and a NaN
    ``p_holm``), ``n_family`` the number of comparisons in that family and
    ``significant = p_holm < alpha``.  ``ValueError`` if ``reference`` is absent.
    """
    ref = scores.index(reference)
    values = scores.scores  # values[a, r]
    records = []
    for a, algo in enumerate(scores.algos):
        if a == ref:
            continue
        mask = scores.shared([algo, reference])
        d = values[a, mask] - values[ref, mask]  # d[n]
        if d.size:
            key = f"{seed_key}/difference/{algo}/{reference}"
            index = stratified_indices(scores.strata[mask], n_boot, seeded_rng(key))
            low_arr, high_arr = percentile_interval(d[index].mean(axis=1), confidence)
            mean_diff, low, high = float(d.mean()), float(low_arr), float(high_arr)
        else:
            mean_diff = low = high = math.nan
        statistic, p_value = wilcoxon_test(d)
        records.append(
            {
                "algo": algo,
                "reference": reference,
                "n_runs": int(d.size),
                "n_zero": int(np.sum(d == 0.0)),
                "mean_diff": mean_diff,
                "low": low,
                "high": high,
                "statistic": statistic,
                "p_value": p_value,
            }
        )
    columns = [
        "algo",
        "reference",
        "n_runs",
        "n_zero",
        "mean_diff",
        "low",
        "high",
        "statistic",
        "p_value",
    ]
    table = pd.DataFrame.from_records(records, columns=columns)
    table["in_family"] = True if family is None else table["algo"].isin([str(a) for a in family])
    p_family = table["p_value"].where(table["in_family"]).to_numpy(dtype=float)
    table["n_family"] = int(table["in_family"].sum())
    table["p_holm"] = holm(p_family)
    table["significant"] = table["p_holm"] < alpha
    return table


def best_by_mean(
    scores: RunScores, higher_is_better: bool = True, candidates: Sequence[str] | None = None
) -> str:
    """The estimator with the best mean over the runs every estimator has (ties: the
    first by name), among ``candidates`` if given (e.g. without the oracle baseline);
    ``ValueError`` if no run has them all."""
    mask = scores.shared()
    if not mask.any():
        raise ValueError(
            "no run has every estimator (" + ", ".join(scores.algos) + "): no best by mean"
        )
    means = scores.scores[:, mask].mean(axis=1)
    signed = means if higher_is_better else -means
    eligible = [
        a for a, algo in enumerate(scores.algos) if candidates is None or algo in candidates
    ]
    if not eligible:
        raise ValueError("no candidate estimator in the table: no best by mean")
    return scores.algos[max(eligible, key=lambda a: (signed[a], -a))]


def mark_best(
    scores: RunScores,
    *,
    alpha: float = ALPHA,
    higher_is_better: bool = True,
    n_boot: int = N_BOOTSTRAP,
    seed_key: str = "",
    candidates: Sequence[str] | None = None,
) -> pd.DataFrame:
    """Which estimators a table should mark: the best by mean (``"best"``) and those not
    significantly different from it (``"tie"``: Holm-corrected Wilcoxon ``p >= alpha``).
    With ``candidates``, only they can be marked (bounds such as an oracle are not), and
    the Holm family is the candidates' comparisons with the best: the others are tested
    (raw ``p_value``) but neither corrected for nor marked.

    Everything is computed on the runs every estimator has, so the means and tests of one
    table share their runs.  Columns ``algo, best, n_runs, mean, mark, mean_diff, low,
    high, p_value, n_family, p_holm``: the paired difference to the best with its paired
    stratified bootstrap interval, and the raw and Holm-corrected Wilcoxon p-values (NaN
    for the best itself, and ``p_holm`` NaN outside the family).  ``ValueError`` if no
    run has every estimator.  The test is two-sided: an estimator with a lower mean that
    wins most runs significantly is unmarked too (it differs from the best).
    """
    best = best_by_mean(scores, higher_is_better, candidates)
    mask = scores.shared()
    common = scores.on_runs(mask)
    family = None if candidates is None else [a for a in candidates if a != best]
    tests = paired_differences(
        common, best, alpha=alpha, n_boot=n_boot, seed_key=seed_key, family=family
    ).set_index("algo")
    n_family = int(tests["in_family"].sum())
    means = common.scores.mean(axis=1)
    records = []
    for a, algo in enumerate(scores.algos):
        record = {"algo": algo, "best": best, "n_runs": int(mask.sum()), "mean": float(means[a])}
        if algo == best:
            record.update(mark=MARK_BEST, mean_diff=0.0, low=0.0, high=0.0)
            record.update(p_value=math.nan, p_holm=math.nan)
        else:
            test = tests.loc[algo]
            p = float(test["p_holm"])
            eligible = candidates is None or algo in candidates
            record["mark"] = MARK_TIE if eligible and p >= alpha else ""
            record.update({k: float(test[k]) for k in ("mean_diff", "low", "high", "p_value")})
            record["p_holm"] = p
        record["n_family"] = n_family
        records.append(record)
    columns = ["algo", "best", "n_runs", "mean", "mark", "mean_diff", "low", "high"]
    return pd.DataFrame.from_records(records, columns=[*columns, "p_value", "n_family", "p_holm"])


# --------------------------------------------------------------------------- profiles


def tau_grid(scores: RunScores, n: int = 101) -> FloatArray:
    """``n`` evenly spaced thresholds from the lowest to the highest run score."""
    values = scores.scores[~np.isnan(scores.scores)]
    if values.size == 0:
        raise ValueError("no run scores to take thresholds from")
    return np.linspace(values.min(), values.max(), n)


def performance_profiles(
    scores: RunScores,
    taus: Sequence[float] | FloatArray,
    *,
    n_boot: int = N_BOOTSTRAP,
    confidence: float = CONFIDENCE,
    seed_key: str = "",
) -> pd.DataFrame:
    """Share of runs with score ``>= tau`` for each estimator and threshold, with
    stratified bootstrap bands, on the runs every estimator has (one set of resamples
    for all).  Long format: ``algo, tau, n_runs, share, low, high``."""
    taus = np.asarray(taus, dtype=float)
    mask = scores.shared()
    if not mask.any():
        raise ValueError(
            "no run has every estimator (" + ", ".join(scores.algos) + "): no common profile"
        )
    values = scores.scores[:, mask]  # values[a, n]
    n = values.shape[1]
    above = (values[:, :, None] >= taus[None, None, :]).astype(float)  # above[a, n, t]
    index = stratified_indices(scores.strata[mask], n_boot, seeded_rng(f"{seed_key}/profile"))
    # counts[b, n]: how often resample b drew run n, so a resample's share is a product
    counts = np.zeros((n_boot, n))
    np.add.at(counts, (np.repeat(np.arange(n_boot), n), index.ravel()), 1.0)
    shares = (counts @ above) / n  # shares[a, b, t]
    low, high = percentile_interval(np.moveaxis(shares, 1, 0), confidence)  # low[a, t]
    point = above.mean(axis=1)  # point[a, t]
    frames = [
        pd.DataFrame(
            {
                "algo": algo,
                "tau": taus,
                "n_runs": n,
                "share": point[a],
                "low": low[a],
                "high": high[a],
            }
        )
        for a, algo in enumerate(scores.algos)
    ]
    return pd.concat(frames, ignore_index=True)


# --------------------------------------------------------------------------- everything


@dataclass(frozen=True)
class Comparison:
    """Every paper statistic of one group of rows (see :func:`compare`)."""

    reference: str
    """The estimator the paired differences are against."""
    aggregates: pd.DataFrame
    """:func:`aggregate_table` on the shared runs."""
    improvement: pd.DataFrame
    """:func:`probability_of_improvement` for every ordered pair."""
    differences: pd.DataFrame
    """:func:`paired_differences` against :attr:`reference`, on the runs every estimator
    has."""
    marks: pd.DataFrame
    """:func:`mark_best`."""
    profiles: pd.DataFrame
    """:func:`performance_profiles` on :attr:`taus`."""
    taus: FloatArray
    """Thresholds of the profiles."""


def compare(
    rows: pd.DataFrame,
    metric: str = DEFAULT_METRIC,
    *,
    strata: Sequence[str] = DEFAULT_STRATA,
    reference: str | None = None,
    taus: Sequence[float] | FloatArray | None = None,
    alpha: float = ALPHA,
    n_boot: int = N_BOOTSTRAP,
    seed_key: str = "",
    candidates: Sequence[str] | None = None,
    higher_is_better: bool = True,
) -> Comparison:
    """All the statistics of one table (for example one protocol x data kind x setting)
    from its result rows.  ``reference`` defaults to the best by mean; ``taus`` to 101
    thresholds over the observed scores.  ``seed_key`` should name the group (such as
    ``"digiovanni2020/myopic/defaults"``) so that each group has its own resamples.
    ``candidates`` limits which estimators can be the default reference or be marked,
    and are the Holm family of both sets of paired tests (against the best and against
    the reference).  The aggregates, the marks and the differences to the reference all
    use the runs every estimator has (one count, ``n_runs``, for the whole table); only
    P(X > Y) uses each pair's shared runs (its own ``n_runs``).  ``higher_is_better=False``
    (a metric such as regret): the best, and so the default reference and the marks, is
    the lowest mean, and P(X > Y) is the probability that X is *better* (lower); the
    aggregates, differences and profiles are of the metric as it is."""
    scores = run_scores(rows, metric, strata)
    if reference is None:
        reference = best_by_mean(scores, higher_is_better, candidates=candidates)
    else:
        scores.index(reference)
    grid = tau_grid(scores) if taus is None else np.asarray(taus, dtype=float)
    key = f"{seed_key}/{metric}"
    family = None if candidates is None else [a for a in candidates if a != reference]
    shared = scores.shared()
    if not shared.any():
        raise ValueError(
            "no run has every estimator ("
            + ", ".join(scores.algos)
            + "): compare fewer estimators or run the missing cells"
        )
    differences = paired_differences(
        scores.on_runs(shared),
        reference,
        alpha=alpha,
        n_boot=n_boot,
        seed_key=key,
        family=family,
    )
    return Comparison(
        reference=reference,
        aggregates=aggregate_table(scores, n_boot=n_boot, seed_key=key),
        improvement=probability_of_improvement(
            scores if higher_is_better else dataclasses.replace(scores, trials=-scores.trials),
            n_boot=n_boot,
            seed_key=key,
        ),
        differences=differences,
        marks=mark_best(
            scores,
            alpha=alpha,
            higher_is_better=higher_is_better,
            n_boot=n_boot,
            seed_key=key,
            candidates=candidates,
        ),
        profiles=performance_profiles(scores, grid, n_boot=n_boot, seed_key=key),
        taus=grid,
    )
