"""birl and ml-irl with sparse solves (from SPARSE_SOLVE_MIN_STATES states, ObjectWorld's
1,024): the same numbers as the dense path on small worlds, and no dense ``[S, S]``
system on a large one."""

from __future__ import annotations

import numpy as np
import pytest

from irl_bench import make_mdp
from irl_bench import mdp as mdp_module
from irl_bench.algorithms import ml_irl, policy_walk
from irl_bench.algorithms.birl import BIRL, BIRLConfig
from irl_bench.algorithms.ml_irl import MLIRL, action_counts, log_likelihood, smoothed_q
from irl_bench.algorithms.policy_walk import InverseColumns, PolicyWalker
from irl_bench.experts.sampling import generate_demonstrations
from irl_bench.mdp import SparseTransition, TabularMDP
from irl_bench.planning import policy_factor, policy_system

#: Sparse and dense LU agree to rounding: values of order 10, so 1e-9 absolute is a
#: thousand times the differences seen (about 1e-14 on Q, 1e-12 on the gradient).
ATOL = 1e-9


@pytest.fixture(scope="module")
def garnet() -> TabularMDP:
    return make_mdp("Garnet-seed0")


def test_policy_system_is_i_minus_gamma_p_w(garnet: TabularMDP) -> None:
    rng = np.random.default_rng(0)
    weights = rng.dirichlet(np.ones(garnet.n_actions), size=garnet.n_states)  # [S, A]
    dense = np.eye(garnet.n_states) - garnet.gamma * np.einsum(
        "sa,sat->st", weights, garnet.transition
    )
    system = policy_system(garnet.sparse_transition, weights, garnet.gamma)
    np.testing.assert_allclose(system.toarray(), dense, atol=1e-15)
    rhs = rng.normal(size=(garnet.n_states, 3))
    solved = policy_factor(garnet.sparse_transition, weights, garnet.gamma).solve(rhs)
    np.testing.assert_allclose(solved, np.linalg.solve(dense, rhs), atol=ATOL)


@pytest.mark.parametrize("operator", ["boltzmann", "logsumexp"])
def test_sparse_smoothed_q_and_gradient_equal_the_dense(garnet: TabularMDP, operator) -> None:
    rng = np.random.default_rng(1)
    theta = rng.normal(size=garnet.features.shape[1])
    demos = generate_demonstrations(garnet, "boltzmann", 10, rng=np.random.default_rng(2))
    counts = action_counts(demos, garnet.n_states, garnet.n_actions)
    dense = smoothed_q(garnet, theta, operator, sparse=False)
    sparse = smoothed_q(garnet, theta, operator, sparse=True)
    assert isinstance(dense.lu, tuple) and not isinstance(sparse.lu, tuple)
    np.testing.assert_allclose(sparse.q, dense.q, atol=ATOL)
    np.testing.assert_allclose(sparse.v, dense.v, atol=ATOL)
    value_d, grad_d = log_likelihood(garnet, counts, dense)
    value_s, grad_s = log_likelihood(garnet, counts, sparse)
    assert value_s == pytest.approx(value_d, abs=ATOL)
    np.testing.assert_allclose(grad_s, grad_d, atol=ATOL)


@pytest.mark.slow
def test_ml_irl_fits_the_same_theta_sparse_or_dense(
    garnet: TabularMDP, monkeypatch: pytest.MonkeyPatch
) -> None:
    demos = generate_demonstrations(garnet, "boltzmann", 10, rng=np.random.default_rng(3))
    dense = MLIRL().fit(garnet, demos, rng=np.random.default_rng(0))
    monkeypatch.setattr(ml_irl, "SPARSE_SOLVE_MIN_STATES", 1)
    sparse = MLIRL().fit(garnet, demos, rng=np.random.default_rng(0))
    assert sparse.theta is not None and dense.theta is not None
    # L-BFGS-B from the same start on gradients equal to 1e-12: the same optimum to
    # well within its gtol (1e-6 on the mean log-likelihood's gradient).
    np.testing.assert_allclose(sparse.theta, dense.theta, atol=1e-6)


