"""The ``-opt`` variants' objectives and gradients as compiled loops.

:func:`irl_bench.algorithms.meirl_opt.det_objective`, ``unif_objective`` and
``em_objective`` are the NumPy statements of these objectives, and the references they are
tested against.  Each NumPy statement makes a dozen temporaries of the data's size per
evaluation, and L-BFGS-B calls it 100 to 500 times a fit; one pass over the data, here,
does the same arithmetic without them:

- :func:`loglik` (MEIRL-Det and MEIRL-Unif): one pass over the ``(expert, state)`` pairs
  with steps (the others add exactly zero to the likelihood and its gradient, so they are
  skipped), the four actions' softmax kept in registers.
- :func:`elbo` (MEIRL-EM): one pass over the ``(expert, state, action)`` cells with data
  and the quadrature nodes; ``d theta`` is gathered per ``(state, action)`` and multiplied
  by ``Phi`` once at the end, instead of once per cell.

The sums run in another order than NumPy's (which sums pairwise, and uses its own
vectorised ``exp``), so values and gradients agree with the NumPy statements to rounding
(a test checks ``1e-12`` relative on random points), not bit for bit, and an L-BFGS-B run
can end at a slightly different point (docs/protocol.md section 12.5).

Numba's cache is :mod:`irl_bench.algorithms._policy_walk_jit`'s (``$NUMBA_CACHE_DIR``, else
``~/.cache/irl_bench/numba``).
"""

from __future__ import annotations

import math
from typing import TYPE_CHECKING, Any

import numba
import numpy as np

from irl_bench.algorithms import _policy_walk_jit  # noqa: F401  (sets Numba's cache folder)
from irl_bench.type_aliases import FloatArray, IntArray

if TYPE_CHECKING:
    from irl_bench.algorithms.meirl_opt import Counts


@numba.njit(cache=True, error_model="numpy")
def _rewards(phi_t, theta):  # type: ignore[no-untyped-def]
    """``R[a, s] = Phi[s, a] . theta`` from ``phi_t`` ``[A, S, d]``."""
    n_actions, n_states, d = phi_t.shape
    r = np.empty((n_actions, n_states))
    for a in range(n_actions):
        for s in range(n_states):
            acc = 0.0
            for k in range(d):
                acc += phi_t[a, s, k] * theta[k]
            r[a, s] = acc
    return r


@numba.njit(cache=True, error_model="numpy")
def _through_phi(weights, phi_t):  # type: ignore[no-untyped-def]
    """``sum_{a, s} weights[a, s] Phi[s, a]`` ``[d]``: a gradient in ``R[a, s]`` taken to
    ``theta`` (the zero entries skipped)."""
    n_actions, n_states, d = phi_t.shape
    out = np.zeros(d)
    for a in range(n_actions):
        for s in range(n_states):
            w = weights[a, s]
            if w != 0.0:
                for k in range(d):
                    out[k] += w * phi_t[a, s, k]
    return out


@numba.njit(cache=True, error_model="numpy")
def _loglik_exponents(phi_t, theta, beta, pair_expert, pair_state):  # type: ignore[no-untyped-def]
    """``R[a, s]``, and per (expert, state) pair with steps ``x[j, a] = beta R(s, a) - top_j``
    (``top_j`` the largest of them)."""
    r = _rewards(phi_t, theta)
    n_actions = r.shape[0]
    n_pairs = pair_state.shape[0]
    x = np.empty((n_pairs, n_actions))
    top = np.empty(n_pairs)
    for j in range(n_pairs):
        s = pair_state[j]
        b = beta[pair_expert[j], s]
        t = b * r[0, s]
        for a in range(1, n_actions):
            t = max(t, b * r[a, s])
        for a in range(n_actions):
            x[j, a] = b * r[a, s] - t
        top[j] = t
    return r, x, top


