"""Objectives and analytic gradients of MEIRL-Det, MEIRL-Unif and MEIRL-EM (SPEC section 3).

Pure, vectorised functions; :mod:`irl_bench.algorithms.meirl` only drives them.  Every
function works on ``J`` independent trials at once (leading axis ``j``), each trial
looking at its own data point, so the optimiser can run trials in lock-step.

Notation (SPEC section 3, DiGiovanni 2020 section 2): ``m`` experts, ``T`` steps, ``A``
actions, ``d`` reward features, ``p`` expert features, ``B`` reparameterisation draws.

- ``R_theta(s, a) = Phi[s, a] . theta`` with ``Phi = mdp.expected_features``.
- ``log Z(beta) = log sum_a w_a exp(beta * R_theta(s_t, a))``.  With ``M`` actions drawn
  uniformly, the importance-sampling estimate
  ``log A + log((1/M) sum_j exp(beta R(s_t, a_j)))`` only sees how often each action was
  drawn: ``w_a = A c_a / M`` (``c_a`` = number of draws of ``a``).  The exact value is
  ``w_a = 1``.  Actions never drawn have ``log w_a = -inf`` and drop out.
- Each data point's objective also holds the constants ``sum_i log rho(s_{i,1})`` and
  ``sum_{i, t<T} log P[s_t, a_t, s_{t+1}]``.

Array layout of one update (chosen so that sums over the 4 actions are cheap):
``R[j, a, i, t]``, features ``F[j, a, i, t, k]``, EM draws ``beta[j, i, t, b]``.
"""

from __future__ import annotations

import dataclasses
import math

import numpy as np

from irl_bench.demos import DemonstrationError, Demonstrations
from irl_bench.mdp import TabularMDP
from irl_bench.type_aliases import FloatArray, IntArray

LOG_2PI = math.log(2.0 * math.pi)

# --------------------------------------------------------------------------- data


@dataclasses.dataclass(frozen=True, eq=False)
class DataTensors:
    """Everything the objectives need from a data set, gathered once per fit."""

    features: FloatArray
    """``[N, A, m, T, d]`` ``Phi[s_{i,t}, a]`` for every action ``a``."""
    taken: FloatArray
    """``[N, A, m, T]`` 1.0 where ``a`` is the recorded action ``a_{i,t}``, else 0.0."""
    expert_features: FloatArray
    """``[N, m, T, p]`` ``eta(s_{i,t})``."""
    constant: FloatArray
    """``[N]`` ``sum_i [log rho(s_{i,1}) + sum_{t<T} log P(s_{i,t+1} | s_{i,t}, a_{i,t})]``."""

    @property
    def n_demos(self) -> int:
        return int(self.features.shape[0])


