"""The ``-opt`` variants of MEIRL-Det, MEIRL-Unif and MEIRL-EM (docs/protocol.md section 12).

Same models as :mod:`irl_bench.algorithms.meirl` (section 3), another way of fitting them:

- the **full-batch** objective (the sum over all ``N`` data points) instead of one data
  point per update, written on the sufficient statistics of the data: the visit counts
  ``n[i, s]`` of expert ``i`` in state ``s`` and the action counts ``c[i, s, a]``.  The
  value is the sum of the per-data-point objectives of section 3 with the exact ``log Z``,
  to rounding (``tests/test_meirl_opt.py``);
- the **exact** ``log Z`` (the log-sum-exp over the four actions), not the ``M``-action
  importance-sampling estimate;
- MEIRL-EM: the **exact ELBO** up to a deterministic Gauss-Hermite quadrature of the one
  term with no closed form, ``E_q[log Z(beta)]``; the other expectations (the Gaussian
  log-densities, ``E_q[beta] R``, the entropy of ``q``) are closed forms.  No Monte Carlo
  draws, so no Monte Carlo error and no variance between trials from ``eps``;
- a quasi-Newton optimiser (scipy's L-BFGS-B) with the constraints of section 3 as bounds
  (``alpha >= 0``, ``beta >= 0``, ``sigma^2 >= 0.01``, ``phi_{i,2} >= 0.01``), from
  ``n_starts`` starting points drawn from the fit's ``rng``; the start of highest final
  objective is kept.  MEIRL-EM adds one start warm from a MEIRL-Det-opt fit.

Random draws of a fit: the ``n_starts`` starting points (:meth:`draw_start`, section 12.4),
then (EM with ``warm_start``) the draws of the MEIRL-Det-opt fit.  The objectives below are
the NumPy statements; fits evaluate them by the compiled passes of :mod:`._meirl_jit`.

Convergence: L-BFGS-B stops when the largest entry of the projected gradient of the
objective **per step** (the log-likelihood divided by ``m N T``) is at most ``gtol``, or
when that objective's relative change over an iteration is at most ``ftol``, or after
``max_iter`` iterations; ``params["converged"]`` says which starts converged.
"""

from __future__ import annotations

import dataclasses
import math
import time
from collections.abc import Callable
from typing import Any, ClassVar, TypeVar

import numpy as np
import scipy.optimize

from irl_bench.algorithms._meirl_math import (
    Layout,
    NonFiniteObjectiveError,
    det_layout,
    em_layout,
    unif_layout,
)
from irl_bench.algorithms.base import IRLAlgorithm, RewardEstimate
from irl_bench.algorithms.bounds import MAX_ITERATIONS, MAX_NODES, MAX_STARTS, bounded
from irl_bench.demos.dataset import Demonstrations
from irl_bench.mdp import TabularMDP
from irl_bench.type_aliases import FloatArray, IntArray

# --------------------------------------------------------------------------- statistics


@dataclasses.dataclass(frozen=True, eq=False)
class Counts:
    """The sufficient statistics of a data set for the three models."""

    phi: FloatArray
    """``[S, A, d]`` expected reward features ``Phi``."""
    eta: FloatArray
    """``[S, p]`` expert features."""
    visits: FloatArray
    """``[m, S]`` ``n[i, s]``: steps of expert ``i`` in state ``s``, over all data points."""
    actions: FloatArray
    """``[m, S, A]`` ``c[i, s, a]``: how often expert ``i`` took ``a`` in ``s``."""
    constant: float
    """``sum_n C_n``: the start-state and transition log-probabilities (section 3.1)."""
    n_steps: int
    """``m N T``: the objectives are divided by it inside the optimiser."""
    phi_t: FloatArray
    """``[A, S, d]`` ``Phi`` action-major (``phi_t @ theta`` is ``R[a, s]``)."""
    actions_t: FloatArray
    """``[A, m, S]`` ``c[i, s, a]`` action-major."""
    cell_expert: IntArray
    """``[C]`` expert of each (expert, state, taken action) cell with a nonzero count."""
    cell_state: IntArray
    """``[C]``."""
    cell_action: IntArray
    """``[C]``."""
    cell_count: FloatArray
    """``[C]`` ``c[i, s, a]`` of the cell."""
    cell_phi: FloatArray
    """``[C, A, d]`` ``Phi[s]`` of each cell (gathered once)."""
    cell_eta: FloatArray
    """``[C, p]`` ``eta(s)`` of each cell."""
    cell_phi_taken: FloatArray
    """``[C, d]`` ``Phi[s, a]`` of the cell's taken action."""
    cell_onehot: FloatArray
    """``[m, C]`` 1.0 where the cell belongs to the expert (sums over cells per expert)."""
    pairs: tuple[IntArray, IntArray]
    """Expert and state of each (expert, state) pair with steps (``np.nonzero(visits)``)."""