def test_sparse_walker_evaluates_a_policy_as_the_dense(garnet: TabularMDP) -> None:
    rng = np.random.default_rng(4)
    policy = rng.integers(garnet.n_actions, size=garnet.n_states)
    dense = PolicyWalker(garnet, sparse=False).fresh(policy)
    sparse = PolicyWalker(garnet, sparse=True).fresh(policy)
    assert sparse.inverse_t is None and isinstance(sparse.columns, InverseColumns)
    np.testing.assert_allclose(sparse.values, dense.values, atol=ATOL)
    states = np.array([5, 0, 5, 99, 17])  # repeats and the last state
    assert dense.inverse_t is not None
    np.testing.assert_allclose(sparse.columns_t(states), dense.inverse_t[states], atol=ATOL)
    first = sparse.columns.n_solved
    sparse.columns_t(np.array([17, 5]))  # solved already: no new solve
    assert sparse.columns.n_solved == first == 4


@pytest.mark.slow
@pytest.mark.parametrize("env", ["Garnet-seed1", "Grid8-seed3"])
def test_birl_chain_is_the_same_with_the_sparse_walker(
    env: str, monkeypatch: pytest.MonkeyPatch
) -> None:
    """Same proposals, same accept decisions: theta equal to rounding, log-posterior
    trace within 1e-9 (the walkers differ only in how they solve)."""
    mdp = make_mdp(env)
    demos = generate_demonstrations(mdp, "boltzmann", 10, rng=np.random.default_rng(5))
    config = BIRLConfig(n_samples=300, burn_in=50)
    monkeypatch.setattr(BIRL, "compiled", False)  # the NumPy walker, dense then sparse
    dense = BIRL(config).fit(mdp, demos, rng=np.random.default_rng(6))
    monkeypatch.setattr(policy_walk, "SPARSE_SOLVE_MIN_STATES", 1)
    sparse = BIRL(config).fit(mdp, demos, rng=np.random.default_rng(6))
    assert (
        not sparse.params["compiled"] and sparse.params["n_inverses"] > dense.params["n_inverses"]
    )
    assert sparse.params["acceptance_rate"] == dense.params["acceptance_rate"]
    np.testing.assert_allclose(sparse.theta, dense.theta, atol=1e-12)
    np.testing.assert_allclose(sparse.objective, dense.objective, atol=1e-9)


@pytest.mark.slow
def test_no_dense_system_on_objectworld(monkeypatch: pytest.MonkeyPatch) -> None:
    """On 1,024 states neither fit forms the dense ``[S, A, S]`` tensor nor inverts or
    factorises an ``[S, S]`` matrix."""
    mdp = make_mdp("ObjectWorld[features=continuous]-seed0-v1")
    demos = generate_demonstrations(mdp, "boltzmann", 10, rng=np.random.default_rng(7))
    assert mdp.expected_features.shape == (1024, 5, 4)  # built before dense paths close

    def refuse(*args: object, **kwargs: object) -> None:
        raise AssertionError("a dense [S, S] solve")

    monkeypatch.setattr(np.linalg, "inv", refuse)
    monkeypatch.setattr(ml_irl.scipy.linalg, "lu_factor", refuse)
    assert isinstance(mdp.__dict__["_transition_given"], SparseTransition)
    monkeypatch.setattr(mdp_module, "densify", refuse)  # reading mdp.transition builds it
    birl = BIRL(BIRLConfig(n_samples=30, burn_in=10)).fit(mdp, demos, rng=np.random.default_rng(8))
    assert birl.params["n_inverses"] >= 1
    ml = MLIRL().fit(mdp, demos, rng=np.random.default_rng(8))
    assert ml.theta is not None and np.all(np.isfinite(ml.theta))


@pytest.mark.slow
@pytest.mark.parametrize("env", ["Garnet-seed2", "Grid16-seed140"])
def test_look_ahead_improvement_gives_the_plain_policy_iteration_chain(
    env: str, monkeypatch: pytest.MonkeyPatch
) -> None:
    """Improvement steps greedy for ``T^m V^pi`` reach the same ``Q*``, so the chain of
    plain policy iteration (``LOOKAHEAD = 0``), in fewer evaluated iterates."""
    mdp = make_mdp(env)
    demos = generate_demonstrations(mdp, "myopic", 20, rng=np.random.default_rng(9))
    config = BIRLConfig(n_samples=300, burn_in=50)
    ahead = BIRL(config).fit(mdp, demos, rng=np.random.default_rng(10))
    monkeypatch.setattr(policy_walk, "LOOKAHEAD", 0)
    plain = BIRL(config).fit(mdp, demos, rng=np.random.default_rng(10))
    assert ahead.params["acceptance_rate"] == plain.params["acceptance_rate"]
    np.testing.assert_allclose(ahead.theta, plain.theta, atol=1e-12)
    np.testing.assert_allclose(ahead.objective, plain.objective, atol=1e-9)
    assert ahead.params["n_policy_switches"] < plain.params["n_policy_switches"]