def data_tensors(mdp: TabularMDP, demos: Demonstrations) -> DataTensors:
    """Gather ``Phi``, ``eta`` and the constant log-probabilities for every data point.

    Raises :class:`DemonstrationError` when the data cannot come from ``mdp`` (shapes,
    out-of-range indices, a start state or a transition of probability zero).
    """
    states = np.asarray(demos.states)
    actions = np.asarray(demos.actions)
    eta = np.asarray(demos.expert_features, dtype=np.float64)
    n_states, n_actions = mdp.n_states, mdp.n_actions
    if states.ndim != 3 or states.shape != actions.shape:
        raise DemonstrationError(
            f"states and actions must both have shape [m, N, T]; got {states.shape} and "
            f"{actions.shape}"
        )
    if eta.ndim != 2 or eta.shape[0] != n_states:
        raise DemonstrationError(
            f"expert_features must have shape [S={n_states}, p]; got {eta.shape}"
        )
    if states.min() < 0 or states.max() >= n_states:
        raise DemonstrationError(f"states must lie in [0, {n_states}); the MDP is {mdp.name}")
    if actions.min() < 0 or actions.max() >= n_actions:
        raise DemonstrationError(f"actions must lie in [0, {n_actions}); the MDP is {mdp.name}")
    # log rho(s_1) and log P(s_{t+1} | s_t, a_t), summed per data point
    with np.errstate(divide="ignore"):
        log_start = np.log(mdp.initial[states[:, :, 0]])  # [m, N]
        log_step = np.log(
            mdp.transition[states[:, :, :-1], actions[:, :, :-1], states[:, :, 1:]]
        )  # [m, N, T-1]
    if not np.all(np.isfinite(log_start)) or not np.all(np.isfinite(log_step)):
        raise DemonstrationError(
            f"the demonstrations contain a start state or a transition of probability 0 "
            f"under {mdp.name}; were they generated on another MDP?"
        )
    constant = log_start.sum(axis=0) + log_step.sum(axis=(0, 2))  # [N]
    phi = np.asarray(mdp.expected_features)  # Phi[s, a, k]
    features = np.ascontiguousarray(phi[states].transpose(1, 3, 0, 2, 4))  # [N, A, m, T, d]
    taken = np.ascontiguousarray(
        (actions[..., None] == np.arange(n_actions)).transpose(1, 3, 0, 2).astype(np.float64)
    )  # [N, A, m, T]
    expert = np.ascontiguousarray(eta[states].transpose(1, 0, 2, 3))  # [N, m, T, p]
    return DataTensors(features, taken, expert, constant)


@dataclasses.dataclass(frozen=True, eq=False)
class Batch:
    """One data point per trial, plus each trial's fixed draws."""

    features: FloatArray
    """``[J, A, m, T, d]``."""
    taken: FloatArray
    """``[J, A, m, T]``."""
    expert_features: FloatArray
    """``[J, m, T, p]``."""
    constant: FloatArray
    """``[J]``."""
    log_weights: FloatArray
    """``[J, A]`` ``log w_a`` of the ``log Z`` estimate (``-inf`` drops an action)."""
    eps: FloatArray | None = None
    """``[J, T, B]`` standard-normal draws of MEIRL-EM (shared by experts and data points)."""


def gather(
    data: DataTensors,
    index: IntArray,
    log_weights: FloatArray,
    eps: FloatArray | None = None,
) -> Batch:
    """The batch of data points ``index[j]`` (one per trial)."""
    return Batch(
        features=data.features[index],
        taken=data.taken[index],
        expert_features=data.expert_features[index],
        constant=data.constant[index],
        log_weights=log_weights,
        eps=eps,
    )


def log_weights(is_actions: IntArray | None, n_actions: int, n_trials: int = 1) -> FloatArray:
    """``[J, A]`` log weights ``log w_a`` of the ``log Z`` estimate.

    ``is_actions`` ``[J, M]``: importance-sampled actions, giving ``w_a = A c_a / M``;
    ``None`` gives the exact partition function (``w_a = 1``).
    """
    if is_actions is None:
        return np.zeros((n_trials, n_actions))
    is_actions = np.atleast_2d(is_actions)
    counts = np.stack([np.bincount(row, minlength=n_actions) for row in is_actions])  # [J, A]
    with np.errstate(divide="ignore"):
        return np.log(n_actions * counts / is_actions.shape[1])


def log_partition(
    beta: FloatArray, rewards: FloatArray, log_w: FloatArray
) -> tuple[FloatArray, FloatArray]:
    """``log sum_a w_a exp(beta R_a)`` and the weights ``p_a`` of its gradient.

    ``beta`` ``[...]``, ``rewards`` ``[..., A]``, ``log_w`` broadcastable to ``[..., A]``.
    Returns ``log Z`` ``[...]`` and ``p`` ``[..., A]`` (``d log Z / d beta = sum_a p_a R_a``).
    Stable: the largest exponent among actions with ``w_a > 0`` is subtracted.
    """
    x = beta[..., None] * rewards + log_w
    shift = x.max(axis=-1)
    e = np.exp(x - shift[..., None])
    total = e.sum(axis=-1)
    return shift + np.log(total), e / total[..., None]


