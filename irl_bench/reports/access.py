"""What each estimator of a protocol received: the model, or interaction with a budget.

Rows of an interactive algorithm (:class:`~irl_bench.algorithms.base.InteractiveIRLAlgorithm`)
carry their step budget in ``config["budget"]`` and the steps they took in ``env_steps``;
rows fitted on the model have neither.  The leaderboard prints this beside the tables, so a
reader sees which estimators learned from the model and which from how many steps.
"""

from __future__ import annotations

import json
from collections.abc import Sequence

import pandas as pd

from irl_bench.reports import escape
from irl_bench.reports.tables import label


def access_table(rows: pd.DataFrame, protocol: str) -> pd.DataFrame:
    """Per estimator of ``protocol``'s rows: ``budget`` (steps allowed per fit, 0 for a
    fit on the model), ``env_steps`` (mean steps taken per fit) and ``access``."""
    part = rows[rows["protocol"] == protocol]
    records = []
    for algo, group in part.groupby("algo", sort=False):
        configs = group["config"].astype(str) if "config" in group else ["{}"]
        budgets = {_budget(text) for text in configs}
        steps = (
            pd.to_numeric(group["env_steps"], errors="coerce").fillna(0)
            if "env_steps" in group
            else pd.Series(0.0, index=group.index)
        )
        budget = max(budgets)
        records.append(
            {
                "algo": algo,
                "access": "interaction" if budget or steps.max() > 0 else "model",
                "budget": budget,
                "env_steps": float(steps.mean()),
            }
        )
    return pd.DataFrame.from_records(records, columns=["algo", "access", "budget", "env_steps"])


def _budget(config: str) -> int:
    try:
        value = json.loads(config).get("budget")
    except (ValueError, AttributeError):
        return 0
    return int(value) if isinstance(value, int | float) and value else 0


def access_lines(rows: pd.DataFrame, protocol: str) -> list[str]:
    """README: one sentence naming the estimators that learned from interaction, with
    their budgets and the steps they took (nothing when every estimator used the model)."""
    table = access_table(rows, protocol)
    interactive = table[table["access"] == "interaction"]
    if interactive.empty:
        return []
    each = ", ".join(
        f"{escape.markdown(label(r.algo))} (budget {r.budget:,} steps per fit, "
        f"{r.env_steps:,.0f} taken on average)"
        for r in interactive.itertuples(index=False)
    )
    others = table[table["access"] == "model"]["algo"]
    rest = (
        "; the others (" + ", ".join(escape.markdown(label(a)) for a in others) + ") were "
        "fitted on the model"
        if len(others)
        else ""
    )
    return [
        f"Access: learned from the demonstrations and interaction with reward-free "
        f"environments: {each}{rest}. Every estimate is scored exactly on the true model.",
        "",
    ]


def with_access(summary: pd.DataFrame, rows: pd.DataFrame) -> pd.DataFrame:
    """``summary`` with what each estimator received (:mod:`irl_bench.reports.access`):
    ``access`` ("model" or "interaction"), ``budget`` (environment steps allowed per fit,
    0 for a fit on the model) and ``env_steps_per_fit`` (steps taken per fit)."""
    if summary.empty:
        return summary.assign(access=pd.Series(dtype=str), budget=0, env_steps_per_fit=0.0)
    tables = [
        access_table(rows, str(protocol)).assign(protocol=protocol)
        for protocol in summary["protocol"].unique()
    ]
    access = pd.concat(tables, ignore_index=True).rename(columns={"env_steps": "env_steps_per_fit"})
    return summary.merge(access, on=["protocol", "algo"], how="left", validate="many_to_one")


def access_cells(summary: pd.DataFrame, protocol: str, algos: Sequence[str]) -> list[str] | None:
    """Per estimator of ``algos``: "model", or its budget ("100,000 steps"); None when every
    estimator of ``protocol`` was fitted on the model (the tables then show no access row)."""
    part = summary[summary["protocol"] == protocol]
    if "access" not in part or not (part["access"] == "interaction").any():
        return None
    first = part.drop_duplicates("algo").set_index("algo")
    interactive = first["access"] == "interaction"
    return [f"{int(first.loc[a, 'budget']):,} steps" if interactive[a] else "model" for a in algos]
