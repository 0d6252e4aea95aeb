"""Experts (protocol.md section 2): features, beta draws, policies, trajectories, the recorder."""

from __future__ import annotations

import json

import gymnasium
import numpy as np
import pytest
from scipy import stats

import irl_bench.envs.gym_env  # noqa: F401  (registers the Gymnasium ids)
from irl_bench.envs.families.grid import ACTION_OFFSETS
from irl_bench.experts.recorder import record_demonstrations
from irl_bench.experts.sampling import (
    PAPER_ALPHA,
    PAPER_CENTRES,
    ExpertConfig,
    ExpertError,
    action_probabilities,
    generate_demonstrations,
    optimal_q,
    policy_scores,
    sample_categorical,
    sample_trajectories,
)
from irl_bench.mdp import TabularMDP
from irl_bench.planning import value_iteration

P_MIN = 1e-3  # a correct sampler fails a test at this level once in a thousand seeds


def one_state_mdp(n_actions: int = 4) -> TabularMDP:
    """Every action loops back to the single state."""
    return TabularMDP(
        transition=np.ones((1, n_actions, 1)),
        features=np.zeros((1, 1)),
        theta_true=np.zeros(1),
        initial=np.ones(1),
    )


def started_at(mdp: TabularMDP, state: int) -> TabularMDP:
    """``mdp`` with every trajectory starting in ``state``."""
    initial = np.zeros(mdp.n_states)
    initial[state] = 1.0
    return TabularMDP(
        transition=mdp.transition,
        features=mdp.features,
        theta_true=mdp.theta_true,
        initial=initial,
        gamma=mdp.gamma,
        grid_shape=mdp.grid_shape,
        name=mdp.name,
        layout_seed=mdp.layout_seed,
    )


def chi_square_p(counts: np.ndarray, probs: np.ndarray) -> float:
    return float(stats.chisquare(counts, counts.sum() * probs).pvalue)


# --------------------------------------------------------------------------- config


def test_paper_features_and_mean_beta(grid140: TabularMDP) -> None:
    config = ExpertConfig()
    eta = config.expert_features(grid140)
    assert eta.shape == (256, 5)
    row, col = np.divmod(np.arange(256), 16)
    for k, (cr, cc) in enumerate(PAPER_CENTRES):
        np.testing.assert_allclose(eta[:, k], np.exp(-0.01 * ((row - cr) ** 2 + (col - cc) ** 2)))
    np.testing.assert_array_equal(eta[:, 4], 0.0)
    mu = config.mean_beta(grid140)
    assert mu.shape == (4, 256)
    # expert i is best at its own corner: 1 -> (1, 1), 2 -> (1, 14), 3 -> (14, 1), 4 -> (14, 14)
    best = [divmod(int(s), 16) for s in mu.argmax(axis=1)]
    assert best == [(1, 1), (1, 14), (14, 1), (14, 14)]
    np.testing.assert_allclose(mu.max(axis=1), 2.0)
    # far corner of expert 1: 2 exp(-0.01 * (13^2 + 13^2))
    assert mu[0, 16 * 14 + 14] == pytest.approx(2 * np.exp(-0.01 * 338))


def test_intercept_shifts_mean_beta(grid140: TabularMDP) -> None:
    base = ExpertConfig().mean_beta(grid140)
    shifted = ExpertConfig(mu0=-1.0).mean_beta(grid140)
    np.testing.assert_allclose(shifted, base - 1.0)  # intercept weight 1 for every expert
    assert (shifted < 0).mean() > 0.5


@pytest.mark.parametrize(
    ("kwargs", "message"),
    [
        ({"sigma2": 0.0}, "sigma2 must be positive"),
        ({"sigma2": -1.0}, "sigma2 must be positive"),
        ({"sigma2": (0.1, 0.2)}, "shape"),
        ({"sigma2": float("nan")}, "finite"),
        ({"omega": -0.01}, "omega must be non-negative"),
        ({"omega": float("inf")}, "finite"),
        ({"alpha": ((1, 2, 3),)}, "alpha must have shape"),
        ({"centres": ((1, 2, 3),)}, "centres must have shape"),
        ({"mu0": "x"}, "mu0 must be a number"),
    ],
)
def test_config_rejects_bad_values(kwargs: dict, message: str) -> None:
    with pytest.raises(ExpertError, match=message):
        ExpertConfig(**kwargs)