def counts(mdp: TabularMDP, demos: Demonstrations) -> Counts:
    """Count visits and actions; :class:`DemonstrationError` as section 3.1 says."""
    from irl_bench.algorithms._meirl_math import data_tensors

    constant = float(data_tensors(mdp, demos).constant.sum())  # also validates the data
    states = np.asarray(demos.states)
    acts = np.asarray(demos.actions)
    m, n_states, n_actions = states.shape[0], mdp.n_states, mdp.n_actions
    expert = np.broadcast_to(np.arange(m)[:, None, None], states.shape)
    flat = (expert * n_states + states) * n_actions + acts
    action_counts = np.bincount(flat.ravel(), minlength=m * n_states * n_actions).astype(np.float64)
    action_counts = action_counts.reshape(m, n_states, n_actions)
    cells = np.flatnonzero(action_counts.ravel())
    cell_expert, rest = np.divmod(cells, n_states * n_actions)
    cell_state, cell_action = np.divmod(rest, n_actions)
    phi = np.asarray(mdp.expected_features, dtype=np.float64)
    eta = np.array(demos.expert_features, dtype=np.float64)  # writable: one compiled signature
    pairs = np.ascontiguousarray(np.argwhere(action_counts.sum(axis=2)).T, dtype=np.int64)
    return Counts(
        phi=phi,
        eta=eta,
        visits=action_counts.sum(axis=2),
        actions=action_counts,
        constant=constant,
        n_steps=int(states.size),
        phi_t=np.ascontiguousarray(phi.transpose(1, 0, 2)),
        actions_t=np.ascontiguousarray(action_counts.transpose(2, 0, 1)),
        cell_expert=cell_expert,
        cell_state=cell_state,
        cell_action=cell_action,
        cell_count=action_counts.ravel()[cells],
        cell_phi=np.ascontiguousarray(phi[cell_state]),
        cell_eta=np.ascontiguousarray(eta[cell_state]),
        cell_phi_taken=np.ascontiguousarray(phi[cell_state, cell_action]),
        cell_onehot=(cell_expert == np.arange(m)[:, None]).astype(np.float64),
        pairs=(pairs[0], pairs[1]),
    )


def _logsumexp(x: FloatArray) -> tuple[FloatArray, FloatArray]:
    """``log sum_a exp(x_a)`` over the last axis and the softmax ``p``."""
    shift = x.max(axis=-1)
    e = np.exp(x - shift[..., None])
    total = e.sum(axis=-1)
    return shift + np.log(total), e / total[..., None]


# --------------------------------------------------------------------------- objectives


