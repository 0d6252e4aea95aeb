"""ObjectWorld-v1 against the toolkit's rule (docs/protocol.md section 11.3, "ObjectWorld-v1:
the toolkit's rule"): reward, features and dynamics rebuilt cell by cell from the model's
own object list, object counts against the binomial, the Gymnasium checker, and v0 intact."""

from __future__ import annotations

import math
import warnings

import gymnasium
import numpy as np
import pytest
from gymnasium.utils.env_checker import check_env as gymnasium_check_env

import irl_bench  # noqa: F401  registers the ids
from irl_bench import MDPError, TabularMDP, make_mdp
from irl_bench.envs import suites
from irl_bench.envs.families.objectworld_v1 import place_objects
from irl_bench.envs.gym_env import registered_ids
from irl_bench.envs.registry import env_id

SIZE = 32
LAYOUTS = [0, 1, 2, 3, 4, 17, 2024]


def _nearest(mdp: TabularMDP, s: int) -> tuple[list[float], list[float]]:
    """Distances from cell ``s`` to the nearest object of each outer and inner colour, by a
    loop over the object list (``sqrt(2 n^2)`` for a colour no object carries, as the
    toolkit starts them)."""
    size = mdp.grid_shape[0]
    far = math.sqrt(2 * size * size)
    outer, inner = [far, far], [far, far]
    y, x = divmod(s, size)
    for cell, co, ci in zip(
        mdp.info["object_cells"], mdp.info["outer_colours"], mdp.info["inner_colours"], strict=True
    ):
        d = math.sqrt((cell // size - y) ** 2 + (cell % size - x) ** 2)
        outer[co] = min(outer[co], d)
        inner[ci] = min(inner[ci], d)
    return outer, inner


def _toolkit_reward(outer: list[float]) -> float:
    """The default tree of objectworlddefaultparams.m times R_SCALE = 5."""
    if outer[0] < 3:
        return 5.0 * (1.0 if outer[1] < 2 else -2.0)
    return 0.0


@pytest.mark.parametrize("seed", LAYOUTS)
def test_reward_and_features_follow_the_toolkit_rule_cell_by_cell(seed: int) -> None:
    mdp = make_mdp(f"ObjectWorld-seed{seed}-v1")
    cont = make_mdp(f"ObjectWorld[features=continuous]-seed{seed}-v1")
    assert mdp.n_states == 1024 and mdp.n_actions == 5 and mdp.theta_true is None
    assert mdp.gamma == 0.9
    cells = mdp.info["object_cells"]
    assert cells == sorted(set(cells))  # one object per cell at most
    assert mdp.features.shape == (1024, (SIZE - 1) * 4)
    for s in range(mdp.n_states):
        outer, inner = _nearest(mdp, s)
        assert mdp.reward[s] == _toolkit_reward(outer), s
        np.testing.assert_allclose(cont.features[s], outer + inner, rtol=0, atol=1e-12)
        for d in range(1, SIZE):
            block = mdp.features[s, (d - 1) * 4 : d * 4]
            expected = [float(v < d) for v in outer + inner]
            assert block.tolist() == expected, (s, d)
    np.testing.assert_array_equal(cont.reward, mdp.reward)
    assert set(np.unique(mdp.reward)) <= {-10.0, 0.0, 5.0}


def test_the_tests_are_strict_at_the_thresholds() -> None:
    """Cells exactly 3 from outer colour 0 are not "near" (the v0 rule, ``<=``, said they
    were): on these layouts some cell lies at distance exactly 3 or 2."""
    exact_three = exact_two = 0
    for seed in LAYOUTS[:5]:
        mdp = make_mdp(f"ObjectWorld[features=continuous]-seed{seed}-v1")
        d0, d1 = mdp.features[:, 0], mdp.features[:, 1]
        at_three = np.isclose(d0, 3.0) & (d1 >= 2)
        exact_three += int(at_three.sum())
        assert np.all(mdp.reward[at_three] == 0.0)
        at_two = (d0 < 3) & np.isclose(d1, 2.0)
        exact_two += int(at_two.sum())
        assert np.all(mdp.reward[at_two] == -10.0)
    assert exact_three > 0 and exact_two > 0


@pytest.mark.parametrize("seed", [0, 3])
@pytest.mark.slow  # over a second: the default suite stays under 90 s
def test_each_action_moves_as_intended_with_0_7_and_as_each_other_with_0_075(seed: int) -> None:
    mdp = make_mdp(f"ObjectWorld-seed{seed}-v1")
    # up, right, down, left, stay; off the grid the agent stays where it is
    offsets = [(-1, 0), (0, 1), (1, 0), (0, -1), (0, 0)]
    states = np.arange(mdp.n_states)
    for a in range(5):
        for s in range(mdp.n_states):
            expected: dict[int, float] = {}
            y, x = divmod(s, SIZE)
            for b, (dy, dx) in enumerate(offsets):
                ny, nx = y + dy, x + dx
                target = ny * SIZE + nx if 0 <= ny < SIZE and 0 <= nx < SIZE else s
                expected[target] = expected.get(target, 0.0) + (0.7 if b == a else 0.075)
            row = mdp.step_probability(np.full(1024, s), np.full(1024, a), states)
            assert row.sum() == pytest.approx(1.0, abs=1e-12)
            assert set(np.flatnonzero(row)) == set(expected), (s, a)
            for target, p in expected.items():
                assert row[target] == pytest.approx(p, abs=1e-12), (s, a, target)


def test_object_counts_follow_the_binomial_of_0_05_per_cell() -> None:
    """Counts over 400 layouts: mean 0.05 * 1024 = 51.2, sd sqrt(1024 * 0.05 * 0.95) =
    6.97, so the mean of 400 lies within 4 sd / 20 = 1.39 of 51.2; the outer colours split
    evenly (each object's is a fair coin)."""
    n, p, layouts = 1024, 0.05, 400
    counts, firsts = [], 0
    for seed in range(layouts):
        cells, outer, inner = place_objects(np.random.default_rng(seed), n, p, 2, 2)
        counts.append(len(cells))
        firsts += int(np.sum(outer == 0))
        assert set(outer.tolist()) <= {0, 1} and set(inner.tolist()) <= {0, 1}
    sd = math.sqrt(n * p * (1 - p))
    assert abs(np.mean(counts) - n * p) < 4 * sd / math.sqrt(layouts)
    assert 0.8 * sd < np.std(counts, ddof=1) < 1.2 * sd
    total = sum(counts)
    assert abs(firsts - total / 2) < 4 * math.sqrt(total / 4)
    # the builder draws its objects exactly so
    for seed in (0, 5):
        cells, _, _ = place_objects(np.random.default_rng(seed), n, p, 2, 2)
        assert make_mdp(f"ObjectWorld-seed{seed}-v1").info["object_cells"] == cells.tolist()


def test_odd_outer_colour_counts_place_the_last_colour_at_half_the_probability() -> None:
    rng = np.random.default_rng(0)
    _, outer, _ = place_objects(rng, 200_000, 0.05, 3, 1)
    share = np.bincount(outer, minlength=3) / 200_000
    # round 1: colours 0 and 1 at 0.025 each; round 2: colour 2 at 0.025 on the empty cells
    np.testing.assert_allclose(share, [0.025, 0.025, 0.025 * 0.95], atol=0.0015)


@pytest.mark.parametrize("gym_id", [f"irl_bench/ObjectWorld-seed{s}-v1" for s in (0, 4)])
def test_gymnasium_checker_passes_on_the_v1_ids(gym_id: str) -> None:
    with warnings.catch_warnings():
        warnings.simplefilter("error")
        gymnasium_check_env(gymnasium.make(gym_id).unwrapped)


def test_v1_is_a_second_version_and_unversioned_names_keep_meaning_v0() -> None:
    assert suites()["ObjectWorld"].version == 0 and suites()["ObjectWorld-v1"].version == 1
    ids = registered_ids("ObjectWorld-v1")
    assert ids == [f"irl_bench/ObjectWorld-seed{s}-v1" for s in range(5)] + [
        "irl_bench/ObjectWorld-v1"
    ]
    assert "irl_bench/ObjectWorld-seed0-v0" in registered_ids("ObjectWorld")
    v0, v1 = make_mdp("ObjectWorld-seed0"), make_mdp("irl_bench/ObjectWorld-seed0-v1")
    assert make_mdp("irl_bench/ObjectWorld-seed0-v0") is v0
    assert (v0.name, v1.name) == ("ObjectWorld-seed0", "ObjectWorld-seed0-v1")
    assert (env_id(v0), env_id(v1)) == (
        "irl_bench/ObjectWorld-seed0-v0",
        "irl_bench/ObjectWorld-seed0-v1",
    )
    assert len(v0.info["object_cells"]) == 51 and set(np.unique(v0.reward)) == {-1.0, 0.0, 1.0}
    env = gymnasium.make("irl_bench/ObjectWorld-v1", layout_seed=9)
    assert env.unwrapped.mdp.name == "ObjectWorld-seed9-v1"
    with pytest.raises(MDPError, match=r"ObjectWorld is irl_bench/\.\.\.-v0, irl_bench/\.\.\.-v1"):
        make_mdp("ObjectWorld-seed0-v7")
