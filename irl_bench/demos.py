"""Demonstration data sets: the data every IRL algorithm learns from.

CONTRACT (fixed; other modules rely on these names and shapes). The owner of
issue 3 completes validation, ``save`` and ``load``.
"""

from __future__ import annotations

import dataclasses
from typing import Any

import numpy as np

from irl_bench.type_aliases import FloatArray, IntArray

FORMAT_VERSION = 1


class DemonstrationError(ValueError):
    """A demonstration data set or file that is malformed or does not fit its MDP."""


@dataclasses.dataclass(frozen=True, eq=False)
class Demonstrations:
    """Trajectories of ``m`` experts, ``N`` data points, ``T`` steps each."""

    states: IntArray
    """``[m, N, T]`` int64 state ``s_t`` of expert ``i`` in data point ``n``."""
    actions: IntArray
    """``[m, N, T]`` int64 intended action ``a_t`` taken in ``states``."""
    expert_features: FloatArray
    """``[S, p]`` expert features ``eta(s)`` (known to the algorithms)."""
    env_id: str = ""
    """Environment the data came from, for example ``irl_bench/Grid16-seed140-v0``."""
    layout_seed: int | None = None
    experts: dict[str, Any] = dataclasses.field(default_factory=dict)
    """JSON-able expert configuration (weights alpha, sigma2, omega, mu0, ...)."""
    policy: str = "myopic"
    """Policy kind of the experts: myopic, boltzmann, optimal or random."""
    data_seed: int | None = None
    format_version: int = FORMAT_VERSION

    @property
    def n_experts(self) -> int:
        return int(self.states.shape[0])

    @property
    def n_demos(self) -> int:
        return int(self.states.shape[1])

    @property
    def horizon(self) -> int:
        return int(self.states.shape[2])