def _loglik(
    stats: Counts, theta: FloatArray, beta: FloatArray
) -> tuple[float, FloatArray, FloatArray]:
    """Exact log-likelihood with ``beta[i, s]`` given: value, d/dtheta ``[d]``, d/dbeta ``[m, S]``.

    ``L = sum_{i,s} [beta_{i,s} sum_a c_{i,s,a} R(s, a) - n_{i,s} log Z_s(beta_{i,s})] + C``.
    Arrays are action-major (``[A, m, S]``), so sums over the four actions are three adds.
    """
    r = stats.phi_t @ theta  # R[a, s]
    x = beta * r[:, None, :]  # [A, m, S]
    top = x[0].copy()
    for a in range(1, len(x)):
        np.maximum(top, x[a], out=top)
    x -= top
    np.exp(x, out=x)
    total = x[0] + x[1] if len(x) > 1 else x[0].copy()
    for a in range(2, len(x)):
        total += x[a]
    x /= total  # p[a, i, s]
    r_taken = stats.actions_t[0] * r[0]
    r_bar = x[0] * r[0]
    for a in range(1, len(x)):
        r_taken += stats.actions_t[a] * r[a]
        r_bar += x[a] * r[a]
    value = float((beta * r_taken - stats.visits * (top + np.log(total))).sum()) + stats.constant
    d_beta = r_taken - stats.visits * r_bar
    x *= -stats.visits
    x += stats.actions_t  # c - n p
    x *= beta
    weighted = x.sum(axis=1)  # sum_i beta (c - n p), [A, S]
    d_theta = weighted.ravel() @ stats.phi_t.reshape(weighted.size, -1)
    return value, d_theta, d_beta


def det_objective(stats: Counts, params: dict[str, FloatArray]) -> tuple[float, dict[str, Any]]:
    """MEIRL-Det exact log-likelihood (``beta_{i,s} = alpha_i . eta(s)``) and its gradient."""
    beta = params["alpha"] @ stats.eta.T  # [m, S]
    value, d_theta, d_beta = _loglik(stats, params["theta"], beta)
    return value, {"theta": d_theta, "alpha": d_beta @ stats.eta}


def unif_objective(stats: Counts, params: dict[str, FloatArray]) -> tuple[float, dict[str, Any]]:
    """MEIRL-Unif exact log-likelihood (one ``beta_i`` per expert) and its gradient."""
    beta = np.repeat(params["beta"][:, None], stats.visits.shape[1], axis=1)
    value, d_theta, d_beta = _loglik(stats, params["theta"], beta)
    return value, {"theta": d_theta, "beta": d_beta.sum(axis=1)}


def quadrature(n_nodes: int) -> tuple[FloatArray, FloatArray]:
    """Gauss-Hermite nodes ``z_k`` and weights ``w_k`` (sum 1) of ``E f(Z)``, ``Z ~ N(0, 1)``."""
    z, w = np.polynomial.hermite_e.hermegauss(n_nodes)
    return z, w / w.sum()


