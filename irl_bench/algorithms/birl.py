"""Bayesian IRL by PolicyWalk (Ramachandran and Amir 2007), on linear reward weights.

The reward of arriving in ``s`` is ``psi(s) . theta``.  The experts' pooled
(state, action) pairs are evidence with the paper's Boltzmann likelihood on the optimal
``Q`` of the current reward,

    P(data | theta) = prod_(s, a) exp(alpha Q*_theta(s, a)) / sum_b exp(alpha Q*_theta(s, b)),

(normalised per state), and a prior on ``theta`` (Gaussian by default, or the paper's
uniform box).  PolicyWalk is a Metropolis-Hastings walk on the grid ``theta0 + delta
Z^d``: each step moves one coordinate, drawn uniformly, by ``+delta`` or ``-delta``.

PolicyWalk's saving is kept exactly: for a fixed deterministic policy ``pi``,
``Q^pi_theta`` is linear in ``theta``, so a proposal that keeps ``pi`` greedy costs one
``[S, A]`` evaluation.  Only when ``pi`` stops being greedy for the proposed ``theta`` is
policy iteration run, warm-started from ``pi``, each iterate evaluated by a low-rank
(Woodbury) correction of the current policy's evaluation
(:mod:`irl_bench.algorithms.policy_walk`); its result is the exact ``Q*`` (no
value-iteration tolerance).

Random draws, all from the fit's ``rng``, in this order: ``theta0`` from the prior
``[d]``; then per step the coordinate (``integers(d)``), the sign (``integers(2)``) and
the acceptance uniform (``random()``), one of each per step whatever happens.

The estimate is the posterior mean of ``theta`` over the post-burn-in steps (rejected
steps repeat the current state, as Metropolis-Hastings counts them).
"""

from __future__ import annotations

import dataclasses
import time
from typing import ClassVar, Literal

import numpy as np

from irl_bench.algorithms.base import IRLAlgorithm, RewardEstimate
from irl_bench.algorithms.bounds import MAX_CHAIN, bounded
from irl_bench.algorithms.ml_irl import action_counts
from irl_bench.algorithms.policy_walk import (
    GREEDY_TOL,
    Candidate,
    PolicyWalker,
    successor_features,
)
from irl_bench.demos.dataset import Demonstrations
from irl_bench.mdp import TabularMDP
from irl_bench.planning import SPARSE_SOLVE_MIN_STATES
from irl_bench.type_aliases import FloatArray, IntArray

Prior = Literal["gaussian", "uniform"]


@dataclasses.dataclass(frozen=True)
class BIRLConfig:
    """Settings of BIRL (PolicyWalk).  The paper fixes none of these numbers for this
    setting; the defaults are documented choices (docs/protocol.md section 10)."""

    alpha: float = bounded(1.0, low=0, above=True)
    """Confidence of the Boltzmann likelihood on ``Q*`` (the experts' ``beta``, assumed known)."""
    prior: Prior = "gaussian"
    """``gaussian``: ``theta ~ N(0, prior_scale^2 I)``; ``uniform``: the box
    ``[-prior_scale, prior_scale]^d`` (the paper's bounded reward space)."""
    prior_scale: float = bounded(1.0, low=0, above=True)
    """Standard deviation (gaussian) or half-width (uniform) of the prior on each weight."""
    delta: float = bounded(0.05, low=0, above=True)
    """Grid step of PolicyWalk: the size of every proposed move."""
    n_samples: int = bounded(2000, low=1, high=MAX_CHAIN, cost="samples")
    """Steps kept after burn-in (their mean is the estimate)."""
    burn_in: int = bounded(500, low=0, high=MAX_CHAIN, cost="samples")
    """Steps discarded at the start of the chain."""

    def __post_init__(self) -> None:
        if self.prior not in ("gaussian", "uniform"):
            raise ValueError(f"prior must be 'gaussian' or 'uniform'; got {self.prior!r}")
        for label in ("alpha", "prior_scale", "delta"):
            value = getattr(self, label)
            if not (np.isfinite(value) and value > 0):
                raise ValueError(f"{label} must be a positive number; got {value}")
        if self.n_samples < 1:
            raise ValueError(f"n_samples must be at least 1; got {self.n_samples}")
        if self.burn_in < 0:
            raise ValueError(f"burn_in must be >= 0; got {self.burn_in}")


def log_likelihood(q: FloatArray, counts: FloatArray, n_s: FloatArray, alpha: float) -> float:
    """``sum C[s, a] (alpha Q[s, a] - log sum_b exp(alpha Q[s, b]))``."""
    z = alpha * q
    top = z.max(axis=1)
    log_norm = top + np.log(np.exp(z - top[:, None]).sum(axis=1))  # [s]
    return float((counts * z).sum() - n_s @ log_norm)