def test_config_round_trips_through_json() -> None:
    config = ExpertConfig(
        centres=((0, 0), (15, 15)),
        alpha=((1, 0, 0.5), (0, 3, -1)),
        sigma2=(0.01, 5.0),
        omega=0.5,
        mu0=-1.0,
    )
    again = ExpertConfig.from_dict(json.loads(json.dumps(config.to_dict())))
    assert again == config
    assert ExpertConfig().sigma2 == (0.1,) * 4
    assert ExpertConfig().alpha == tuple(tuple(map(float, a)) for a in PAPER_ALPHA)
    with pytest.raises(ExpertError, match="unknown expert configuration keys"):
        ExpertConfig.from_dict({"omgea": 0.1})


# --------------------------------------------------------------------------- sampling


def test_action_weights_stable_for_extreme_beta() -> None:
    score = np.array([[0.3, -1.2, 2.0, 0.5]])
    with np.errstate(over="raise", invalid="raise", divide="raise"):
        for beta, winner in ((1e6, 2), (-1e6, 1)):
            pi = action_probabilities(score, np.array([beta]))
            assert np.all(np.isfinite(pi))
            np.testing.assert_allclose(pi[0], np.eye(4)[winner], atol=1e-300)
    np.testing.assert_allclose(action_probabilities(score, np.array([0.0]))[0], 0.25)


def test_sample_categorical_never_picks_zero_weight(rng: np.random.Generator) -> None:
    weights = np.array([0.0, 0.3, 0.0, 0.7, 0.0])
    draws = sample_categorical(np.broadcast_to(weights, (20000, 5)), rng.random(20000))
    assert set(np.unique(draws)) <= {1, 3}
    # the extreme uniforms are handled too
    edge = sample_categorical(np.broadcast_to(weights, (2, 5)), np.array([0.0, 1 - 1e-16]))
    assert edge.tolist() == [1, 3]
    assert chi_square_p(np.bincount(draws, minlength=5)[[1, 3]], np.array([0.3, 0.7])) > P_MIN


@pytest.mark.parametrize("beta", [1.7, -2.5, 0.0])
def test_fixed_state_fixed_beta_action_frequencies(rng: np.random.Generator, beta: float) -> None:
    mdp = one_state_mdp()
    score = np.array([[0.3, -1.2, 2.0, 0.5]])
    rollout = sample_trajectories(
        mdp, score, True, np.array([[beta]]), np.array([1e-300]), 4000, 5, rng=rng
    )
    np.testing.assert_allclose(rollout.betas, beta, atol=1e-100)
    counts = np.bincount(rollout.actions.ravel(), minlength=4)
    assert chi_square_p(counts, action_probabilities(score[0], np.array(beta))) > P_MIN


def test_fixed_grid_state_boltzmann_frequencies(
    grid140: TabularMDP, rng: np.random.Generator
) -> None:
    state = 16 * 7 + 9
    mdp = started_at(grid140, state)
    score, uses_beta = policy_scores(mdp, "boltzmann")
    assert uses_beta
    rollout = sample_trajectories(
        mdp, score, True, np.full((1, mdp.n_states), 0.8), np.array([1e-300]), 20000, 1, rng=rng
    )
    assert np.all(rollout.states == state)
    counts = np.bincount(rollout.actions.ravel(), minlength=4)
    assert chi_square_p(counts, action_probabilities(score[state], np.array(0.8))) > P_MIN


def test_random_beta_action_frequencies_integrate_over_beta(rng: np.random.Generator) -> None:
    """With noisy beta, pi(a) = E_beta[softmax(beta score)], computed by Gauss-Hermite."""
    mdp = one_state_mdp()
    score = np.array([[0.3, -1.2, 2.0, 0.5]])
    mean, var = 0.4, 1.5
    rollout = sample_trajectories(
        mdp, score, True, np.array([[mean]]), np.array([var]), 5000, 4, rng=rng
    )
    nodes, weights = np.polynomial.hermite_e.hermegauss(60)
    pi = (weights[:, None] * action_probabilities(score[0], mean + np.sqrt(var) * nodes)).sum(0)
    pi /= weights.sum()
    counts = np.bincount(rollout.actions.ravel(), minlength=4)
    assert chi_square_p(counts, pi) > P_MIN
    # and it differs detectably from the policy at the mean beta
    assert chi_square_p(counts, action_probabilities(score[0], np.array(mean))) < P_MIN