def em_objective(
    stats: Counts, params: dict[str, FloatArray], nodes: tuple[FloatArray, FloatArray]
) -> tuple[float, dict[str, Any]]:
    """MEIRL-EM ELBO with closed-form expectations and a quadrature of ``E_q log Z``.

    Per step of expert ``i`` in state ``s`` taking ``a`` (``q = N(m, v)``, ``m = mu + o``,
    ``mu = alpha_i . eta(s)``, ``o = sigma_i^2 R(s, a) + phi_{i,1}``, ``v = sigma_i^2 +
    phi_{i,2}``), the expectation under ``q`` of the term of section 3.4 is

        0.5 log(v / sigma^2) + 0.5 - (o^2 + v) / (2 sigma^2) + m R(s, a) - E_q log Z_s(beta)

    (``E_q[-log q] = 0.5 log(2 pi e v)``); ``E_q log Z_s`` is ``sum_k w_k log Z_s(m + sqrt(v)
    z_k)``.  The ELBO is the count-weighted sum over cells plus ``C``.
    """
    z, w = nodes
    theta, alpha = params["theta"], params["alpha"]
    sigma2, phi = params["sigma2"], params["phi"]
    e, n, onehot = stats.cell_expert, stats.cell_count, stats.cell_onehot
    # R(s, .) of each cell, [C, A], from R of each state (the same products and sums as
    # cell_phi @ theta, S instead of C rows of them)
    r_s = (stats.phi @ theta)[stats.cell_state]
    r_a = stats.cell_phi_taken @ theta  # R(s, a_t), [C]
    mu = (stats.eta * alpha[:, None, :]).sum(axis=2)[e, stats.cell_state]  # alpha_i . eta(s)
    s2 = sigma2[e]
    var = s2 + phi[e, 1]
    sd = np.sqrt(var)
    offset = s2 * r_a + phi[e, 0]
    mean = mu + offset
    beta = mean[:, None] + sd[:, None] * z  # [C, K]
    # exp(beta_k R_a - max_a beta_k R_a): the max is beta_k times R_max or R_min
    r_hi, r_lo = r_s.max(axis=1), r_s.min(axis=1)
    shift = np.where(beta > 0, beta * r_hi[:, None], beta * r_lo[:, None])  # [C, K]
    ex = beta[:, :, None] * r_s[:, None, :]  # [C, K, A]
    ex -= shift[..., None]
    np.exp(ex, out=ex)  # [C, K, A]
    total = ex.sum(axis=-1)
    inv_total = 1.0 / total
    log_z = shift + np.log(total)  # [C, K]
    r_bar = np.einsum("cka,ca->ck", ex, r_s) * inv_total
    g = log_z @ w
    g_m = r_bar @ w
    g_v = (r_bar * z) @ w / (2.0 * sd)
    term = 0.5 * np.log(var / s2) + 0.5 - (offset**2 + var) / (2.0 * s2) + mean * r_a - g
    value = float(n @ term) + stats.constant
    d_mu = r_a - g_m
    d_offset = d_mu - offset / s2
    d_var = 0.5 / var - 0.5 / s2 - g_v
    d_s2 = d_offset * r_a + d_var - 0.5 / s2 + (offset**2 + var) / (2.0 * s2 * s2)
    d_alpha = onehot @ ((n * d_mu)[:, None] * stats.cell_eta)
    d_phi = np.stack([onehot @ (n * d_offset), onehot @ (n * d_var)], axis=1)
    d_sigma2 = onehot @ (n * d_s2)
    # theta: through R(s, a_t) (explicitly and in o) and through log Z_s
    d_theta = (n * (mean + s2 * d_offset)) @ stats.cell_phi_taken
    d_theta -= np.einsum(
        "ca,cad->d",
        np.einsum("ck,cka->ca", beta * (w * inv_total), ex) * n[:, None],
        stats.cell_phi,
    )
    return value, {"theta": d_theta, "alpha": d_alpha, "sigma2": d_sigma2, "phi": d_phi}


# --------------------------------------------------------------------------- optimiser

Objective = Callable[[dict[str, FloatArray]], tuple[float, dict[str, Any]]]


@dataclasses.dataclass(frozen=True)
class StartResult:
    """One L-BFGS-B run."""

    x: FloatArray
    value: float
    """Objective (not divided by the number of steps) at ``x``."""
    n_iter: int
    n_eval: int
    converged: bool
    history: FloatArray
    """Objective after each iteration."""


def maximise(
    objective: Objective,
    layout: Layout,
    x0: FloatArray,
    scale: float,
    *,
    gtol: float,
    ftol: float,
    max_iter: int,
) -> StartResult:
    """L-BFGS-B on ``-objective / scale`` from ``x0`` (clipped into the bounds)."""
    lower = layout.lower_bounds()
    bounds = scipy.optimize.Bounds(lower, np.full_like(lower, np.inf))
    x0 = np.maximum(x0, lower)
    history: list[float] = []

    spans = [(b.name, layout.slices()[b.name], b.shape) for b in layout.blocks]

    def fun(x: FloatArray) -> tuple[float, FloatArray]:  # layout.views and .pack of one row
        value, grads = objective({name: x[span].reshape(shape) for name, span, shape in spans})
        grad = np.concatenate([np.ravel(grads[name]) for name, _, _ in spans])
        if not (math.isfinite(value) and np.isfinite(grad).all()):
            raise NonFiniteObjectiveError(
                "the objective or its gradient is not finite: rescale the features"
            )
        return -value / scale, -grad / scale

    def record(intermediate_result: scipy.optimize.OptimizeResult) -> None:
        history.append(-float(intermediate_result.fun) * scale)

    with np.errstate(over="ignore", invalid="ignore"):
        result = scipy.optimize.minimize(
            fun,
            x0,
            jac=True,
            method="L-BFGS-B",
            bounds=bounds,
            callback=record,
            options={"maxiter": max_iter, "gtol": gtol, "ftol": ftol, "maxcor": 20},
        )
    return StartResult(
        x=np.asarray(result.x, dtype=np.float64),
        value=-float(result.fun) * scale,
        n_iter=int(result.nit),
        n_eval=int(result.nfev),
        converged=bool(result.success),
        history=np.asarray(history),
    )