def _log_likelihood_by_action(
    q_t: FloatArray, counts_t: FloatArray, n_s: FloatArray, alpha: float
) -> float:
    """:func:`log_likelihood` of ``Q^T [A, s]`` and ``C^T [A, s]`` (reductions over the
    outer axis: several times faster on a few actions per state)."""
    z = alpha * q_t
    top = z.max(axis=0)
    log_norm = top + np.log(np.exp(z - top).sum(axis=0))  # [s]
    return float(np.vdot(counts_t, z) - n_s @ log_norm)


def _log_prior(theta: FloatArray, cfg: BIRLConfig) -> float:
    if cfg.prior == "gaussian":
        return -0.5 * float(theta @ theta) / cfg.prior_scale**2
    return 0.0 if np.all(np.abs(theta) <= cfg.prior_scale) else -np.inf


def _draw_prior(rng: np.random.Generator, d: int, cfg: BIRLConfig) -> FloatArray:
    if cfg.prior == "gaussian":
        return cfg.prior_scale * rng.standard_normal(d)
    return rng.uniform(-cfg.prior_scale, cfg.prior_scale, size=d)


class BIRL(IRLAlgorithm[BIRLConfig]):
    """Bayesian IRL: PolicyWalk MCMC on theta, Boltzmann likelihood on Q*; the posterior mean."""

    name: ClassVar[str] = "birl"
    display_name: ClassVar[str] = "BIRL"
    description: ClassVar[str] = (
        "Bayesian IRL: PolicyWalk MCMC, posterior mean of theta (Ramachandran and Amir 2007)"
    )
    single_blas_thread: ClassVar[bool] = True

    def fit(
        self, mdp: TabularMDP, demos: Demonstrations, *, rng: np.random.Generator
    ) -> RewardEstimate:
        start = time.perf_counter()
        cfg = self.config
        n_states, n_actions, d = mdp.n_states, mdp.n_actions, mdp.features.shape[1]
        counts = action_counts(demos, n_states, n_actions)  # C[s, a]
        n_s = counts.sum(axis=1)  # n[s]
        seen = np.flatnonzero(n_s)  # only the states in the data enter the likelihood
        theta0 = _draw_prior(rng, d, cfg)
        draws = _draw_steps(rng, d, cfg)
        compiled = self.compiled and n_states < SPARSE_SOLVE_MIN_STATES
        if compiled:
            chain = _compiled_chain(mdp, counts, seen, theta0, draws, cfg)
        else:
            chain = _numpy_chain(
                mdp, counts, seen, theta0, draws, cfg, reuse=self.reuse_likelihoods
            )  # fmt: skip
        mean = chain.total / cfg.n_samples
        sd = np.sqrt(np.maximum(chain.total_sq / cfg.n_samples - mean * mean, 0.0))
        n_steps = cfg.burn_in + cfg.n_samples
        return RewardEstimate(
            reward=mdp.features @ mean,
            theta=mean,
            objective=chain.trace,
            n_updates=n_steps,
            fit_seconds=time.perf_counter() - start,
            params={
                "theta_sd": sd,
                "theta_map": chain.best_theta,
                "log_posterior_map": chain.best_log_post,
                "acceptance_rate": chain.accepted / n_steps,
                "n_policy_switches": chain.n_policy_switches,
                "n_inverses": chain.n_inverses,
                "compiled": compiled,
            },
        )

    compiled: ClassVar[bool] = True
    """Run the chain of a dense model (fewer than
    :data:`~irl_bench.planning.SPARSE_SOLVE_MIN_STATES` states) as one compiled function
    (:mod:`irl_bench.algorithms._policy_walk_jit`); False: the NumPy walker, the reference
    the compiled chain is tested against.  Sparse models always use the NumPy walker."""

    reuse_likelihoods: ClassVar[bool] = True
    """NumPy walker: remember the log likelihood of every proposed ``theta`` (by its exact
    bytes) and reuse it when the same ``theta`` is proposed again.  The likelihood is a
    function of ``theta`` alone, and a rejected proposal leaves the chain as it was, so
    the chain makes the same decisions; only the path to ``Q*`` differs, in its rounding
    (about 1e-12).  A chain on the lattice ``theta0 + delta Z^d`` proposes few distinct
    points: on ObjectWorld's four features, some 270 of 2,500 proposals.  False: a policy
    iteration for every proposal (the compiled chain's arithmetic, which the tests compare
    against)."""


@dataclasses.dataclass(frozen=True)
class _Draws:
    """The chain's random draws, made before it runs, in the order it reads them."""

    coords: IntArray
    """``[n_steps]`` the coordinate each step moves."""
    moves: FloatArray
    """``[n_steps]`` ``+delta`` or ``-delta``."""
    uniforms: FloatArray
    """``[n_steps]`` the acceptance uniforms."""