@numba.njit(cache=True, error_model="numpy")
def _loglik_finish(r, ex, top, beta, pair_expert, pair_state, phi_t, actions_t, visits):  # type: ignore[no-untyped-def]
    """The value and gradients from ``ex = exp(x)``."""
    n_actions, n_states, _ = phi_t.shape
    m = beta.shape[0]
    weighted = np.zeros((n_actions, n_states))  # sum_i beta (c - n p)
    d_beta = np.zeros((m, n_states))
    value = 0.0
    for j in range(pair_state.shape[0]):
        i, s = pair_expert[j], pair_state[j]
        b, n = beta[i, s], visits[i, s]
        total = 0.0
        for a in range(n_actions):
            total += ex[j, a]
        inv_total = 1.0 / total
        r_taken = 0.0
        r_bar = 0.0
        for a in range(n_actions):
            prob = ex[j, a] * inv_total
            c = actions_t[a, i, s]
            r_taken += c * r[a, s]
            r_bar += prob * r[a, s]
            weighted[a, s] += b * (c - n * prob)
        value += b * r_taken - n * (top[j] + math.log(total))
        d_beta[i, s] = r_taken - n * r_bar
    return value, _through_phi(weighted, phi_t), d_beta


def loglik(
    phi_t: FloatArray,
    theta: FloatArray,
    beta: FloatArray,
    actions_t: FloatArray,
    visits: FloatArray,
    pairs: tuple[IntArray, IntArray],
) -> tuple[float, FloatArray, FloatArray]:
    """MEIRL's exact log-likelihood with ``beta[i, s]`` given, without its constant: the
    value, ``d/d theta`` ``[d]`` and ``d/d beta`` ``[m, S]`` (``meirl_opt._loglik``).
    ``pairs`` are the (expert, state) pairs with steps (``np.nonzero(visits)``): the
    others add exactly zero to the likelihood and its gradient."""
    expert, state = pairs
    r, x, top = _loglik_exponents(phi_t, theta, beta, expert, state)
    np.exp(x, out=x)
    value, d_theta, d_beta = _loglik_finish(
        r, x, top, beta, expert, state, phi_t, actions_t, visits
    )
    return float(value), d_theta, d_beta


@numba.njit(cache=True, error_model="numpy")
def _elbo_exponents(  # type: ignore[no-untyped-def]
    phi_t, eta, theta, alpha, sigma2, phi, cell_expert, cell_state, cell_action, z,
):  # fmt: skip
    """``R[a, s]``; per cell ``r_a = R(s, a_t)``, ``mean``, ``sd``, ``offset``; per cell and
    node ``beta_k = mean + sd z_k``, the shift ``beta_k max_a R`` (or ``min`` for ``beta_k
    <= 0``) and ``x[c, k, a] = beta_k R(s, a) - shift``."""
    n_actions, n_states, _ = phi_t.shape
    m, p = alpha.shape
    n_cells, n_nodes = cell_state.shape[0], z.shape[0]
    r = _rewards(phi_t, theta)  # [A, S]
    mu_of = np.empty((m, n_states))  # alpha_i . eta(s)
    for i in range(m):
        for s in range(n_states):
            acc = 0.0
            for j in range(p):
                acc += eta[s, j] * alpha[i, j]
            mu_of[i, s] = acc
    r_taken = np.empty(n_cells)
    mean = np.empty(n_cells)
    sd = np.empty(n_cells)
    offset = np.empty(n_cells)
    shift = np.empty((n_cells, n_nodes))
    x = np.empty((n_cells, n_nodes, n_actions))
    r_s = np.empty(n_actions)
    for c in range(n_cells):
        e, s = cell_expert[c], cell_state[c]
        r_a = r[cell_action[c], s]
        r_hi = r[0, s]
        r_lo = r[0, s]
        for a in range(1, n_actions):
            r_hi = max(r_hi, r[a, s])
            r_lo = min(r_lo, r[a, s])
        s2 = sigma2[e]
        sd_c = math.sqrt(s2 + phi[e, 1])
        offset_c = s2 * r_a + phi[e, 0]
        mean_c = mu_of[e, s] + offset_c
        for a in range(n_actions):
            r_s[a] = r[a, s]
        for k in range(n_nodes):
            b = mean_c + sd_c * z[k]
            sh = b * r_hi if b > 0 else b * r_lo
            shift[c, k] = sh
            for a in range(n_actions):
                x[c, k, a] = b * r_s[a] - sh
        r_taken[c], mean[c], sd[c], offset[c] = r_a, mean_c, sd_c, offset_c
    return r, r_taken, mean, sd, offset, shift, x