# --------------------------------------------------------------------------- parameters


@dataclasses.dataclass(frozen=True)
class Block:
    """One parameter block of the flat vector ``x[j, :]``."""

    name: str
    shape: tuple[int, ...]
    lower: float | tuple[float, ...] = -math.inf
    """Lower bound of the projection (a tuple gives one bound per last-axis entry)."""

    @property
    def size(self) -> int:
        return int(np.prod(self.shape))


@dataclasses.dataclass(frozen=True, eq=False)
class Layout:
    """How parameter blocks sit in a flat ``[J, P]`` array (one row per trial)."""

    blocks: tuple[Block, ...]

    @property
    def size(self) -> int:
        return sum(b.size for b in self.blocks)

    def slices(self) -> dict[str, slice]:
        out, start = {}, 0
        for b in self.blocks:
            out[b.name] = slice(start, start + b.size)
            start += b.size
        return out

    def views(self, x: FloatArray) -> dict[str, FloatArray]:
        """Views ``[J, *shape]`` of each block of ``x`` ``[J, P]`` (no copies)."""
        return {
            b.name: x[:, s].reshape(x.shape[0], *b.shape)
            for b, s in zip(self.blocks, self.slices().values(), strict=True)
        }

    def pack(self, params: dict[str, FloatArray]) -> FloatArray:
        """``[J, P]`` from blocks ``[J, *shape]`` (or ``[*shape]`` for one trial)."""
        rows = []
        for b in self.blocks:
            value = np.asarray(params[b.name], dtype=np.float64)
            if value.shape == b.shape:
                value = value[None]
            rows.append(value.reshape(value.shape[0], b.size))
        return np.concatenate(rows, axis=1)

    def lower_bounds(self) -> FloatArray:
        """``[P]`` projection bounds: ``project(x) = maximum(x, lower)``."""
        parts = []
        for b in self.blocks:
            bound = np.broadcast_to(np.asarray(b.lower, dtype=np.float64), b.shape)
            parts.append(bound.reshape(-1))
        return np.concatenate(parts)

    def block_index(self) -> IntArray:
        """``[P]`` index of the block of each entry (for per-block gradient norms)."""
        return np.concatenate([np.full(b.size, k) for k, b in enumerate(self.blocks)])


def det_layout(m: int, p: int, d: int) -> Layout:
    return Layout((Block("theta", (d,)), Block("alpha", (m, p), 0.0)))


def unif_layout(m: int, d: int) -> Layout:
    return Layout((Block("theta", (d,)), Block("beta", (m,), 0.0)))


def em_layout(m: int, p: int, d: int) -> Layout:
    return Layout(
        (
            Block("theta", (d,)),
            Block("alpha", (m, p), 0.0),
            Block("sigma2", (m,), 0.01),
            Block("phi", (m, 2), (-math.inf, 0.01)),
        )
    )


# --------------------------------------------------------------------------- objectives


def _rewards(batch: Batch, theta: FloatArray) -> tuple[FloatArray, FloatArray]:
    """``R[j, a, i, t]`` and the reward of the taken action ``Ra[j, i, t]``."""
    f = batch.features
    n_trials, n_actions, m, horizon, d = f.shape
    r = np.matmul(f.reshape(n_trials, -1, d), theta[:, :, None]).reshape(
        n_trials, n_actions, m, horizon
    )
    return r, (batch.taken * r).sum(axis=1)


def _theta_gradient(batch: Batch, coef: FloatArray) -> FloatArray:
    """``[J, d]`` ``sum_{a,i,t} coef[j, a, i, t] F[j, a, i, t, :]``."""
    f = batch.features
    n_trials, d = f.shape[0], f.shape[-1]
    return np.matmul(coef.reshape(n_trials, 1, -1), f.reshape(n_trials, -1, d))[:, 0, :]


