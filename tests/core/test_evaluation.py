"""Metrics against hand-computed values, the oracle's exact scores, Monte Carlo, EPIC."""

from __future__ import annotations

from pathlib import Path

import numpy as np
import pytest

from irl_bench import TabularMDP
from irl_bench.algorithms import get
from irl_bench.evaluation import (
    EPIC_UNDEFINED,
    METRICS,
    POLICY_METRICS,
    Evaluator,
    epic_distance,
    evaluate,
    greedy_policies,
    metric_names,
    metrics,
    metrics_table,
    monte_carlo_paper_total,
    policy_metrics,
    state_reward_epic,
    summary_metrics,
)


@pytest.fixture(scope="module")
def chain() -> TabularMDP:
    """Three states in a row, deterministic ``0 = left``, ``1 = right`` (walls hold),
    true reward ``r = [0, 1, 3]`` of the arrival state, horizon 3, gamma 0.9."""
    transition = np.zeros((3, 2, 3))
    for s in range(3):
        transition[s, 0, max(s - 1, 0)] = 1.0
        transition[s, 1, min(s + 1, 2)] = 1.0
    return TabularMDP(
        transition=transition,
        features=np.eye(3),
        theta_true=np.array([0.0, 1.0, 3.0]),
        initial=np.full(3, 1 / 3),
        gamma=0.9,
        horizon=3,
        name="chain3",
    )


def test_chain_metrics_by_hand(chain: TabularMDP) -> None:
    starts = np.array([0, 2, 2])
    ev = Evaluator(chain, starts)
    # pi* = right everywhere: V*_3 = [1+3+3, 3+3+3, 9] = [7, 9, 9], J* = 25/3.
    np.testing.assert_array_equal(ev.pi_star, [1, 1, 1])
    np.testing.assert_allclose(ev.values_star, [7, 9, 9], rtol=0, atol=1e-12)
    assert ev.j_star == pytest.approx(25 / 3, abs=1e-12)
    # Uniform policy, V_k = P_u (r + V_{k-1}): V_1 = [.5, 1.5, 2], V_2 = [1.5, 2.75, 3.75],
    # V_3 = [2.625, 4.125, 5.25]; J_unif = 12 / 3 = 4.
    np.testing.assert_allclose(ev.values_uniform, [2.625, 4.125, 5.25], rtol=0, atol=1e-12)
    assert ev.j_uniform == pytest.approx(4.0, abs=1e-12)

    # Estimate A = [3, 1, 0]: go left everywhere; true values [0, 0, 1], J = 1/3.
    # Estimate B = [0, 5, 1]: cycle 1 <-> 2, pi = [right, right, left];
    # true values from 0: 1+3+1 = 5, from 1: 3+1+3 = 7, from 2: 1+3+1 = 5, J = 17/3.
    out = ev.evaluate(np.array([[3.0, 1.0, 0.0], [0.0, 5.0, 1.0], [0.0, 1.0, 3.0]]))
    assert tuple(out) == METRICS  # in the order of the results schema
    np.testing.assert_allclose(out["paper_total"], [0 + 1 + 1, 5 + 5 + 5, 7 + 9 + 9], atol=1e-12)
    np.testing.assert_allclose(out["expected_return"], [1 / 3, 17 / 3, 25 / 3], atol=1e-12)
    np.testing.assert_allclose(out["regret"], [8.0, 8 / 3, 0.0], atol=1e-12)
    np.testing.assert_allclose(
        out["normalized_return"], [-11 / 13, (17 / 3 - 4) / (13 / 3), 1.0], atol=1e-12
    )
    # Right is the only optimal action in every state (Q*(2, left) = 1 + 27 < 3 + 27).
    np.testing.assert_allclose(out["policy_agreement"], [0.0, 2 / 3, 1.0], atol=1e-15)
    # [3, 1, 0] against [0, 1, 3]: centred [5, -1, -4]/3 and [-4, -1, 5]/3, rho = -39/42.
    # Arrivals of uniform (s, a) are uniform on this chain, so EPIC uses the same rho.
    rho_b = np.corrcoef([0.0, 5.0, 1.0], [0.0, 1.0, 3.0])[0, 1]
    np.testing.assert_allclose(out["reward_corr"], [-13 / 14, rho_b, 1.0], atol=1e-12)
    np.testing.assert_allclose(
        out["epic"], [np.sqrt(27 / 28), np.sqrt((1 - rho_b) / 2), 0.0], atol=1e-12
    )