def test_betas_have_configured_mean_and_variance(
    grid140: TabularMDP, rng: np.random.Generator
) -> None:
    config = ExpertConfig(sigma2=(0.01, 0.1, 1.0, 5.0), mu0=-1.0)
    score, _ = policy_scores(grid140, "myopic")
    mu = config.mean_beta(grid140)
    rollout = sample_trajectories(grid140, score, True, mu, config.sigma2_array, 500, 20, rng=rng)
    for i in range(4):
        beta = rollout.betas[i].ravel()
        residual = beta - mu[i, rollout.states[i].ravel()]
        k = residual.size
        # mean: z-test; variance: chi-square with k degrees of freedom
        z = residual.mean() / np.sqrt(config.sigma2[i] / k)
        assert abs(z) < 3.3
        q = (residual**2).sum() / config.sigma2[i]
        assert stats.chi2.sf(q, k) > P_MIN / 2 and stats.chi2.cdf(q, k) > P_MIN / 2
        assert stats.kstest(residual / np.sqrt(config.sigma2[i]), "norm").pvalue > P_MIN
    # beta is drawn afresh at every step: consecutive residuals are uncorrelated
    res = rollout.betas - np.take_along_axis(mu[:, None, :], rollout.states, axis=2)
    r = np.corrcoef(res[3, :, :-1].ravel(), res[3, :, 1:].ravel())[0, 1]
    assert abs(r) < 3.3 / np.sqrt(res[3, :, 1:].size)


# --------------------------------------------------------------------------- trajectories


@pytest.mark.parametrize("policy", ["myopic", "boltzmann", "optimal", "random"])
def test_every_step_is_a_possible_transition(grid140: TabularMDP, policy: str) -> None:
    demos = generate_demonstrations(grid140, policy, n=100, rng=np.random.default_rng(5))
    assert demos.states.shape == demos.actions.shape == (4, 100, 20)
    p = grid140.transition[demos.states[..., :-1], demos.actions[..., :-1], demos.states[..., 1:]]
    assert np.all(p > 0)
    demos.check_compatible(grid140)


def test_moves_follow_the_slip_dynamics(grid140: TabularMDP) -> None:
    """From interior cells the intended move happens w.p. 0.9625, each other one 0.0125."""
    demos = generate_demonstrations(grid140, "random", n=1000, rng=np.random.default_rng(6))
    s, a, s_next = demos.states[..., :-1], demos.actions[..., :-1], demos.states[..., 1:]
    row, col = np.divmod(s, 16)
    interior = (row > 0) & (row < 15) & (col > 0) & (col < 15)
    offsets = np.array(ACTION_OFFSETS)
    moved = np.stack(np.divmod(s_next, 16), -1) - np.stack([row, col], -1)  # [..., 2]
    executed = (moved[..., None, :] == offsets).all(-1).argmax(-1)  # direction actually moved
    relative = (executed - a) % 4  # 0 = intended
    counts = np.bincount(relative[interior], minlength=4)
    assert chi_square_p(counts, np.array([0.9625, 0.0125, 0.0125, 0.0125])) > P_MIN


def test_start_states_are_uniform(grid140: TabularMDP) -> None:
    demos = generate_demonstrations(
        grid140, "myopic", n=2500, horizon=1, rng=np.random.default_rng(7)
    )
    counts = np.bincount(demos.states[:, :, 0].ravel(), minlength=256)
    assert chi_square_p(counts, np.full(256, 1 / 256)) > P_MIN


def test_optimal_and_random_policies(grid140: TabularMDP) -> None:
    q = optimal_q(grid140)
    best = generate_demonstrations(grid140, "optimal", n=50, rng=np.random.default_rng(8))
    np.testing.assert_array_equal(best.actions, q.argmax(axis=1)[best.states])
    uniform = generate_demonstrations(grid140, "random", n=500, rng=np.random.default_rng(9))
    assert chi_square_p(np.bincount(uniform.actions.ravel(), minlength=4), np.full(4, 0.25)) > P_MIN