# --------------------------------------------------------------------------- configs


def _check(config: Any) -> None:
    least = 0 if getattr(config, "warm_start", False) else 1
    if config.n_starts < least:
        raise ValueError(
            f"n_starts must be at least {least}"
            + (" (or 0 with warm_start)" if least else "")
            + f"; got {config.n_starts}"
        )
    if config.max_iter < 1:
        raise ValueError(f"max_iter must be at least 1; got {config.max_iter}")
    if not config.gtol > 0:
        raise ValueError(f"gtol must be positive; got {config.gtol}")
    if not config.ftol >= 0:
        raise ValueError(f"ftol must be non-negative; got {config.ftol}")


@dataclasses.dataclass(frozen=True)
class _OptConfig:
    """Settings the three ``-opt`` variants share (docs/protocol.md section 12)."""

    n_starts: int = bounded(8, low=0, high=MAX_STARTS)
    """Starting points drawn from the fit's rng; the one of highest final objective is kept."""
    max_iter: int = bounded(500, low=1, high=MAX_ITERATIONS, cost="iterations")
    """L-BFGS-B iterations per start at most."""
    gtol: float = bounded(1e-5, low=0, above=True)
    """Stop when the largest projected-gradient entry of the per-step objective is at most this."""
    ftol: float = bounded(1e-9, low=0)
    """Stop when the per-step objective changes by at most this, relatively, in an iteration."""

    def __post_init__(self) -> None:
        _check(self)


@dataclasses.dataclass(frozen=True)
class MEIRLDetOptConfig(_OptConfig):
    """Settings of MEIRL-Det-opt."""

    n_starts: int = bounded(16, low=0, high=MAX_STARTS)
    """Starting points drawn from the fit's rng (the likelihood has many local maxima at
    ``mu0 = -1``: 10 to 30% of starts reach the best one; docs/protocol.md section 12)."""


@dataclasses.dataclass(frozen=True)
class MEIRLUnifOptConfig(_OptConfig):
    """Settings of MEIRL-Unif-opt."""


@dataclasses.dataclass(frozen=True)
class MEIRLEMOptConfig(_OptConfig):
    """Settings of MEIRL-EM-opt."""

    n_starts: int = bounded(0, low=0, high=MAX_STARTS)
    """Random starting points besides the warm start (0: the warm start alone)."""
    max_iter: int = bounded(100, low=1, high=MAX_ITERATIONS, cost="iterations")
    """L-BFGS-B iterations per start at most (the ELBO has no maximiser: section 12)."""
    ftol: float = bounded(1e-9, low=0)
    """Stop when the per-step ELBO changes by at most this, relatively, in an iteration."""
    n_nodes: int = bounded(6, low=1, high=MAX_NODES)
    """Gauss-Hermite nodes of ``E_q log Z`` (docs/protocol.md section 12 gives its error)."""
    warm_start: bool = True
    """Add a start from a MEIRL-Det-opt fit, rescaled (:meth:`MEIRLEMOpt.extra_starts`)."""
    warm_starts: int = bounded(16, low=1, high=MAX_STARTS)
    """``n_starts`` of that MEIRL-Det-opt fit (its other settings are its defaults)."""
    warm_scale: float = bounded(30.0, low=0, above=True)
    """``c``: the warm start is the MEIRL-Det-opt fit with ``theta / c`` and ``c alpha``."""

    def __post_init__(self) -> None:
        super().__post_init__()
        if self.n_nodes < 1:
            raise ValueError(f"n_nodes must be at least 1; got {self.n_nodes}")
        if not self.warm_scale > 0:
            raise ValueError(f"warm_scale must be positive; got {self.warm_scale}")
        if self.warm_starts < 1:
            raise ValueError(f"warm_starts must be at least 1; got {self.warm_starts}")


# --------------------------------------------------------------------------- algorithms