@numba.njit(cache=True, error_model="numpy")
def _elbo_totals(ex):  # type: ignore[no-untyped-def]
    """``sum_a ex[c, k, a]``."""
    n_cells, n_nodes, n_actions = ex.shape
    total = np.empty((n_cells, n_nodes))
    for c in range(n_cells):
        for k in range(n_nodes):
            acc = 0.0
            for a in range(n_actions):
                acc += ex[c, k, a]
            total[c, k] = acc
    return total


@numba.njit(cache=True, error_model="numpy")
def _elbo_finish(  # type: ignore[no-untyped-def]
    r, r_taken, mean, sd, offset, shift, ex, total, log_total, phi_t, eta, sigma2, phi,
    cell_expert, cell_state, cell_action, cell_count, z, w, m,
):  # fmt: skip
    """The value and gradient blocks from ``ex = exp(x)``, its sums and their logs."""
    n_actions, n_states, _ = phi_t.shape
    p = eta.shape[1]
    n_nodes = z.shape[0]
    gather = np.zeros((n_actions, n_states))  # d/dR[a, s], multiplied by Phi at the end
    d_alpha = np.zeros((m, p))
    d_sigma2 = np.zeros(m)
    d_phi = np.zeros((m, 2))
    r_s = np.empty(n_actions)
    q = np.empty(n_actions)
    value = 0.0
    for c in range(cell_count.shape[0]):
        e, s, n = cell_expert[c], cell_state[c], cell_count[c]
        r_a, mean_c, sd_c, offset_c = r_taken[c], mean[c], sd[c], offset[c]
        s2 = sigma2[e]
        var = s2 + phi[e, 1]
        for a in range(n_actions):
            r_s[a] = r[a, s]
            q[a] = 0.0
        g = 0.0
        g_m = 0.0
        g_v = 0.0
        for k in range(n_nodes):
            inv_total = 1.0 / total[c, k]
            weighted_r = 0.0
            for a in range(n_actions):
                weighted_r += ex[c, k, a] * r_s[a]
            r_bar = weighted_r * inv_total
            g += w[k] * (shift[c, k] + log_total[c, k])
            g_m += w[k] * r_bar
            g_v += w[k] * r_bar * z[k]
            # E_q[beta p(a)]: the log Z_s part of d/dR(s, a)
            coef = (mean_c + sd_c * z[k]) * w[k] * inv_total
            for a in range(n_actions):
                q[a] += coef * ex[c, k, a]
        for a in range(n_actions):
            gather[a, s] -= n * q[a]
        g_v /= 2.0 * sd_c
        spread = (offset_c * offset_c + var) / (2.0 * s2)
        value += n * (0.5 * math.log(var / s2) + 0.5 - spread + mean_c * r_a - g)
        d_mu = r_a - g_m
        d_offset = d_mu - offset_c / s2
        d_var = 0.5 / var - 0.5 / s2 - g_v
        d_s2 = d_offset * r_a + d_var - 0.5 / s2 + spread / s2
        for j in range(p):
            d_alpha[e, j] += n * d_mu * eta[s, j]
        d_phi[e, 0] += n * d_offset
        d_phi[e, 1] += n * d_var
        d_sigma2[e] += n * d_s2
        # theta through R(s, a_t), explicitly and in the offset
        gather[cell_action[c], s] += n * (mean_c + s2 * d_offset)
    return value, _through_phi(gather, phi_t), d_alpha, d_sigma2, d_phi