def test_competence_is_state_dependent(grid140: TabularMDP) -> None:
    """Boltzmann experts choose an optimal action more often where their mean beta is high
    (near their corner) than where it is low: a two-proportion z-test."""
    q = optimal_q(grid140)
    mu = ExpertConfig().mean_beta(grid140)
    demos = generate_demonstrations(grid140, "boltzmann", n=300, rng=np.random.default_rng(10))
    hit = q[demos.states, demos.actions] >= q.max(axis=1)[demos.states] - 1e-9  # [m, N, T]
    level = np.take_along_axis(mu[:, None, :], demos.states, axis=2)
    near, far = hit[level > 1.5], hit[level < 0.5]
    pooled = np.concatenate([near, far]).mean()
    z = (near.mean() - far.mean()) / np.sqrt(pooled * (1 - pooled) * (1 / near.size + 1 / far.size))
    assert z > 5


def test_q_star_cache_matches_value_iteration(grid140: TabularMDP) -> None:
    q = optimal_q(grid140)
    assert optimal_q(grid140) is q
    expected, _ = value_iteration(grid140.transition, grid140.reward, grid140.gamma)
    np.testing.assert_allclose(q, expected, atol=1e-8)
    np.testing.assert_allclose(optimal_q(grid140, cache=False), q, atol=0)


def test_negative_and_huge_beta_stay_finite(grid140: TabularMDP) -> None:
    experts = ExpertConfig(
        alpha=((1e4, 0, 0, 0, 1e4), (0, 0, 0, 0, 1e4)), sigma2=(1.0, 1e-12), mu0=-1.0
    )
    with np.errstate(over="raise", invalid="raise", divide="raise"):
        demos = generate_demonstrations(
            grid140, "boltzmann", n=50, experts=experts, rng=np.random.default_rng(11)
        )
    q = optimal_q(grid140)
    # expert 2 has beta = -1e4 everywhere: it seeks the worst action, at the rate exp(beta Q)
    states = demos.states[1].ravel()
    worst = q.argmin(axis=1)[states]
    p_worst = action_probabilities(q[states], np.full(states.size, -1e4))[
        np.arange(states.size), worst
    ]
    chose = (demos.actions[1].ravel() == worst).sum()
    assert p_worst.mean() > 0.5
    assert abs(chose - p_worst.sum()) < 4 * np.sqrt((p_worst * (1 - p_worst)).sum())


def test_same_seed_same_data(grid140: TabularMDP) -> None:
    for policy in ("myopic", "boltzmann"):
        a = generate_demonstrations(grid140, policy, rng=np.random.default_rng(12))
        b = generate_demonstrations(grid140, policy, rng=np.random.default_rng(12))
        c = generate_demonstrations(grid140, policy, rng=np.random.default_rng(13))
        assert a.equals(b)
        assert not np.array_equal(a.states, c.states)


def test_generator_metadata(grid140: TabularMDP) -> None:
    demos = generate_demonstrations(
        grid140,
        "boltzmann",
        n=3,
        horizon=4,
        sigma2=1.0,
        omega=0.5,
        mu0=-1.0,
        rng=np.random.default_rng(0),
        data_seed=0,
    )
    assert demos.env_id == "irl_bench/Grid16-seed140-v0"
    assert demos.layout_seed == 140 and demos.data_seed == 0 and demos.policy == "boltzmann"
    assert ExpertConfig.from_dict(demos.experts) == ExpertConfig(sigma2=1.0, omega=0.5, mu0=-1.0)
    np.testing.assert_array_equal(
        demos.expert_features, ExpertConfig(omega=0.5, mu0=-1.0).expert_features(grid140)
    )


@pytest.mark.parametrize(
    ("kwargs", "error"),
    [
        ({"policy": "greedy"}, "unknown policy kind"),
        ({"n": 0}, "n must be a positive integer"),
        ({"horizon": 0}, "horizon must be a positive integer"),
        ({"sigma2": 0.0}, "sigma2 must be positive"),
        ({"omega": -1.0}, "omega must be non-negative"),
    ],
)
def test_generator_rejects_bad_arguments(grid140: TabularMDP, kwargs: dict, error: str) -> None:
    with pytest.raises(ExpertError, match=error):
        generate_demonstrations(grid140, rng=np.random.default_rng(0), **kwargs)


