"""birl's compiled chain: its pieces against NumPy and LAPACK, and the whole chain against
the NumPy walker's (the same draws must give the same ``theta``)."""

from __future__ import annotations

import numpy as np
import pytest

from irl_bench import make_mdp
from irl_bench.algorithms import _policy_walk_jit as jit
from irl_bench.algorithms.birl import BIRL, BIRLConfig
from irl_bench.experts.sampling import generate_demonstrations
from irl_bench.mdp import TabularMDP


class NumpyBIRL(BIRL):
    """The reference: the same fit on the NumPy walker, a policy iteration per proposal."""

    compiled = False
    reuse_likelihoods = False


class ReusingBIRL(NumpyBIRL):
    """The NumPy walker as sparse models run it: likelihoods of repeated proposals reused."""

    reuse_likelihoods = True


def _pair(mdp: TabularMDP, kind: str, n_demos: int, cfg: BIRLConfig, seed: int) -> None:
    demos = generate_demonstrations(mdp, kind, n_demos, rng=np.random.default_rng(seed))
    fast = BIRL(cfg).fit(mdp, demos, rng=np.random.default_rng(seed + 1))
    slow = NumpyBIRL(cfg).fit(mdp, demos, rng=np.random.default_rng(seed + 1))
    assert fast.params["compiled"] and not slow.params["compiled"]
    # the same accept decisions: theta is an average of grid points, equal up to rounding
    np.testing.assert_allclose(fast.theta, slow.theta, rtol=0, atol=1e-12)
    np.testing.assert_allclose(fast.params["theta_map"], slow.params["theta_map"], atol=1e-12)
    assert fast.params["acceptance_rate"] == slow.params["acceptance_rate"]
    # the log posterior after every step, to the rounding of Q (|log p| is in the hundreds)
    np.testing.assert_allclose(fast.objective, slow.objective, rtol=1e-12, atol=1e-9)
    # the same policy iteration from the same policies
    assert fast.params["n_policy_switches"] == slow.params["n_policy_switches"]


def test_compiled_chain_is_the_numpy_chain_on_garnet() -> None:
    mdp = make_mdp("Garnet-seed0")
    _pair(mdp, "myopic", 20, BIRLConfig(n_samples=600, burn_in=100), seed=3)
    _pair(mdp, "boltzmann", 20, BIRLConfig(prior="uniform", alpha=0.5, n_samples=600), seed=4)


def test_compiled_chain_is_the_numpy_chain_on_grid16() -> None:
    _pair(make_mdp(140), "myopic", 100, BIRLConfig(n_samples=500, burn_in=100), seed=140)


@pytest.mark.slow
@pytest.mark.parametrize("layout", [140, 141, 145])
@pytest.mark.parametrize("kind", ["myopic", "boltzmann"])
def test_compiled_chain_is_the_numpy_chain_at_the_papers_defaults(layout: int, kind: str) -> None:
    _pair(make_mdp(layout), kind, 100, BIRLConfig(), seed=layout)


def _reuse_pair(mdp: TabularMDP, kind: str, n_demos: int, cfg: BIRLConfig, seed: int) -> None:
    demos = generate_demonstrations(mdp, kind, n_demos, rng=np.random.default_rng(seed))
    reused = ReusingBIRL(cfg).fit(mdp, demos, rng=np.random.default_rng(seed + 1))
    plain = NumpyBIRL(cfg).fit(mdp, demos, rng=np.random.default_rng(seed + 1))
    # the same decisions on the same draws: theta is the same sum of the same grid moves
    assert np.array_equal(reused.theta, plain.theta)
    assert np.array_equal(reused.params["theta_map"], plain.params["theta_map"])
    assert reused.params["acceptance_rate"] == plain.params["acceptance_rate"]
    np.testing.assert_allclose(reused.objective, plain.objective, rtol=1e-12, atol=1e-9)
    # and it did reuse: fewer policy iterations for the same chain
    assert reused.params["n_policy_switches"] < plain.params["n_policy_switches"]


def test_reused_likelihoods_give_the_same_chain_on_a_dense_model() -> None:
    _reuse_pair(make_mdp("Garnet-seed0"), "myopic", 20, BIRLConfig(n_samples=600), seed=3)


@pytest.mark.slow  # over a second: the default suite stays under 90 s
def test_reused_likelihoods_give_the_same_chain_on_objectworld() -> None:
    # the sparse walker (1,024 states): the model the reuse is for
    mdp = make_mdp("ObjectWorld[features=continuous]-seed0-v1")
    _reuse_pair(mdp, "boltzmann", 20, BIRLConfig(n_samples=300, burn_in=50), seed=5)


def test_sparse_models_keep_the_numpy_walker() -> None:
    mdp = make_mdp("ObjectWorld[features=continuous]-seed0-v1")
    demos = generate_demonstrations(mdp, "boltzmann", 5, rng=np.random.default_rng(0))
    estimate = BIRL(BIRLConfig(n_samples=3, burn_in=0)).fit(
        mdp, demos, rng=np.random.default_rng(0)
    )
    assert estimate.params["compiled"] is False


def test_solve_matches_lapack() -> None:
    rng = np.random.default_rng(0)
    a = rng.normal(size=(7, 7)) + 3 * np.eye(7)
    a[[0, 3]] = a[[3, 0]]  # needs pivoting
    a[0, 0] = 0.0
    rhs = rng.normal(size=(7, 3))
    np.testing.assert_allclose(jit._solve(a, rhs), np.linalg.solve(a, rhs), atol=1e-12)
    with pytest.raises(np.linalg.LinAlgError, match="singular"):
        jit._solve(np.zeros((2, 2)), rhs[:2])


def test_two_thousand_foldings_keep_the_exact_inverse_and_values() -> None:
    """Fold a walk of random policy changes (1 to 5 states each) into ``M`` and ``F``
    and compare them with the policy's exact evaluation."""
    mdp = make_mdp(140)
    sparse = mdp.sparse_transition
    # writable copies, as the chain passes them: the specialisation the chain compiled
    probs, succ = np.array(sparse.probs), np.array(sparse.successors, dtype=np.int64)
    psi, arrivals = np.array(mdp.features), np.array(mdp.expected_features)
    n, d = mdp.n_states, psi.shape[1]
    rng = np.random.default_rng(7)
    policy = rng.integers(mdp.n_actions, size=n)
    m, b, f, t = np.empty((n, n)), np.empty((n, d)), np.empty((n, d)), np.empty((n, d))
    jit._fresh(policy, probs, succ, arrivals, mdp.gamma, m, b, f, t, psi)
    for _ in range(2000):
        changed = np.sort(rng.choice(n, size=rng.integers(1, 6), replace=False))
        new = policy.copy()
        new[changed] = (policy[changed] + rng.integers(1, mdp.n_actions, changed.size)) % 4
        shift, core, step = jit._woodbury(
            new, policy, changed, m, b, f, probs, succ, arrivals, mdp.gamma
        )
        jit._fold(changed, shift, core, step, new, m, b, f, t, probs, succ, arrivals,
                  mdp.gamma, psi)  # fmt: skip
        policy = new
    p_pi = mdp.transition[np.arange(n), policy]
    exact = np.linalg.inv(np.eye(n) - mdp.gamma * p_pi)
    np.testing.assert_allclose(m, exact.T, rtol=0, atol=1e-10)  # the walker keeps M^T
    values = exact @ (p_pi @ psi)
    np.testing.assert_allclose(f, values, rtol=0, atol=1e-9)
    np.testing.assert_allclose(t, psi + mdp.gamma * values, rtol=0, atol=1e-9)
