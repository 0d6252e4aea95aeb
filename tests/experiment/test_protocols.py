"""Protocols as data: expansion into cells, stable ids and seeds, errors."""

from __future__ import annotations

import json
import os
import subprocess
import sys
from collections import Counter

import pytest

from irl_bench.envs import paper_seeds
from irl_bench.experiment.protocol import (
    PAPER_DEFAULTS,
    ProtocolError,
    available_protocols,
    cell_seed,
    load_protocol,
    protocol_of_file,
    setting_label,
)

PAPER_SETTINGS = {
    # name: changes from the defaults N=100, omega=0.01, sigma2=0.1, mu0=0
    # (docs/protocol.md section 5)
    "defaults": {},
    "omega=0.05": {"omega": 0.05},
    "omega=0.5": {"omega": 0.5},
    "N=20": {"n_demos": 20},
    "N=50": {"n_demos": 50},
    "sigma2=0.01": {"sigma2": 0.01},
    "sigma2=1": {"sigma2": 1.0},
    "sigma2=5": {"sigma2": 5.0},
    "mu0=-1": {"mu0": -1.0},
}


def test_packaged_protocols_are_found():
    assert {"digiovanni2020", "smoke"} <= set(available_protocols())


def test_digiovanni2020_is_the_papers_sweep():
    protocol = load_protocol("digiovanni2020")
    cells = protocol.cells()
    assert len(cells) == 180  # 9 settings x 2 data kinds x 10 seeds
    assert len({cell.id for cell in cells}) == 180
    assert list(protocol.seeds) == paper_seeds() == list(range(20, 201, 20))
    assert Counter(cell.setting for cell in cells) == {name: 20 for name in PAPER_SETTINGS}
    assert Counter(cell.data_policy for cell in cells) == {"myopic": 90, "boltzmann": 90}
    for cell in cells:
        spec = cell.spec
        expected = {**PAPER_DEFAULTS, **PAPER_SETTINGS[cell.setting]}
        assert (spec.n_demos, spec.omega, spec.sigma2, spec.mu0) == (
            expected["n_demos"],
            expected["omega"],
            expected["sigma2"],
            expected["mu0"],
        )
        assert spec.trials == 20 and spec.horizon == 20
        assert spec.algos == ("meirl-det", "meirl-unif", "meirl-em")
        assert spec.policy == cell.data_policy
        assert spec.env == f"Grid16-seed{cell.layout_seed}"
        assert (
            spec.run_id
            == cell.id
            == (f"digiovanni2020/{cell.data_policy}/{cell.setting}/seed{cell.layout_seed}")
        )
        assert spec.seed == cell_seed(cell.id)
        assert cell.expected_rows == 20 * 5
        # The label the leaderboard derives from the parameters is the setting's name.
        assert setting_label(spec.n_demos, spec.omega, spec.sigma2, spec.mu0) == cell.setting
    assert "digiovanni2020/boltzmann/omega=0.05/seed140" in {cell.id for cell in cells}
    assert len({cell.spec.seed for cell in cells}) == 180


def test_smoke_is_small():
    cells = load_protocol("smoke").cells()
    assert len(cells) == 8
    assert all(cell.spec.trials == 3 and cell.spec.n_demos == 20 for cell in cells)
    assert {cell.data_policy for cell in cells} == {"myopic", "boltzmann"}


def test_cell_seed_is_pinned_and_63_bit():
    # Changing the derivation would silently change every published result: pin it.
    assert cell_seed("digiovanni2020/boltzmann/omega=0.05/seed140") == 4740085887576854351
    seeds = [cell_seed(f"x/{i}") for i in range(1000)]
    assert all(0 <= seed < 2**63 for seed in seeds)
    assert len(set(seeds)) == 1000


@pytest.mark.slow
def test_ids_and_seeds_are_stable_across_processes():
    here = [(cell.id, cell.spec.seed) for cell in load_protocol("digiovanni2020").cells()]
    code = (
        "import json; from irl_bench.experiment.protocol import load_protocol; "
        "print(json.dumps([[c.id, c.spec.seed] for c in load_protocol('digiovanni2020').cells()]))"
    )
    for hash_seed in ("1", "12345"):
        env = {**os.environ, "PYTHONHASHSEED": hash_seed}
        out = subprocess.run(
            [sys.executable, "-c", code], env=env, capture_output=True, text=True, check=True
        )
        assert [tuple(pair) for pair in json.loads(out.stdout)] == here


