"""Estimators of shared cells side by side: a protocol whose cells are another's
(``[protocol] cells_of``, :mod:`irl_bench.experiment.protocol`) is reported with the
other protocol's estimators on those cells.

The interactive track (``digiovanni2020-interactive``) runs AIRL and GAIL on cells of
``digiovanni2020``: the same seeds, so the same demonstrations, initialisation and start
states, under its own cell ids.  :func:`with_shared_rows` copies the other protocol's rows
of those cells into it, relabelled with the sharing protocol's ids, so that its tables,
statistics and figures pair AIRL and GAIL with the model-based estimators run by run.
The copies keep every value; a copy is made only where the run seeds agree, so rows of a
cell that is not in fact the same are never paired.
"""

from __future__ import annotations

import functools

import pandas as pd

from irl_bench.defaults import BASELINES
from irl_bench.experiment.cells import shared_cell_id

__all__ = ["sharing_protocols", "with_shared_rows"]


@functools.cache
def _cells_of(protocol: str) -> str:
    """The protocol whose cells the packaged protocol ``protocol`` shares ("" if none, or
    if ``protocol`` is not a packaged protocol)."""
    from irl_bench.experiment.protocol import ProtocolError, available_protocols, load_protocol

    if protocol not in available_protocols():
        return ""
    try:
        return load_protocol(protocol).cells_of
    except ProtocolError:
        return ""


def sharing_protocols(protocols: list[str]) -> dict[str, str]:
    """Protocol -> the protocol whose cells it shares, for those of ``protocols`` that do."""
    return {name: other for name in protocols if (other := _cells_of(name))}


def with_shared_rows(rows: pd.DataFrame) -> pd.DataFrame:
    """``rows`` (merged, with a ``protocol`` column) plus, for every protocol P of them
    that shares the cells of a protocol Q, Q's rows of those cells relabelled as P's
    (``protocol`` and ``run_id``): every estimator of Q but the baselines, which P's cells
    fit themselves.  A run of Q is copied only where its seed is that of P's cell."""
    sharing = sharing_protocols(list(dict.fromkeys(rows["protocol"].astype(str))))
    if not sharing:
        return rows
    copies = []
    for protocol, other in sharing.items():
        own = rows[rows["protocol"] == protocol]
        seeds = own.groupby("run_id")["seed"].first()
        wanted = {shared_cell_id(other, str(run)): (str(run), seed) for run, seed in seeds.items()}
        theirs = rows[
            (rows["protocol"] == other)
            & rows["run_id"].isin(list(wanted))
            & ~rows["algo"].isin([*BASELINES, *own["algo"].unique()])
        ]
        if theirs.empty:
            continue
        own_ids = theirs["run_id"].map({run: ids[0] for run, ids in wanted.items()})
        own_seeds = theirs["run_id"].map({run: ids[1] for run, ids in wanted.items()})
        same_seed = (theirs["seed"].astype("int64") == own_seeds.astype("int64")).to_numpy()
        copy = theirs[same_seed].copy()
        copy["run_id"] = own_ids[same_seed]
        copy["protocol"] = protocol
        copies.append(copy)
    if not copies:
        return rows
    return pd.concat([rows, *copies], ignore_index=True)