_ConfigT = TypeVar("_ConfigT", bound=_OptConfig)


class _MEIRLOpt(IRLAlgorithm[_ConfigT]):
    """The driver the three variants share."""

    single_blas_thread: ClassVar[bool] = True
    compiled: ClassVar[bool] = True
    """Evaluate the objective by :mod:`._meirl_jit` (False: by its NumPy statement)."""

    @staticmethod
    def jit() -> Any:  # Numba is imported on the first fit: `irl-bench list` stays fast
        from irl_bench.algorithms import _meirl_jit

        return _meirl_jit

    def layout(self, m: int, p: int, d: int) -> Layout:
        raise NotImplementedError

    def draw_start(self, rng: np.random.Generator, m: int, p: int, d: int) -> dict[str, FloatArray]:
        raise NotImplementedError

    def objective(self, stats: Counts) -> Objective:
        """The objective of one point (blocks ``[*shape]``), for :func:`maximise`."""
        raise NotImplementedError

    def extra_starts(
        self, mdp: TabularMDP, demos: Demonstrations, rng: np.random.Generator
    ) -> list[dict[str, FloatArray]]:
        return []

    def fit(
        self, mdp: TabularMDP, demos: Demonstrations, *, rng: np.random.Generator
    ) -> RewardEstimate:
        start = time.perf_counter()
        estimate, best = self._fit(mdp, demos, rng)
        seconds = time.perf_counter() - start
        return dataclasses.replace(estimate, fit_seconds=seconds)

    def _fit(
        self, mdp: TabularMDP, demos: Demonstrations, rng: np.random.Generator
    ) -> tuple[RewardEstimate, StartResult]:
        cfg = self.config
        stats = counts(mdp, demos)
        m, p, d = demos.n_experts, stats.eta.shape[1], stats.phi.shape[2]
        layout = self.layout(m, p, d)
        starts = [self.draw_start(rng, m, p, d) for _ in range(cfg.n_starts)]
        starts += self.extra_starts(mdp, demos, rng)
        x0 = np.concatenate([layout.pack(start) for start in starts])
        objective = self.objective(stats)
        runs = [
            maximise(
                objective,
                layout,
                row,
                float(stats.n_steps),
                gtol=cfg.gtol,
                ftol=cfg.ftol,
                max_iter=cfg.max_iter,
            )
            for row in x0
        ]
        best = max(runs, key=lambda r: r.value)  # the first of the highest, on ties
        blocks = {k: v[0].copy() for k, v in layout.views(best.x[None]).items()}
        theta = blocks.pop("theta")
        params: dict[str, Any] = dict(blocks)
        params.update(
            best_objective=best.value,
            start_objectives=[r.value for r in runs],
            converged=[r.converged for r in runs],
            n_iter=[r.n_iter for r in runs],
        )
        estimate = RewardEstimate(
            reward=mdp.features @ theta,
            theta=theta,
            objective=best.history,
            n_updates=sum(r.n_eval for r in runs),
            params=params,
        )
        return estimate, best


class MEIRLDetOpt(_MEIRLOpt[MEIRLDetOptConfig]):
    """MEIRL-Det fitted by multi-start L-BFGS-B on the exact full-batch log-likelihood."""

    name: ClassVar[str] = "meirl-det-opt"
    display_name: ClassVar[str] = "Det-opt"
    description: ClassVar[str] = (
        "MEIRL-Det, exact log Z, full-batch multi-start L-BFGS-B (beyond the paper)"
    )

    def layout(self, m: int, p: int, d: int) -> Layout:
        return det_layout(m, p, d)

    def draw_start(self, rng: np.random.Generator, m: int, p: int, d: int) -> dict[str, FloatArray]:
        theta = rng.standard_normal(d)
        return {"theta": theta, "alpha": rng.uniform(0.0, 1.0, size=(m, p))}

    def objective(self, stats: Counts) -> Objective:
        fun = self.jit().det_objective if self.compiled else det_objective
        return lambda params: fun(stats, params)


