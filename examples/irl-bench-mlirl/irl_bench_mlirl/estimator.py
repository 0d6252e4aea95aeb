"""Maximum-likelihood Boltzmann-rational IRL with one ``beta`` shared by all experts.

Model (the myopic expert of the paper, eq. 1, with a single rationality for
everyone): ``pi(a | s) = softmax_a(beta * Phi[s, a] . theta)``.  The likelihood
depends on ``beta`` and ``theta`` only through ``w = beta * theta``, so we fit
``w`` and report ``beta = ||w||`` and ``theta = w / ||w||``.  The log-likelihood

    L(w) = sum_{s, a} C[s, a] * (Phi[s, a] . w - logsumexp_a' Phi[s, a'] . w)

depends on the data only through the counts ``C[s, a]`` of each (state, action)
pair over all experts and steps.  It is concave in ``w``, so damped Newton steps
from ``w = 0`` reach the maximum in a handful of iterations (``d = 9``: the
Hessian is tiny); a small ridge penalty keeps ``w`` finite when the data are
separable, for example from deterministic experts.
"""

from __future__ import annotations

import dataclasses
import time

import numpy as np
import numpy.typing as npt

from irl_bench.algorithms import IRLAlgorithm, RewardEstimate
from irl_bench.demos import Demonstrations
from irl_bench.mdp import TabularMDP

FloatArray = npt.NDArray[np.float64]
IntArray = npt.NDArray[np.int64]


@dataclasses.dataclass(frozen=True)
class MLIRLConfig:
    """Settings of :class:`SharedBetaMLIRL`."""

    l2: float = 1e-2
    """Ridge penalty ``l2 / 2 * ||w||^2`` subtracted from the log-likelihood; keeps ``w``
    finite on separable data.  0 gives the plain maximum-likelihood estimate."""
    max_iter: int = 100
    """Maximum number of Newton iterations."""
    tol: float = 1e-10
    """Stop when the Newton decrement ``g . step / 2`` (in nats) falls below this."""

    def __post_init__(self) -> None:
        if not self.l2 >= 0.0:
            raise ValueError(f"l2 must be >= 0; got {self.l2}")
        if self.max_iter < 1:
            raise ValueError(f"max_iter must be at least 1; got {self.max_iter}")
        if not self.tol > 0.0:
            raise ValueError(f"tol must be > 0; got {self.tol}")


def action_counts(states: IntArray, actions: IntArray, n_states: int, n_actions: int) -> FloatArray:
    """``[S, A]`` number of times each (state, action) pair occurs in the data."""
    flat = np.asarray(states, dtype=np.int64).ravel() * n_actions + np.asarray(actions).ravel()
    return (
        np.bincount(flat, minlength=n_states * n_actions)
        .reshape(n_states, n_actions)
        .astype(np.float64)
    )


def log_likelihood(
    w: FloatArray, counts: FloatArray, phi: FloatArray, l2: float = 0.0
) -> tuple[float, FloatArray, FloatArray]:
    """Penalised log-likelihood, its gradient ``[d]`` and Hessian ``[d, d]`` at ``w``.

    ``counts`` is ``C[s, a]`` and ``phi`` the expected arrival features ``Phi[s, a, d]``.
    """
    logits = phi @ w  # U[s, a]
    top = logits.max(axis=1, keepdims=True)
    log_z = top[:, 0] + np.log(np.exp(logits - top).sum(axis=1))  # log Z[s]
    log_pi = logits - log_z[:, None]  # log pi[s, a]
    pi = np.exp(log_pi)
    visits = counts.sum(axis=1)  # n[s]
    value = float(np.sum(counts * log_pi) - 0.5 * l2 * (w @ w))
    residual = counts - visits[:, None] * pi  # C[s, a] - n[s] pi[s, a]
    grad = np.einsum("sa,sad->d", residual, phi) - l2 * w
    centred = phi - np.einsum("sa,sad->sd", pi, phi)[:, None, :]  # Phi[s, a] - E_pi Phi[s]
    weight = visits[:, None] * pi  # n[s] pi[s, a]
    hessian = -np.einsum("sa,sad,sae->de", weight, centred, centred) - l2 * np.eye(w.shape[0])
    return value, grad, hessian


def fit_weights(
    counts: FloatArray, phi: FloatArray, config: MLIRLConfig
) -> tuple[FloatArray, list[float]]:
    """Maximise :func:`log_likelihood` by damped Newton from ``w = 0``.

    Returns ``w [d]`` and the objective after each iteration.
    """
    visited = counts.sum(axis=1) > 0  # unvisited states contribute nothing
    counts, phi = counts[visited], phi[visited]
    w = np.zeros(phi.shape[2])
    value, grad, hessian = log_likelihood(w, counts, phi, config.l2)
    trace: list[float] = []
    for _ in range(config.max_iter):
        # Minimum-norm solve: with l2 = 0 the Hessian is singular along features that
        # are constant across actions (the intercept), which the data cannot identify.
        step = np.linalg.lstsq(-hessian, grad, rcond=None)[0]
        decrement = float(grad @ step)
        if decrement / 2.0 < config.tol:
            break
        size = 1.0
        while True:  # Armijo backtracking; terminates since step is an ascent direction
            candidate = w + size * step
            new_value, new_grad, new_hessian = log_likelihood(candidate, counts, phi, config.l2)
            if new_value >= value + 0.25 * size * decrement or size < 1e-10:
                break
            size /= 2.0
        w, value, grad, hessian = candidate, new_value, new_grad, new_hessian
        trace.append(value)
    return w, trace


class SharedBetaMLIRL(IRLAlgorithm):
    """Maximum-likelihood Boltzmann-rational IRL with one beta shared by all experts."""

    name = "ml-boltzmann"
    description = "plugin: max-likelihood myopic Boltzmann IRL, one shared beta (Newton)"
    Config = MLIRLConfig

    def fit(
        self, mdp: TabularMDP, demos: Demonstrations, *, rng: np.random.Generator
    ) -> RewardEstimate:
        # The objective is concave and the start fixed, so the fit draws nothing from rng.
        start = time.perf_counter()
        n_states, n_actions = mdp.transition.shape[:2]
        states, actions = np.asarray(demos.states), np.asarray(demos.actions)
        if states.size and (states.min() < 0 or states.max() >= n_states):
            raise ValueError(f"demonstration states must lie in [0, {n_states}) for {mdp.name}")
        if actions.size and (actions.min() < 0 or actions.max() >= n_actions):
            raise ValueError(f"demonstration actions must lie in [0, {n_actions})")
        counts = action_counts(states, actions, n_states, n_actions)
        phi = mdp.expected_features  # Phi[s, a, d]
        w, trace = fit_weights(counts, phi, self.config)
        beta = float(np.linalg.norm(w))
        theta = w / beta if beta > 0 else np.zeros_like(w)  # theta[d], unit length
        return RewardEstimate(
            reward=mdp.features @ theta,  # r[s]
            theta=theta,
            objective=np.asarray(trace),
            n_updates=len(trace),
            fit_seconds=time.perf_counter() - start,
            params={"beta": beta, "w": w, "log_likelihood": log_likelihood(w, counts, phi)[0]},
        )