def _expert_sum(coef: FloatArray, eta: FloatArray) -> FloatArray:
    """``[J, m, p]`` ``sum_t coef[j, i, t] eta[j, i, t, :]``."""
    return np.matmul(coef[:, :, None, :], eta)[:, :, 0, :]


def _loglik_terms(
    batch: Batch, beta: FloatArray, theta: FloatArray
) -> tuple[FloatArray, FloatArray, FloatArray, FloatArray]:
    """Shared by Det and Unif, with ``beta[j, i, t]`` given.

    Returns the objective ``[J]``, the theta gradient ``[J, d]``, ``Ra - Rbar`` ``[J, m, T]``
    (so ``d f / d beta_{i,t} = Ra - Rbar``) and ``log Z`` ``[J, m, T]``.
    """
    r, r_taken = _rewards(batch, theta)
    x = beta[:, None] * r + batch.log_weights[:, :, None, None]  # [J, A, m, T]
    shift = x.max(axis=1)
    e = np.exp(x - shift[:, None])
    total = e.sum(axis=1)
    log_z = shift + np.log(total)
    prob = e / total[:, None]  # p[j, a, i, t]
    r_bar = (prob * r).sum(axis=1)
    objective = (beta * r_taken - log_z).sum(axis=(1, 2)) + batch.constant
    # d/dtheta sum_{i,t} beta (Phi[s, a_t] - sum_a p_a Phi[s, a])
    grad_theta = _theta_gradient(batch, beta[:, None] * (batch.taken - prob))
    return objective, grad_theta, r_taken - r_bar, log_z


def det_objective(layout: Layout, x: FloatArray, batch: Batch, grad_out: FloatArray) -> FloatArray:
    """MEIRL-Det log-likelihood ``[J]`` at ``x`` ``[J, P]``; its gradient into ``grad_out``.

    ``beta_{i,t} = alpha_i . eta(s_{i,t})``;
    ``f = sum_{i,t} [beta R_theta(s_t, a_t) - log Z_t(beta)] + constants``.
    """
    v = layout.views(x)
    g = layout.views(grad_out)
    beta = np.matmul(batch.expert_features, v["alpha"][..., None])[..., 0]  # [J, m, T]
    objective, g["theta"][...], d_beta, _ = _loglik_terms(batch, beta, v["theta"])
    g["alpha"][...] = _expert_sum(d_beta, batch.expert_features)
    return objective


def unif_objective(layout: Layout, x: FloatArray, batch: Batch, grad_out: FloatArray) -> FloatArray:
    """MEIRL-Unif log-likelihood ``[J]`` (one ``beta_i`` per expert); gradient into ``grad_out``."""
    v = layout.views(x)
    g = layout.views(grad_out)
    horizon = batch.taken.shape[-1]
    beta = np.repeat(v["beta"][:, :, None], horizon, axis=2)  # [J, m, T]
    objective, g["theta"][...], d_beta, _ = _loglik_terms(batch, beta, v["theta"])
    g["beta"][...] = d_beta.sum(axis=2)
    return objective