def test_generator_needs_a_generator(grid140: TabularMDP) -> None:
    with pytest.raises(TypeError, match="Generator"):
        generate_demonstrations(grid140, rng=0)  # type: ignore[arg-type]


# --------------------------------------------------------------------------- Gymnasium


CHECKED_STEPS = (0, 4, 9, 14, 19)


def two_sample_p(a, b) -> float:
    """Smallest Bonferroni-corrected p-value of two-sample chi-square tests, one per
    checked step ``t``, on counts of (expert, grid quadrant of ``s_t``, ``a_t``).

    One step per trajectory keeps the counts independent (trajectories are independent;
    steps within one are not, which would make a test over all steps invalid).
    """
    p_values = []
    for t in CHECKED_STEPS:
        table = []
        for demos in (a, b):
            row, col = np.divmod(demos.states[:, :, t], 16)
            expert = np.arange(demos.n_experts)[:, None]
            cell = (expert * 4 + 2 * (row // 8) + col // 8) * 4 + demos.actions[:, :, t]
            table.append(np.bincount(cell.ravel(), minlength=demos.n_experts * 16))
        table = np.array(table)
        table = table[:, table.sum(axis=0) > 0]
        p_values.append(stats.chi2_contingency(table).pvalue)
    return float(min(p_values) * len(CHECKED_STEPS))


@pytest.fixture(scope="module")
def recorded() -> dict[str, object]:
    env = gymnasium.make("irl_bench/Grid16-seed140-v0")
    out = {
        p: record_demonstrations(env, p, n=300, rng=np.random.default_rng(21), seed=22)
        for p in ("myopic", "boltzmann")
    }
    env.close()
    return out


@pytest.mark.slow
@pytest.mark.parametrize("policy", ["myopic", "boltzmann"])
def test_wrapper_and_generator_agree(grid140: TabularMDP, recorded: dict, policy: str) -> None:
    via_env = recorded[policy]
    direct = generate_demonstrations(grid140, policy, n=300, rng=np.random.default_rng(23))
    assert via_env.states.shape == direct.states.shape
    assert via_env.env_id == direct.env_id and via_env.experts == direct.experts
    assert two_sample_p(via_env, direct) > P_MIN


@pytest.mark.slow  # over a second: the default suite stays under 90 s
def test_two_sample_test_has_power(grid140: TabularMDP, recorded: dict) -> None:
    """The agreement test above would catch a different expert process."""
    other = generate_demonstrations(grid140, "boltzmann", n=300, rng=np.random.default_rng(23))
    assert two_sample_p(recorded["myopic"], other) < 1e-6


@pytest.mark.slow  # over a second: the default suite stays under 90 s
def test_wrapper_records_possible_steps_and_uniform_starts(
    grid140: TabularMDP, recorded: dict
) -> None:
    demos = recorded["myopic"]
    p = grid140.transition[demos.states[..., :-1], demos.actions[..., :-1], demos.states[..., 1:]]
    assert np.all(p > 0)
    starts = np.bincount(demos.states[:, :, 0].ravel() // 16, minlength=16)  # start rows
    assert chi_square_p(starts, np.full(16, 1 / 16)) > P_MIN


def test_wrapper_is_seeded_by_reset_and_rng() -> None:
    env = gymnasium.make("irl_bench/Grid16-seed140-v0")
    a = record_demonstrations(env, "boltzmann", n=5, rng=np.random.default_rng(1), seed=2)
    b = record_demonstrations(env, "boltzmann", n=5, rng=np.random.default_rng(1), seed=2)
    c = record_demonstrations(env, "boltzmann", n=5, rng=np.random.default_rng(1), seed=3)
    assert a.equals(b)
    assert not np.array_equal(a.states, c.states)
    with pytest.raises(ExpertError, match="before the horizon"):
        record_demonstrations(env, "random", n=1, horizon=51, rng=np.random.default_rng(0))