class MEIRLUnifOpt(_MEIRLOpt[MEIRLUnifOptConfig]):
    """MEIRL-Unif fitted by multi-start L-BFGS-B on the exact full-batch log-likelihood."""

    name: ClassVar[str] = "meirl-unif-opt"
    display_name: ClassVar[str] = "Unif-opt"
    description: ClassVar[str] = (
        "MEIRL-Unif, exact log Z, full-batch multi-start L-BFGS-B (beyond the paper)"
    )

    def layout(self, m: int, p: int, d: int) -> Layout:
        return unif_layout(m, d)

    def draw_start(self, rng: np.random.Generator, m: int, p: int, d: int) -> dict[str, FloatArray]:
        theta = rng.standard_normal(d)
        return {"theta": theta, "beta": rng.uniform(0.0, 1.0, size=m)}

    def objective(self, stats: Counts) -> Objective:
        fun = self.jit().unif_objective if self.compiled else unif_objective
        return lambda params: fun(stats, params)


class MEIRLEMOpt(_MEIRLOpt[MEIRLEMOptConfig]):
    """MEIRL-EM fitted by multi-start L-BFGS-B on the ELBO in closed form plus quadrature."""

    name: ClassVar[str] = "meirl-em-opt"
    display_name: ClassVar[str] = "EM-opt"
    description: ClassVar[str] = (
        "MEIRL-EM, exact log Z, quadrature ELBO, multi-start L-BFGS-B (beyond the paper)"
    )

    def layout(self, m: int, p: int, d: int) -> Layout:
        return em_layout(m, p, d)

    def draw_start(self, rng: np.random.Generator, m: int, p: int, d: int) -> dict[str, FloatArray]:
        theta = rng.standard_normal(d)
        alpha = rng.uniform(0.0, 1.0, size=(m, p))
        sigma2 = rng.uniform(0.01, 1.0, size=m)
        phi = np.stack([rng.standard_normal(m), rng.uniform(0.01, 1.0, size=m)], axis=1)
        return {"theta": theta, "alpha": alpha, "sigma2": sigma2, "phi": phi}

    def objective(self, stats: Counts) -> Objective:
        nodes = quadrature(self.config.n_nodes)
        fun = self.jit().em_objective if self.compiled else em_objective
        return lambda params: fun(stats, params, nodes)

    def extra_starts(
        self, mdp: TabularMDP, demos: Demonstrations, rng: np.random.Generator
    ) -> list[dict[str, FloatArray]]:
        """The warm start: a MEIRL-Det-opt fit ``(theta, alpha)`` rescaled by ``c =
        warm_scale`` to ``(theta / c, c alpha)`` (the same ``beta R``), with ``sigma^2 =
        0.01 c^2`` and ``phi_2 = 0.01`` (so ``q``'s spread is that of ``sigma^2 = 0.01`` in
        the original scale) and ``phi_1`` cancelling ``sigma^2 R(s, a_t)`` on average."""
        cfg = self.config
        if not cfg.warm_start:
            return []
        det = MEIRLDetOpt(MEIRLDetOptConfig(n_starts=cfg.warm_starts))
        estimate, _ = det._fit(mdp, demos, rng)
        assert estimate.theta is not None
        c = cfg.warm_scale
        theta = estimate.theta / c
        stats = counts(mdp, demos)
        r_a = stats.cell_phi_taken @ theta
        weights = stats.cell_onehot * stats.cell_count
        mean_r = (weights @ r_a) / np.maximum(weights.sum(axis=1), 1.0)  # [m]
        sigma2 = np.full(demos.n_experts, 0.01 * c * c)
        phi = np.stack([-sigma2 * mean_r, np.full(demos.n_experts, 0.01)], axis=1)
        return [
            {"theta": theta, "alpha": c * estimate.params["alpha"], "sigma2": sigma2, "phi": phi}
        ]


__all__ = [
    "MEIRLDetOpt",
    "MEIRLDetOptConfig",
    "MEIRLEMOpt",
    "MEIRLEMOptConfig",
    "MEIRLUnifOpt",
    "MEIRLUnifOptConfig",
    "counts",
    "det_objective",
    "maximise",
    "em_objective",
    "quadrature",
    "unif_objective",
]