def em_objective(layout: Layout, x: FloatArray, batch: Batch, grad_out: FloatArray) -> FloatArray:
    """MEIRL-EM evidence lower bound ``[J]``; its exact gradient into ``grad_out``.

    ``q(beta_{i,t}) = N(mu + s2 Ra + phi_1, s2 + phi_2)`` with ``mu = alpha_i . eta(s_t)``,
    ``s2 = sigma_i^2``, ``Ra = R_theta(s_t, a_t)``; ``beta_b = mean + sqrt(v) eps_b[t]``;
    ``ELBO = sum_{i,t} (1/B) sum_b [log N(beta_b; mu, s2) + beta_b Ra - log Z(beta_b)
    - log q(beta_b)] + constants``.  The gradient is the total derivative through the
    reparameterisation, including theta's path through the mean of ``q``.
    """
    v = layout.views(x)
    g = layout.views(grad_out)
    horizon = batch.taken.shape[-1]
    theta, alpha, sigma2, phi = v["theta"], v["alpha"], v["sigma2"], v["phi"]
    eps = batch.eps  # [J, T, B]
    n_draws = eps.shape[-1]
    r, r_taken = _rewards(batch, theta)  # [J, A, m, T], [J, m, T]
    mu = np.matmul(batch.expert_features, alpha[..., None])[..., 0]  # [J, m, T]
    s2 = sigma2[:, :, None]  # [J, m, 1]
    var = s2 + phi[:, :, 1:2]
    sd = np.sqrt(var)
    # g_b = beta_b - mu = s2 Ra + phi_1 + sd eps_b
    offset = s2 * r_taken + phi[:, :, 0:1]  # [J, m, T]
    dev = offset[..., None] + sd[..., None] * eps[:, None]  # [J, m, T, B]
    beta = mu[..., None] + dev
    x_exp = beta[:, None] * r[..., None] + batch.log_weights[:, :, None, None, None]
    shift = x_exp.max(axis=1)  # [J, m, T, B]
    np.subtract(x_exp, shift[:, None], out=x_exp)
    e = np.exp(x_exp, out=x_exp)  # [J, A, m, T, B]
    total = e.sum(axis=1)
    log_z = shift + np.log(total)
    inv_total = 1.0 / total
    np.multiply(e, inv_total[:, None], out=e)  # now p[j, a, i, t, b]
    prob = e
    r_bar = np.einsum("jaitb,jait->jitb", prob, r)  # [J, m, T, B]
    inv_s2 = 1.0 / s2
    # per-draw ELBO term; the constant +eps^2/2 of -log q is kept for the reported value
    term = (
        -0.5 * (LOG_2PI + np.log(s2))[..., None]
        - 0.5 * inv_s2[..., None] * dev**2
        + beta * r_taken[..., None]
        - log_z
        + 0.5 * (LOG_2PI + np.log(var))[..., None]
        + 0.5 * eps[:, None] ** 2
    )
    objective = term.sum(axis=(1, 2, 3)) / n_draws + batch.constant
    # D_b = d term / d beta_b (others fixed) = -(beta_b - mu)/s2 + Ra - Rbar_b
    d_beta = r_taken[..., None] - r_bar - inv_s2[..., None] * dev  # [J, m, T, B]
    mean_d = d_beta.mean(axis=-1)  # [J, m, T]
    half_eps_sd = eps[:, None] / (2.0 * sd[..., None])  # d sd eps / d var, [J, m, T, B]
    g["alpha"][...] = _expert_sum(r_taken - r_bar.mean(axis=-1), batch.expert_features)
    g["phi"][..., 0] = mean_d.sum(axis=2)
    g["phi"][..., 1] = (d_beta * half_eps_sd).mean(axis=-1).sum(axis=2) + (
        0.5 * horizon / var[..., 0]
    )
    g["sigma2"][...] = (
        (d_beta * (r_taken[..., None] + half_eps_sd)).mean(axis=-1).sum(axis=2)
        + horizon * (-0.5 * inv_s2[..., 0] + 0.5 / var[..., 0])
        + 0.5 * (inv_s2**2 * (dev**2).mean(axis=-1)).sum(axis=2)
    )
    # theta: sum_b [beta_b (F_at - sum_a p_ab F_a) + D_b s2 F_at] / B
    mean_beta = beta.mean(axis=-1)  # [J, m, T]
    weight_taken = mean_beta + s2 * mean_d
    expected = np.einsum("jaitb,jitb->jait", prob, beta) / n_draws  # [J, A, m, T]
    g["theta"][...] = _theta_gradient(batch, batch.taken * weight_taken[:, None] - expected)
    return objective


# --------------------------------------------------------------------------- optimiser


