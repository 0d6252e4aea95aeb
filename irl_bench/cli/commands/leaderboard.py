"""``irl-bench leaderboard``: the files of :data:`irl_bench.reports.outputs.OUTPUTS`."""

from __future__ import annotations

import argparse
import sys
from pathlib import Path

from irl_bench.cli.commands.results import run_verify
from irl_bench.cli.parser import UsageError
from irl_bench.reports.outputs import outputs_help

HELP = (
    "summarise results files into a leaderboard (CSV, markdown, LaTeX, HTML, paper "
    "statistics, Fig. 2/4 plots)"
)

DEFAULT_OUT = Path("results") / "leaderboard"
"""Default output directory: never the committed ``leaderboard/``."""


def add_arguments(parser: argparse.ArgumentParser) -> None:
    parser.epilog = outputs_help()
    parser.add_argument(
        "--results",
        type=Path,
        nargs="+",
        default=None,
        metavar="PATH",
        help="results files (.csv or .csv.gz, any schema version), merged: a row present in "
        "several files must agree in what defines it (data settings, config, seed); its "
        "measured values may differ (another CPU's rounding, an optimiser that ended "
        "elsewhere): the copy of the first file given is kept, and agreement.csv says how "
        "far the copies are; rows of several protocols are reported per protocol "
        "(default: every results/*.csv)",
    )
    parser.add_argument(
        "--out",
        type=Path,
        default=DEFAULT_OUT,
        help=f"output directory (default: {DEFAULT_OUT}/; the committed leaderboard is "
        "rebuilt with --out leaderboard/)",
    )
    parser.add_argument(
        "--reference",
        default=None,
        metavar="NAME",
        help="estimator the paired differences are computed against (default: the best IRL "
        "estimator by mean in each table, the baselines excluded)",
    )
    parser.add_argument(
        "--notes",
        type=Path,
        default=None,
        help="markdown copied verbatim into README.md (default: OUT/NOTES.md if it exists)",
    )
    parser.add_argument(
        "--algos",
        nargs="+",
        default=None,
        metavar="NAME",
        help="the estimators to report, in this order, in every table and figure (default: "
        "every estimator of the results, the paper's first); the statistics (best, Holm "
        "family, shared runs) are computed among them; a name the results do not have is "
        "an error listing those they have",
    )
    parser.add_argument(
        "--no-baselines",
        action="store_true",
        help="leave out the baselines true-theta and random-theta (the oracle and the "
        "random reward) everywhere",
    )
    parser.add_argument(
        "--metric",
        default="paper_total",
        metavar="NAME",
        help="the metric of the mean-and-2-s.e. tables (tables.tex, table-*.tex): "
        "paper_total (default, the paper's total reward) or a summary metric of the "
        "registry (normalized_return, expected_return, regret, policy_agreement, epic, "
        "reward_corr: docs/protocol.md section 6; for regret and epic, better when lower, "
        "the lowest mean is marked); the statistics table stays on normalized_return",
    )
    parser.add_argument(
        "--no-reproduction",
        action="store_true",
        help="leave out the comparison with the published means (reproduction.csv, its "
        "LaTeX table and README section)",
    )
    parser.add_argument("--no-plots", action="store_true", help="skip the figures (PNG and PDF)")
    parser.add_argument(
        "--verify",
        action="store_true",
        help="first recompute every row's metrics from its stored reward (as 'results "
        "verify'); exit 1 and write nothing when a row disagrees",
    )
    parser.add_argument(
        "--force",
        action="store_true",
        help="replace or remove files in --out under an output's name that irl-bench did not "
        "write (no generated mark, not in its manifest) or that are inputs of this call; "
        "without it such a file is refused and nothing is changed",
    )


def main(args: argparse.Namespace) -> int:
    # The report writers and the results store load pandas and matplotlib: imported when
    # the command runs, not whenever the command line builds its parser.
    from irl_bench.reports.leaderboard import LeaderboardError, write_leaderboard
    from irl_bench.results import ResultsError
    from irl_bench.studies.digiovanni2020.report import check_summary

    results = args.results
    if results is None:
        results = sorted(Path("results").glob("*.csv"))
        if not results:
            raise UsageError("no results/*.csv found; pass --results PATH (run a sweep first)")
    if args.verify and not run_verify(results, workers=None):
        sys.stderr.write("leaderboard: nothing written (--verify found disagreeing rows)\n")
        return 1
    try:
        written = write_leaderboard(
            results,
            args.out,
            notes=args.notes,
            plots=not args.no_plots,
            reference=args.reference,
            force=args.force,
            algos=args.algos,
            baselines=not args.no_baselines,
            metric=args.metric,
            reproduction=not args.no_reproduction,
        )
    except (LeaderboardError, ResultsError) as error:
        raise UsageError(str(error)) from None
    except OSError as error:  # write_leaderboard turns its own I/O errors into the above
        raise UsageError(f"cannot write the leaderboard to {args.out}: {error}") from None
    summary = written.summary
    sys.stderr.write(
        f"leaderboard: {len(summary)} groups from {len(results)} file(s) -> {written.out}/ "
        f"({', '.join(p.name for p in written.files)})\n"
    )
    if written.reproduction is not None:
        repro = written.reproduction
        check = check_summary(repro)
        sys.stderr.write(
            "reproduction: "
            + (
                check.text()
                if check is not None
                else f"{int(repro['within'].sum())} of {len(repro)} published means lie "
                "within the combined uncertainty"
            )
            + "\n"
        )
    return 0