def test_ties_count_as_agreement(chain: TabularMDP) -> None:
    flat = TabularMDP(
        transition=chain.transition,
        features=np.eye(3),
        theta_true=np.ones(3),
        initial=chain.initial,
        horizon=3,
    )
    out = evaluate(flat, np.array([[3.0, 1.0, 0.0], [0.0, 0.0, 5.0]]), np.array([0]))
    # Every action is optimal for a constant reward.
    np.testing.assert_array_equal(out["policy_agreement"], [1.0, 1.0])


def test_true_theta_scores_exactly_one_and_zero(grid140: TabularMDP, rng) -> None:
    true = get("true-theta")().fit_trials(grid140, None, [rng, rng])  # type: ignore[arg-type]
    random = get("random-theta")().fit_trials(grid140, None, [rng] * 5)  # type: ignore[arg-type]
    rewards = np.stack(
        [random[0].reward, true[0].reward, *(e.reward for e in random[1:]), true[1].reward]
    )
    ev = Evaluator(grid140, rng.integers(grid140.n_states, size=10))
    out = ev.evaluate(rewards)
    for k in (1, 6):
        assert out["normalized_return"][k] == 1.0
        assert out["regret"][k] == 0.0
        assert out["policy_agreement"][k] == 1.0
        assert out["paper_total"][k] == ev.total_star
    assert np.all(out["regret"][[0, 2, 3, 4, 5]] > 0)
    # A positive rescaling of the true reward plans the same policy: also exact.
    scaled = ev.evaluate(2.5 * grid140.reward[None] + 1.0)
    assert scaled["regret"][0] == 0.0 and scaled["normalized_return"][0] == 1.0


def test_batched_equals_one_at_a_time(grid140: TabularMDP, rng) -> None:
    rewards = rng.standard_normal((6, 9)) @ grid140.features.T
    ev = Evaluator(grid140, rng.integers(grid140.n_states, size=10))
    batch = ev.evaluate(rewards)
    for k in range(6):
        one = ev.evaluate(rewards[k])
        for metric in METRICS:
            assert one[metric][0] == pytest.approx(batch[metric][k], rel=1e-12, abs=1e-12)


@pytest.mark.slow  # over a second: the default suite stays under 90 s
def test_paper_total_agrees_with_monte_carlo(grid140: TabularMDP, rng) -> None:
    reward = rng.standard_normal(9) @ grid140.features.T
    starts = rng.integers(grid140.n_states, size=10)
    ev = Evaluator(grid140, starts)
    exact = ev.evaluate(reward)["paper_total"][0]
    policy = greedy_policies(grid140, reward[None])[0]
    estimate, se = monte_carlo_paper_total(grid140, policy, starts, 150, rng)
    assert se > 0
    # A 4-sigma band: fails with probability 6e-5 under a correct implementation.
    assert abs(estimate - exact) < 4 * se, (estimate, exact, se)


def _dense(mdp: TabularMDP, reward: np.ndarray) -> np.ndarray:
    """``R[s, a, s'] = r(s')``."""
    return np.broadcast_to(reward[None, None, :], mdp.transition.shape)


def test_epic_dense_form_equals_state_reward_form(grid140: TabularMDP, rng) -> None:
    coverage = grid140.transition / (grid140.n_states * grid140.n_actions)
    for _ in range(3):
        reward = rng.standard_normal(9) @ grid140.features.T
        dense = epic_distance(
            _dense(grid140, reward), _dense(grid140, grid140.reward), coverage, gamma=0.9
        )
        fast = state_reward_epic(grid140, reward[None])[0]
        assert dense == pytest.approx(fast, abs=1e-12)