@dataclasses.dataclass
class OptimiserTrace:
    """What :func:`accelerated_ascent` returns for ``J`` trials."""

    best: FloatArray
    """``[J, P]`` the extrapolated point ``y`` of the highest single-data-point objective."""
    best_objective: FloatArray
    """``[J]``."""
    objective: FloatArray
    """``[J, K*N]`` objective of each update's data point at ``y``, in update order."""


def accelerated_ascent(
    objective_fn,
    layout: Layout,
    x0: FloatArray,
    data: DataTensors,
    order: IntArray,
    log_w: FloatArray,
    eps: FloatArray | None,
    *,
    step_size: float,
    step_decay: float,
    restart: bool,
    project_step: bool,
    on_update=None,
) -> OptimiserTrace:
    """Projected stochastic gradient ascent with Nesterov extrapolation (SPEC section 3).

    ``x0`` ``[J, P]`` initial points (used as given: ``y = x_old = x0``); ``order`` ``[J, U]``
    the data point of each update.  At update ``k`` with extrapolated point ``y``:

    1. ``f, g`` = objective and gradient on the data point at ``y``; remember ``y`` if ``f``
       beats the best so far (strictly);
    2. each block of ``g`` is divided by its own L2/Frobenius norm (a zero block stays 0);
    3. ``x_new = y + delta g``, projected when ``project_step`` (MEIRL-Unif projects only
       the extrapolated point, SPEC section 3);
    4. ``t_new = (1 + sqrt(1 + 4 t^2)) / 2``,
       ``y = project(x_new + (t - 1) / t_new (x_new - x_old))``; ``delta *= step_decay``;
    5. adaptive restart (if ``restart``): when ``f`` is below the previous update's ``f``,
       ``y = x_new`` and ``t = 1``; else ``t = t_new``.  ``x_old = x_new``.

    ``on_update(k, y_evaluated, x_new, y_next)`` is called after every update (for tests).
    """
    n_trials, n_updates = order.shape
    lower = layout.lower_bounds()[None, :]
    block = layout.block_index()
    starts = np.array([layout.slices()[b.name].start for b in layout.blocks])
    y = x0.copy()
    x_old = x0.copy()
    grad = np.empty_like(y)
    t = np.ones(n_trials)
    delta = float(step_size)
    prev = np.full(n_trials, -np.inf)
    best = x0.copy()
    best_f = np.full(n_trials, -np.inf)
    trace = np.empty((n_trials, n_updates))
    for k in range(n_updates):
        batch = gather(data, order[:, k], log_w, eps)
        f = objective_fn(layout, y, batch, grad)
        trace[:, k] = f
        better = f > best_f
        best_f = np.where(better, f, best_f)
        best[better] = y[better]
        norms = np.sqrt(np.add.reduceat(grad * grad, starts, axis=1))  # [J, blocks]
        norms[norms == 0.0] = 1.0
        x_new = y + delta * (grad / norms[:, block])
        if project_step:
            np.maximum(x_new, lower, out=x_new)
        t_new = 0.5 * (1.0 + np.sqrt(1.0 + 4.0 * t * t))
        y_evaluated = y
        y = np.maximum(x_new + ((t - 1.0) / t_new)[:, None] * (x_new - x_old), lower)
        delta *= step_decay
        if restart:
            reset = f < prev
            y[reset] = x_new[reset]
            t = np.where(reset, 1.0, t_new)
        else:
            t = t_new
        prev = f
        x_old = x_new
        if on_update is not None:
            on_update(k, y_evaluated, x_new, y)
    return OptimiserTrace(best=best, best_objective=best_f, objective=trace)


def draw_permutations(rng: np.random.Generator, n_demos: int, epochs: int) -> IntArray:
    """``[K*N]`` data point of each update: ``epochs`` fresh permutations, in order."""
    return np.concatenate([rng.permutation(n_demos) for _ in range(epochs)])
