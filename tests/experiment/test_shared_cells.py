"""``[protocol] cells_of``: a protocol whose cells are another's (same seeds, so the same
data), checked when read, and run to the same baseline rows."""

from __future__ import annotations

import numpy as np
import pandas as pd
import pytest

from irl_bench.experiment.cells import cell_seed, shared_cell_id
from irl_bench.experiment.protocol import ProtocolError, load_protocol
from irl_bench.experiment.runner import execute_run

BASE = """
[protocol]
name = "base"
env = "Grid16-seed{seed}"
seeds = [140, 180]
data = ["myopic", "boltzmann"]
algos = ["meirl-det"]
trials = 2
horizon = 5
[defaults]
n_demos = 4
[[settings]]
name = "defaults"
[[settings]]
name = "wide"
omega = 0.5
"""

SHARING = """
[protocol]
name = "sharing"
env = "Grid16-seed{seed}"
seeds = [180]
data = ["boltzmann"]
algos = ["meirl-unif"]
trials = 1
horizon = 5
cells_of = "./base.toml"
[defaults]
n_demos = 4
[[settings]]
name = "wide"
omega = 0.5
"""


def _write(tmp_path, sharing: str = SHARING):
    (tmp_path / "base.toml").write_text(BASE)
    path = tmp_path / "sharing.toml"
    path.write_text(sharing)
    return path


def test_a_shared_cell_keeps_its_id_and_takes_the_other_cells_seed(tmp_path):
    protocol = load_protocol(_write(tmp_path))
    assert protocol.cells_of == "base"
    (cell,) = protocol.cells()
    assert cell.id == "sharing/boltzmann/wide/seed180"
    assert cell.seed_id == "base/boltzmann/wide/seed180"
    assert cell.spec.run_id == cell.id
    base = {c.id: c for c in load_protocol(tmp_path / "base.toml").cells()}
    assert cell.spec.seed == base[cell.seed_id].spec.seed == cell_seed(cell.seed_id)
    assert cell.spec.seed != cell_seed(cell.id)


def test_the_shared_cell_draws_the_same_data_and_baselines(tmp_path):
    """Same seed, so the same demonstrations: the baselines' rows (true-theta scores the
    data's world, random-theta draws from the cell's streams) are equal but for the id
    (and the last bits of their scores)."""
    (cell,) = load_protocol(_write(tmp_path)).cells()
    other = {c.id: c for c in load_protocol(tmp_path / "base.toml").cells()}[cell.seed_id]
    mine, theirs = pd.DataFrame(execute_run(cell.spec)), pd.DataFrame(execute_run(other.spec))
    for algo in ("true-theta", "random-theta"):
        a = mine[(mine["algo"] == algo) & (mine["trial"] == 0)].iloc[0]
        b = theirs[(theirs["algo"] == algo) & (theirs["trial"] == 0)].iloc[0]
        assert a["run_id"] != b["run_id"]
        for column in ("seed", "theta", "n_demos"):
            assert a[column] == b[column], column
        # Scores of J trials are computed together: another J may round the last bit.
        for column in ("paper_total", "normalized_return"):
            assert a[column] == pytest.approx(b[column], rel=1e-12, abs=1e-12), column
    assert np.isfinite(mine["paper_total"]).all()


def test_shared_cell_id_replaces_the_protocol_part():
    assert shared_cell_id("q", "p/myopic/N=20/seed7") == "q/myopic/N=20/seed7"


@pytest.mark.parametrize(
    ("old", "new", "message"),
    [
        ("omega = 0.5", "omega = 0.4", "setting 'wide' has omega = 0.4, its 0.5"),
        ("seeds = [180]", "seeds = [181]", "seed 181 is not one of its"),
        ("horizon = 5", "horizon = 6", "horizon 6 is not 5"),
        ('name = "wide"', 'name = "narrow"', "setting 'narrow' is not one of its"),
        ('cells_of = "./base.toml"', 'cells_of = "./none.toml"', "cells_of: protocol file"),
        ('cells_of = "./base.toml"', 'cells_of = "./sharing.toml"', "names this protocol itself"),
        ('cells_of = "./base.toml"', "cells_of = 3", "must name a protocol"),
    ],
)
def test_cells_that_are_not_the_other_protocols_are_refused(tmp_path, old, new, message):
    assert old in SHARING
    path = _write(tmp_path, SHARING.replace(old, new, 1))
    with pytest.raises(ProtocolError, match=message.replace("(", r"\(")):
        load_protocol(path)


def test_the_interactive_track_shares_digiovanni2020s_cells():
    interactive = load_protocol("digiovanni2020-interactive")
    assert interactive.cells_of == "digiovanni2020"
    paper = {c.id: c.spec.seed for c in load_protocol("digiovanni2020").cells()}
    cells = interactive.cells()
    assert len(cells) == 20
    for cell in cells:
        assert cell.id.startswith("digiovanni2020-interactive/")
        assert cell.spec.seed == paper[shared_cell_id("digiovanni2020", cell.id)]