def elbo(
    phi_t: FloatArray,
    eta: FloatArray,
    theta: FloatArray,
    alpha: FloatArray,
    sigma2: FloatArray,
    phi: FloatArray,
    cells: tuple[IntArray, IntArray, IntArray, FloatArray],
    nodes: tuple[FloatArray, FloatArray],
) -> tuple[float, FloatArray, FloatArray, FloatArray, FloatArray]:
    """MEIRL-EM's quadrature ELBO without its constant, and its gradient blocks
    (``meirl_opt.em_objective``, whose docstring states the terms); ``cells`` are the
    (expert, state, action) cells with data and their counts."""
    expert, state, action, count = cells
    z, w = nodes
    r, r_taken, mean, sd, offset, shift, x = _elbo_exponents(
        phi_t, eta, theta, alpha, sigma2, phi, expert, state, action, z
    )
    np.exp(x, out=x)
    total = _elbo_totals(x)
    value, d_theta, d_alpha, d_sigma2, d_phi = _elbo_finish(
        r, r_taken, mean, sd, offset, shift, x, total, np.log(total), phi_t, eta, sigma2,
        phi, expert, state, action, count, z, w, alpha.shape[0],
    )  # fmt: skip
    return float(value), d_theta, d_alpha, d_sigma2, d_phi


def det_objective(stats: Counts, params: dict[str, FloatArray]) -> tuple[float, dict[str, Any]]:
    """``meirl_opt.det_objective`` by :func:`loglik` (equal to rounding)."""
    beta = params["alpha"] @ stats.eta.T
    value, d_theta, d_beta = loglik(
        stats.phi_t, params["theta"], beta, stats.actions_t, stats.visits, stats.pairs
    )
    return value + stats.constant, {"theta": d_theta, "alpha": d_beta @ stats.eta}


def unif_objective(stats: Counts, params: dict[str, FloatArray]) -> tuple[float, dict[str, Any]]:
    """``meirl_opt.unif_objective`` by :func:`loglik` (equal to rounding)."""
    beta = np.repeat(params["beta"][:, None], stats.visits.shape[1], axis=1)
    value, d_theta, d_beta = loglik(
        stats.phi_t, params["theta"], beta, stats.actions_t, stats.visits, stats.pairs
    )
    return value + stats.constant, {"theta": d_theta, "beta": d_beta.sum(axis=1)}


def em_objective(
    stats: Counts, params: dict[str, FloatArray], nodes: tuple[FloatArray, FloatArray]
) -> tuple[float, dict[str, Any]]:
    """``meirl_opt.em_objective`` by :func:`elbo` (equal to rounding)."""
    cells = (stats.cell_expert, stats.cell_state, stats.cell_action, stats.cell_count)
    value, d_theta, d_alpha, d_sigma2, d_phi = elbo(
        stats.phi_t, stats.eta, params["theta"], params["alpha"], params["sigma2"],
        params["phi"], cells, nodes,
    )  # fmt: skip
    grads = {"theta": d_theta, "alpha": d_alpha, "sigma2": d_sigma2, "phi": d_phi}
    return value + stats.constant, grads


def warm_up() -> float:
    """Compile both kernels (or load them from Numba's cache) on a tiny problem; the
    seconds it took."""
    import time

    start = time.perf_counter()
    rng = np.random.default_rng(0)
    phi_t = rng.standard_normal((2, 3, 2))
    theta = np.ones(2)
    actions_t = np.ones((2, 1, 3))
    visits = actions_t.sum(axis=0)
    pairs = tuple(np.ascontiguousarray(i, dtype=np.int64) for i in np.nonzero(visits))
    loglik(phi_t, theta, np.ones((1, 3)), actions_t, visits, pairs)  # type: ignore[arg-type]
    index: IntArray = np.zeros(1, dtype=np.int64)
    ones: FloatArray = np.ones(1)
    elbo(
        phi_t, np.ones((3, 1)), theta, np.ones((1, 1)), ones, np.ones((1, 2)),
        (index, index, index, ones), (np.zeros(1), ones),
    )  # fmt: skip
    return time.perf_counter() - start


if __name__ == "__main__":
    print(f"the -opt variants' compiled objectives ready in {warm_up():.1f} s")