def _draw_steps(rng: np.random.Generator, d: int, cfg: BIRLConfig) -> _Draws:
    n_steps = cfg.burn_in + cfg.n_samples
    coords = np.empty(n_steps, dtype=np.int64)
    moves = np.empty(n_steps)
    uniforms = np.empty(n_steps)
    for step in range(n_steps):  # one of each per step, as the chain has always drawn them
        coords[step] = rng.integers(d)
        moves[step] = cfg.delta if rng.integers(2) else -cfg.delta
        uniforms[step] = rng.random()
    return _Draws(coords, moves, uniforms)


@dataclasses.dataclass(frozen=True)
class _Chain:
    trace: FloatArray
    """``[n_steps]`` the log posterior after each step."""
    total: FloatArray
    """``[d]`` the sum of ``theta`` over the post-burn-in steps."""
    total_sq: FloatArray
    best_theta: FloatArray
    best_log_post: float
    accepted: int
    n_policy_switches: int
    n_inverses: int


def _numpy_chain(
    mdp: TabularMDP, counts: FloatArray, seen: IntArray, theta0: FloatArray, draws: _Draws,
    cfg: BIRLConfig, *, reuse: bool = True,
) -> _Chain:  # fmt: skip
    """The chain on :class:`~irl_bench.algorithms.policy_walk.PolicyWalker` (any model).

    With ``reuse``, a proposal whose ``theta`` (its exact bytes) was proposed before gets
    the log likelihood computed then instead of a new policy iteration (see
    :attr:`BIRL.reuse_likelihoods`).
    """
    walker = PolicyWalker(mdp)
    n_seen = counts.sum(axis=1)[seen]
    counts_seen = np.ascontiguousarray(counts[seen].T)  # C^T [A, s]
    d = theta0.size
    theta = theta0
    greedy_start = (mdp.expected_features @ theta).argmax(axis=1).astype(np.int64)
    start, q = walker.optimal(theta, walker.start(greedy_start))
    current = walker.accept(start)
    log_post = _log_likelihood_by_action(q.T[:, seen], counts_seen, n_seen, cfg.alpha)
    log_post += _log_prior(theta, cfg)

    n_steps = draws.coords.size
    trace = np.empty(n_steps)  # log posterior after each step
    total = np.zeros(d)
    total_sq = np.zeros(d)
    best_theta, best_log_post = theta.copy(), log_post
    accepted = 0
    known: dict[bytes, float] = {}  # log likelihood by the bytes of theta (reuse_likelihoods)
    for step in range(n_steps):
        proposal = theta.copy()
        proposal[draws.coords[step]] += draws.moves[step]
        prior = _log_prior(proposal, cfg)
        if np.isfinite(prior):
            key = proposal.tobytes()
            likelihood = known.get(key)
            candidate: Candidate | None = None  # evaluated for this proposal
            if likelihood is None:
                candidate, q_new = walker.optimal(proposal, current)
                likelihood = _log_likelihood_by_action(
                    q_new.T[:, seen], counts_seen, n_seen, cfg.alpha
                )  # fmt: skip
                if reuse:
                    known[key] = likelihood
            new_log_post = likelihood + prior
            if np.log(draws.uniforms[step]) < new_log_post - log_post:
                theta, log_post = proposal, new_log_post
                if candidate is None:  # a reused likelihood: the policy is found again
                    candidate, _ = walker.optimal(proposal, current)
                current = walker.accept(candidate)
                accepted += 1
                if log_post > best_log_post:
                    best_theta, best_log_post = theta.copy(), log_post
        trace[step] = log_post
        if step >= cfg.burn_in:
            total += theta
            total_sq += theta * theta
    return _Chain(
        trace, total, total_sq, best_theta, best_log_post, accepted,
        walker.n_updates, walker.n_inverses,
    )  # fmt: skip


def _compiled_chain(
    mdp: TabularMDP, counts: FloatArray, seen: IntArray, theta0: FloatArray, draws: _Draws,
    cfg: BIRLConfig,
) -> _Chain:  # fmt: skip
    """The chain as one compiled function (dense models)."""
    from irl_bench.algorithms._policy_walk_jit import compiled_chain

    sparse = mdp.sparse_transition
    greedy_start = (mdp.expected_features @ theta0).argmax(axis=1).astype(np.int64)
    trace, total, total_sq, best_theta, best_log_post, accepted, counters = compiled_chain(
        mdp.features, sparse.probs, sparse.successors, mdp.expected_features, mdp.gamma,
        greedy_start, seen, counts[seen].T, counts.sum(axis=1)[seen], cfg.alpha,
        cfg.prior == "gaussian", cfg.prior_scale, theta0, draws.coords, draws.moves,
        draws.uniforms, cfg.burn_in,
    )  # fmt: skip
    return _Chain(
        trace, total, total_sq, best_theta, float(best_log_post), int(accepted),
        int(counters[0]), int(counters[1]),
    )  # fmt: skip


__all__ = ["BIRL", "GREEDY_TOL", "BIRLConfig", "log_likelihood", "successor_features"]