def test_epic_zero_for_rescaling_and_potential_shaping(grid140: TabularMDP, rng) -> None:
    r = grid140.reward
    assert state_reward_epic(grid140, (3.7 * r + 2.0)[None])[0] == pytest.approx(0.0, abs=1e-7)
    assert state_reward_epic(grid140, (-r)[None])[0] == pytest.approx(1.0, abs=1e-12)
    coverage = grid140.transition / (grid140.n_states * grid140.n_actions)
    true = _dense(grid140, r)
    potential = rng.standard_normal(grid140.n_states) * 5  # Phi[s]
    shaped = 0.4 * (true + 0.9 * potential[None, None, :] - potential[:, None, None])
    assert epic_distance(shaped, true, coverage, gamma=0.9) == pytest.approx(0.0, abs=1e-7)
    # Shaping with the wrong discount is a real change of the reward: EPIC sees it.
    wrong = true + 0.5 * potential[None, None, :] - potential[:, None, None]
    assert epic_distance(wrong, true, coverage, gamma=0.9) > 0.1
    # Sanity: the raw Pearson distance of the shaped reward is far from 0.
    assert np.corrcoef(shaped.ravel(), true.ravel())[0, 1] < 0.9


def test_epic_in_unit_interval(grid140: TabularMDP, rng) -> None:
    rewards = rng.standard_normal((200, grid140.n_states)) * rng.exponential(3, (200, 1))
    epic = state_reward_epic(grid140, rewards)
    assert np.all((epic >= 0) & (epic <= 1))
    coverage = grid140.transition / (grid140.n_states * grid140.n_actions)
    general = rng.standard_normal((3, *grid140.transition.shape))
    d = epic_distance(general, _dense(grid140, grid140.reward), coverage, gamma=0.9)
    assert np.all((d >= 0) & (d <= 1))


def test_constant_estimate_convention(grid140: TabularMDP) -> None:
    out = evaluate(grid140, np.full((1, grid140.n_states), -0.7), np.arange(10))
    assert out["epic"][0] == EPIC_UNDEFINED == pytest.approx(np.sqrt(0.5))
    assert out["reward_corr"][0] == 0.0
    assert np.isfinite(out["paper_total"][0])


def test_bad_inputs(grid140: TabularMDP) -> None:
    ev = Evaluator(grid140, np.arange(10))
    with pytest.raises(ValueError, match="shape"):
        ev.evaluate(np.zeros((2, 5)))
    with pytest.raises(ValueError, match="non-finite"):
        ev.evaluate(np.full((1, grid140.n_states), np.nan))
    with pytest.raises(ValueError, match="start_states"):
        Evaluator(grid140, np.array([0, 256]))


# --------------------------------------------------------------------------- the registry

ROOT = Path(__file__).resolve().parents[2]


def test_the_built_in_metrics_are_declared_as_the_protocol_defines_them() -> None:
    assert METRICS == metric_names() == tuple(m.name for m in metrics())
    assert all(m.version == 1 for m in metrics())  # the first wave's columns
    # The policy-derived ones are reproduced across machines with the policy (section 8).
    assert policy_metrics() == POLICY_METRICS
    assert set(METRICS) - set(policy_metrics()) == {"epic", "reward_corr"}
    # docs/protocol.md section 6 holds the registry's definitions, verbatim.
    text = (ROOT / "docs" / "protocol.md").read_text(encoding="utf-8")
    section = text[text.index("## 6. Metrics") : text.index("## 7.")]
    assert metrics_table() in section


def test_the_summary_metrics_are_the_committed_leaderboards_means() -> None:
    summary = ROOT / "leaderboard" / "summary.csv"
    if not summary.is_file():
        pytest.skip("no committed leaderboard")
    header = summary.read_text(encoding="utf-8").splitlines()[0].split(",")
    means = [name.removeprefix("mean_") for name in header if name.startswith("mean_")]
    assert means == ["paper_total", *summary_metrics(), "fit_seconds"]