def test_cell_pattern_selects_ids():
    protocol = load_protocol("digiovanni2020")
    myopic_defaults = protocol.cells("*/myopic/defaults/*")
    assert len(myopic_defaults) == 10
    assert all(c.data_policy == "myopic" and c.setting == "defaults" for c in myopic_defaults)
    assert [c.id for c in protocol.cells("*/seed140")] == [
        c.id for c in protocol.cells() if c.layout_seed == 140
    ]
    assert protocol.cells("nothing*") == []


def test_unknown_protocol_suggests_a_name():
    with pytest.raises(ProtocolError, match="did you mean 'digiovanni2020'"):
        load_protocol("digiovani2020")
    with pytest.raises(ProtocolError, match="does not exist"):
        load_protocol("no/such/file.toml")


PROTOCOL_TEXT = """
[protocol]
name = "mine"
env = "Grid16-seed{seed}"
seeds = [140]
data = ["boltzmann"]
algos = ["meirl-unif"]
trials = 2
horizon = 5
[configs.meirl-unif]
epochs = 1
[defaults]
n_demos = 7
[[settings]]
name = "base"
[[settings]]
name = "wide"
omega = 0.5
[settings.configs.meirl-unif]
epochs = 2
"""


def test_protocol_from_a_path(tmp_path):
    path = tmp_path / "mine.toml"
    path.write_text(PROTOCOL_TEXT)
    protocol = load_protocol(str(path))
    cells = protocol.cells()
    assert [c.id for c in cells] == ["mine/boltzmann/base/seed140", "mine/boltzmann/wide/seed140"]
    base, wide = (c.spec for c in cells)
    assert (base.n_demos, base.omega, base.sigma2, base.mu0) == (7, 0.01, 0.1, 0.0)
    assert wide.omega == 0.5 and wide.n_demos == 7
    assert base.configs == {"meirl-unif": {"epochs": 1}}
    assert wide.configs == {"meirl-unif": {"epochs": 2}}
    assert cells[0].expected_rows == 2 * 3


@pytest.mark.parametrize(
    ("change", "message"),
    [
        (('data = ["boltzmann"]', 'data = ["greedy"]'), "data kind 'greedy'"),
        (("omega = 0.5", "omgea = 0.5"), "did you mean 'omega'"),
        (('name = "wide"', 'name = "base"'), "share a name"),
        (("trials = 2", "trials = 0"), "trials and horizon"),
        (('env = "Grid16-seed{seed}"', 'env = "Grid16-seed140"'), "must contain"),
        (("seeds = [140]", "seeds = [140, 140]"), "twice"),
        (("n_demos = 7", "n_demos = 2.5"), "positive integer"),
        (("horizon = 5", "horizon = 5 ="), "not valid TOML"),
    ],
)
def test_bad_protocols_are_explained(tmp_path, change, message):
    old, new = change
    assert old in PROTOCOL_TEXT
    path = tmp_path / "bad.toml"
    path.write_text(PROTOCOL_TEXT.replace(old, new, 1))
    with pytest.raises(ProtocolError, match=message):
        load_protocol(path)


def test_setting_label_names_changes_from_the_paper_defaults():
    assert setting_label(100, 0.01, 0.1, 0.0) == "defaults"
    assert setting_label(20, 0.01, 0.1, 0.0) == "N=20"
    assert setting_label(100, 0.01, 5.0, 0.0) == "sigma2=5"
    assert setting_label(20, 0.01, 0.1, -1.0) == "N=20,mu0=-1"
    assert setting_label(100, 0.05, 0.1, 0.0) == "omega=0.05"


def test_a_results_file_belongs_to_the_longest_protocol_name_that_fits():
    assert protocol_of_file("leaderboard/runs/digiovanni2020.csv.gz") == "digiovanni2020"
    assert protocol_of_file("digiovanni2020-birl.csv.gz") == "digiovanni2020"
    assert protocol_of_file("digiovanni2020-interactive.csv.gz") == "digiovanni2020-interactive"
    assert protocol_of_file("digiovanni2020-interactive-airl.csv") == "digiovanni2020-interactive"
    assert protocol_of_file("objectworld-birl.csv.gz") == "objectworld"
    assert protocol_of_file("digiovanni2020x.csv.gz") is None
    assert protocol_of_file("other.csv.gz") is None
