"""Shared fixtures: the published paper layouts, a Grid16 model, seeded generators."""

from __future__ import annotations

import json
from pathlib import Path
from typing import Any

import numpy as np
import pytest

from irl_bench import TabularMDP, make_mdp

DATA = Path(__file__).parent / "data"


@pytest.fixture(scope="session")
def paper_layouts() -> dict[int, dict[str, Any]]:
    """``{seed: {"centers_x": rows [8], "centers_y": cols [8], "theta_true": [9]}}`` as
    published in the paper's per-run results (``tests/data/paper_layouts.json``)."""
    with (DATA / "paper_layouts.json").open() as handle:
        layouts = json.load(handle)["layouts"]
    return {int(seed): entry for seed, entry in layouts.items()}


@pytest.fixture(scope="session")
def grid140() -> TabularMDP:
    """The paper's seed-140 Grid16 MDP."""
    return make_mdp("Grid16-seed140")


@pytest.fixture
def rng() -> np.random.Generator:
    """A fresh generator with a fixed seed, so every test draws the same numbers."""
    return np.random.default_rng(20200329)
