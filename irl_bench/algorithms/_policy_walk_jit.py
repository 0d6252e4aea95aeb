"""The whole PolicyWalk chain of ``birl`` as one compiled function (dense models).

The arithmetic is :mod:`irl_bench.algorithms.policy_walk`'s, with one simplification that
compiled loops allow: the chain's policy is always the anchor.  Every accepted change of
policy is folded into ``M = (I - gamma P_pi)^{-1}`` at once (a rank-``|K|`` update,
``O(S^2 |K|)``), and ``M`` is recomputed from scratch every :data:`REFRESH_FOLDS`
foldings to bound rounding drift (a test folds 2,000 changes and compares ``M`` with a
fresh inverse).  Only the ``[S, d]`` values ``F`` and targets ``psi + gamma F`` are kept
beside ``M``; the expected next values ``P F`` the Woodbury step reads are computed for
the changed states only.  A proposal's policy iteration evaluates each iterate by Woodbury
relative to the chain's policy, or, for a change of more than ``min(MAX_CHANGE, S / 4)``
states, from a fresh inverse (later iterates of that proposal are then relative to it).

The chain's decisions depend only on the ``Q*`` of each proposal, which is unique, so this
gives the same chain as the NumPy walker: the two differ in rounding (about 1e-12 in
``Q``), far below any accept threshold or :data:`GREEDY_TOL`.  A test compares their
``theta`` on several layouts and data kinds.

``M`` is kept transposed, as the NumPy walker keeps it, so that every column of ``M`` a
Woodbury step reads is a contiguous row.  The fresh inverse of :func:`_fresh` is LAPACK's
(``np.linalg.inv``, on the one BLAS thread the fit allows): the hand-written Gauss-Jordan
elimination it replaced took 13 ms against 6 ms on a 256-state system of five successors
a state (load 1.3), and a fit on myopic data makes 20 to 30 of them.  Nothing else calls
BLAS or LAPACK or assigns to array slices (a BLAS product for the folding was tried: its
thread pool's overhead made the chain slower, 0.29 against 0.27 s CPU): in Numba 0.68
``np.linalg.solve`` and 2-D slice assignment each cost several seconds of compilation, so
small systems are solved by :func:`_solve`.  Compiling everything took 11 to 20 s of CPU
once per machine; later processes load it from the cache.

The random draws are made beforehand by the caller, in the order the NumPy chain makes
them, so both read the same stream.

Numba's on-disk cache of the compiled function goes to ``$NUMBA_CACHE_DIR`` if set, else
to ``~/.cache/irl_bench/numba`` (never into the package, which may be a checkout).
"""

from __future__ import annotations

import os
from pathlib import Path

import numba
import numpy as np

from irl_bench.algorithms import policy_walk
from irl_bench.type_aliases import FloatArray, IntArray

if not os.environ.get("NUMBA_CACHE_DIR"):  # numba's own default is beside the source
    numba.config.CACHE_DIR = str(Path.home() / ".cache" / "irl_bench" / "numba")  # type: ignore[attr-defined]

#: Recompute ``M`` from scratch after this many foldings (the NumPy walker's
#: :data:`~irl_bench.algorithms.policy_walk.REFRESH` is 100: it folds wider changes, less
#: often).  A fresh inverse of Grid16's 256 states costs about as much as 200 foldings.
REFRESH_FOLDS = 1000


@numba.njit(cache=True)
def _copy(source, out):  # type: ignore[no-untyped-def]
    """``out[:] = source`` for 1-D arrays (slice assignment costs seconds of compilation)."""
    for i in range(source.size):
        out[i] = source[i]


@numba.njit(cache=True)
def _pivot(a, b, col):  # type: ignore[no-untyped-def]
    """Partial pivoting: swap the row of ``a`` with the largest ``|a[row, col]|``
    (``row >= col``) into row ``col``, in ``a`` and ``b`` alike."""
    pivot = col
    for row in range(col + 1, a.shape[0]):
        if abs(a[row, col]) > abs(a[pivot, col]):
            pivot = row
    if a[pivot, col] == 0.0:
        raise np.linalg.LinAlgError("singular system")
    if pivot != col:
        for c in range(a.shape[1]):
            a[col, c], a[pivot, c] = a[pivot, c], a[col, c]
        for c in range(b.shape[1]):
            b[col, c], b[pivot, c] = b[pivot, c], b[col, c]


@numba.njit(cache=True)
def _solve(a, rhs):  # type: ignore[no-untyped-def]
    """``a^{-1} rhs`` for a small ``[k, k]`` ``a`` by Gaussian elimination with partial
    pivoting (``np.linalg.solve`` costs about ten seconds of compilation)."""
    k = a.shape[0]
    lu = a.copy()
    out = rhs.copy()
    width = out.shape[1]
    for col in range(k):
        _pivot(lu, out, col)
        for row in range(col + 1, k):
            factor = lu[row, col] / lu[col, col]
            if factor != 0.0:
                for c in range(col + 1, k):
                    lu[row, c] -= factor * lu[col, c]
                for c in range(width):
                    out[row, c] -= factor * out[col, c]
    for col in range(k - 1, -1, -1):
        for c in range(width):
            total = out[col, c]
            for j in range(col + 1, k):
                total -= lu[col, j] * out[j, c]
            out[col, c] = total / lu[col, col]
    return out


@numba.njit(cache=True)
def _fresh(policy, probs, succ, arrivals, gamma, mt, b, f, t, psi):  # type: ignore[no-untyped-def]
    """Evaluate ``policy`` from scratch into ``mt = M^T, b, f, t`` (in place)."""
    n_states, _, n_succ = probs.shape
    d = b.shape[1]
    system_t = np.eye(n_states)  # (I - gamma P_pi)^T, whose inverse is M^T
    for s in range(n_states):
        a = policy[s]
        for j in range(n_succ):
            system_t[succ[s, j], s] -= gamma * probs[s, a, j]
        for c in range(d):
            b[s, c] = arrivals[s, a, c]
    inverse = np.linalg.inv(system_t)
    for r in range(n_states):
        for c in range(n_states):
            mt[r, c] = inverse[r, c]
    for s in range(n_states):
        for c in range(d):
            f[s, c] = 0.0
    for r in range(n_states):  # F = M B: f[s] += M[s, r] b[r] = mt[r, s] b[r]
        for s in range(n_states):
            w = mt[r, s]
            if w != 0.0:
                for c in range(d):
                    f[s, c] += w * b[r, c]
    _targets(gamma, f, t, psi)


@numba.njit(cache=True)
def _targets(gamma, f, t, psi):  # type: ignore[no-untyped-def]
    """``T = psi + gamma F`` (``Q^pi_theta = P (T theta)``) of the values ``F``."""
    n_states, d = psi.shape
    for s in range(n_states):
        for c in range(d):
            t[s, c] = psi[s, c] + gamma * f[s, c]


@numba.njit(cache=True)
def _q_map(target, probs_t, succ, q):  # type: ignore[no-untyped-def]
    """``q[s, a] = sum_j P[s, a, j] target[succ[s, j]]``, from ``probs_t [S, n, A]`` (the
    inner loop runs over the actions, contiguous; the sum over ``j`` keeps its order)."""
    n_states, n_succ, n_actions = probs_t.shape
    for s in range(n_states):
        for a in range(n_actions):
            q[s, a] = 0.0
        for j in range(n_succ):
            value = target[succ[s, j]]
            for a in range(n_actions):
                q[s, a] += probs_t[s, j, a] * value


@numba.njit(cache=True)
def _woodbury(policy, base_policy, changed, mt, b, f, probs, succ, arrivals, gamma):  # type: ignore[no-untyped-def]
    """Shift ``X [k, d]`` (``F' = F + M[:, K] X``), core ``I + W_K [k, k]`` and changed
    rows ``dP [k, n]`` of ``policy``, which differs from the evaluated ``base_policy`` in
    the states ``changed``."""
    k = changed.size
    n_succ = probs.shape[2]
    d = b.shape[1]
    step = np.empty((k, n_succ))
    core = np.eye(k)
    diff = np.empty((k, d))
    rhs = np.zeros((k, d))
    for i in range(k):
        s = changed[i]
        new, old = policy[s], base_policy[s]
        for j in range(n_succ):
            step[i, j] = gamma * (probs[s, old, j] - probs[s, new, j])
            for c in range(d):  # dP F[succ K] = gamma (E_old - E_new)[K], E = P F
                rhs[i, c] += step[i, j] * f[succ[s, j], c]
        for c in range(d):
            diff[i, c] = arrivals[s, new, c] - b[s, c]
        for col in range(k):
            total = 0.0
            for j in range(n_succ):
                total += step[i, j] * mt[changed[col], succ[s, j]]  # M[succ, K_col]
            core[i, col] += total
    # rhs = dP F[succ K] + W_K D, with W_K = core - I
    for i in range(k):
        for col in range(k):
            w = core[i, col] - (1.0 if i == col else 0.0)
            if w != 0.0:
                for c in range(d):
                    rhs[i, c] += w * diff[col, c]
    shift = _solve(core, rhs)
    for i in range(k):
        for c in range(d):
            shift[i, c] = diff[i, c] - shift[i, c]
    return shift, core, step


@numba.njit(cache=True)
def _fold(changed, shift, core, step, policy, mt, b, f, t, probs, succ, arrivals, gamma, psi):  # type: ignore[no-untyped-def]
    """Fold an evaluated change into the anchor ``mt = M^T, b, f, t`` (in place):
    ``M' = M - M_K core^{-1} dP M``, ``F' = F + M_K X``."""
    n_states = mt.shape[0]
    k = changed.size
    n_succ = probs.shape[2]
    d = b.shape[1]
    columns_t = np.empty((k, n_states))  # M[:, K]^T, rows of mt
    for col in range(k):
        source = changed[col]
        for s in range(n_states):
            columns_t[col, s] = mt[source, s]
    rows = np.zeros((k, n_states))  # dP M: rows[i, r] = sum_j dP[i, j] M[succ[K_i, j], r]
    for r in range(n_states):
        for i in range(k):
            s = changed[i]
            total = 0.0
            for j in range(n_succ):
                total += step[i, j] * mt[r, succ[s, j]]
            rows[i, r] = total
    update = _solve(core, rows)  # U = core^{-1} dP M [k, S]; M' = M - M_K U
    quads = k - k % 4
    for r in range(n_states):  # mt[r] -= sum_col U[col, r] M_K^T[col], four columns a pass
        for col in range(0, quads, 4):
            u0, u1 = update[col, r], update[col + 1, r]
            u2, u3 = update[col + 2, r], update[col + 3, r]
            for s in range(n_states):
                mt[r, s] -= (
                    u0 * columns_t[col, s] + u1 * columns_t[col + 1, s]
                    + u2 * columns_t[col + 2, s] + u3 * columns_t[col + 3, s]
                )  # fmt: skip
        for col in range(quads, k):
            u = update[col, r]
            if u != 0.0:
                for s in range(n_states):
                    mt[r, s] -= u * columns_t[col, s]
    for col in range(k):
        for s in range(n_states):
            c = columns_t[col, s]
            if c != 0.0:
                for c2 in range(d):
                    f[s, c2] += c * shift[col, c2]
    for i in range(k):
        s = changed[i]
        for c in range(d):
            b[s, c] = arrivals[s, policy[s], c]
    _targets(gamma, f, t, psi)


@numba.njit(cache=True)
def _log_likelihood(q, seen, counts_t, n_seen, alpha):  # type: ignore[no-untyped-def]
    """``sum C[s, a] (alpha Q[s, a] - log sum_b exp(alpha Q[s, b]))`` over the seen states
    (``q [S, A]``, ``counts_t [A, seen]``)."""
    n_actions = q.shape[1]
    total = 0.0
    for i in range(seen.size):
        s = seen[i]
        top = alpha * q[s, 0]
        for a in range(1, n_actions):
            top = max(top, alpha * q[s, a])
        norm = 0.0
        for a in range(n_actions):
            z = alpha * q[s, a]
            norm += np.exp(z - top)
            total += counts_t[a, i] * z
        total -= n_seen[i] * (top + np.log(norm))
    return total


@numba.njit(cache=True)
def _chain(  # type: ignore[no-untyped-def]
    psi, probs, succ, arrivals, gamma, start_policy, seen, counts_t, n_seen, alpha,
    gaussian, prior_scale, theta0, coords, moves, uniforms, burn_in,
    greedy_tol, lookahead, max_change, refresh,
):  # fmt: skip
    n_states, n_actions, n_succ = probs.shape
    d = psi.shape[1]
    n_steps = coords.size
    probs_t = np.empty((n_states, n_succ, n_actions))  # P[s, a, j] as [s, j, a]
    for s in range(n_states):
        for j in range(n_succ):
            for a in range(n_actions):
                probs_t[s, j, a] = probs[s, a, j]
    limit = min(max_change, n_states // 4)
    # the anchor: the chain's policy, evaluated (m holds M^T: a column of M is a row)
    policy = start_policy.copy()
    m = np.empty((n_states, n_states))
    b = np.empty((n_states, d))
    f = np.empty((n_states, d))
    t = np.empty((n_states, d))
    # a fresh evaluation a proposal may need
    policy2 = policy.copy()
    m2 = np.empty((n_states, n_states))
    b2 = np.empty((n_states, d))
    f2 = np.empty((n_states, d))
    t2 = np.empty((n_states, d))
    q = np.empty((n_states, n_actions))
    q_next = np.empty((n_states, n_actions))
    target = np.empty(n_states)
    base_target = np.empty(n_states)
    reward = np.empty(n_states)
    candidate = policy.copy()
    mark = np.zeros(n_states, dtype=np.bool_)
    counters = np.zeros(2, dtype=np.int64)  # policy switches, fresh inverses
    trace = np.empty(n_steps)
    total = np.zeros(d)
    total_sq = np.zeros(d)

    _fresh(policy, probs, succ, arrivals, gamma, m, b, f, t, psi)
    counters[1] += 1
    folds = 0

    theta = theta0.copy()
    proposal = theta0.copy()
    # Proposal 0 is theta0 itself, from the greedy start policy (the NumPy chain's start).
    log_post = 0.0
    best_theta = theta0.copy()
    best_log_post = -np.inf
    accepted = 0
    for step in range(-1, n_steps):
        _copy(theta, proposal)
        if step >= 0:
            proposal[coords[step]] += moves[step]
        if gaussian:
            square = 0.0
            for c in range(d):
                square += proposal[c] * proposal[c]
            prior = -0.5 * square / prior_scale**2
        else:
            prior = 0.0
            for c in range(d):
                if abs(proposal[c]) > prior_scale:
                    prior = -np.inf
        if np.isfinite(prior):
            # policy iteration from the chain's policy
            on_fresh = False
            n_changed = 0
            shift = np.empty((0, d))
            core = np.empty((0, 0))
            steps = np.empty((0, 0))
            changed = np.empty(0, dtype=np.int64)
            _copy(policy, candidate)
            for s in range(n_states):
                value = 0.0
                for c in range(d):
                    value += t[s, c] * proposal[c]
                base_target[s] = value
            _copy(base_target, target)
            have_reward = False
            while True:
                _q_map(target, probs_t, succ, q)
                improving = False
                for s in range(n_states):
                    top = q[s, 0]
                    for a in range(1, n_actions):
                        top = max(top, q[s, a])
                    if top > q[s, candidate[s]] + greedy_tol:
                        improving = True
                        break
                if not improving:
                    break
                counters[0] += 1
                if lookahead > 0:
                    if not have_reward:
                        for s in range(n_states):
                            value = 0.0
                            for c in range(d):
                                value += psi[s, c] * proposal[c]
                            reward[s] = value
                        have_reward = True
                    for _ in range(lookahead):
                        for s in range(n_states):
                            top = q[s, 0]
                            for a in range(1, n_actions):
                                top = max(top, q[s, a])
                            target[s] = reward[s] + gamma * top
                        _q_map(target, probs_t, succ, q_next)
                        q, q_next = q_next, q
                for s in range(n_states):
                    best, top = 0, q[s, 0]
                    for a in range(1, n_actions):
                        if q[s, a] > top:
                            best, top = a, q[s, a]
                    if top > q[s, candidate[s]] + greedy_tol:
                        candidate[s] = best
                base = policy2 if on_fresh else policy
                n_changed = 0
                for s in range(n_states):
                    mark[s] = candidate[s] != base[s]
                    if mark[s]:
                        n_changed += 1
                if n_changed > limit:  # a large change: evaluated afresh
                    _copy(candidate, policy2)
                    _fresh(policy2, probs, succ, arrivals, gamma, m2, b2, f2, t2, psi)
                    counters[1] += 1
                    on_fresh = True
                    n_changed = 0
                    for s in range(n_states):
                        value = 0.0
                        for c in range(d):
                            value += t2[s, c] * proposal[c]
                        base_target[s] = value
                changed = np.empty(n_changed, dtype=np.int64)
                if n_changed:
                    count = 0
                    for s in range(n_states):
                        if mark[s]:
                            changed[count] = s
                            count += 1
                _copy(base_target, target)
                if n_changed == 0:
                    continue
                if on_fresh:
                    shift, core, steps = _woodbury(
                        candidate, policy2, changed, m2, b2, f2, probs, succ, arrivals, gamma
                    )
                    anchor_mt = m2
                else:
                    shift, core, steps = _woodbury(
                        candidate, policy, changed, m, b, f, probs, succ, arrivals, gamma
                    )
                    anchor_mt = m
                for col in range(n_changed):
                    weight = 0.0
                    for c in range(d):
                        weight += shift[col, c] * proposal[c]
                    weight *= gamma
                    kcol = changed[col]
                    for s in range(n_states):
                        target[s] += weight * anchor_mt[kcol, s]  # M[s, K_col]
            new_log_post = _log_likelihood(q, seen, counts_t, n_seen, alpha) + prior
            if step < 0 or np.log(uniforms[step]) < new_log_post - log_post:
                _copy(proposal, theta)
                log_post = new_log_post
                if step >= 0:
                    accepted += 1
                if log_post > best_log_post:
                    _copy(theta, best_theta)
                    best_log_post = log_post
                if on_fresh:
                    policy, policy2 = policy2, policy
                    m, m2 = m2, m
                    b, b2 = b2, b
                    f, f2 = f2, f
                    t, t2 = t2, t
                    folds = 0
                if n_changed:
                    folds += 1
                    if folds >= refresh:
                        _copy(candidate, policy)
                        _fresh(policy, probs, succ, arrivals, gamma, m, b, f, t, psi)
                        counters[1] += 1
                        folds = 0
                    else:
                        _fold(
                            changed, shift, core, steps, candidate, m, b, f, t,
                            probs, succ, arrivals, gamma, psi,
                        )  # fmt: skip
                        _copy(candidate, policy)
        if step >= 0:
            trace[step] = log_post
            if step >= burn_in:
                for c in range(d):
                    total[c] += theta[c]
                    total_sq[c] += theta[c] * theta[c]
    return trace, total, total_sq, best_theta, best_log_post, accepted, counters


def compiled_chain(
    psi: FloatArray, probs: FloatArray, succ: IntArray, arrivals: FloatArray, gamma: float,
    start_policy: IntArray, seen: IntArray, counts_t: FloatArray, n_seen: FloatArray,
    alpha: float, gaussian: bool, prior_scale: float, theta0: FloatArray,
    coords: IntArray, moves: FloatArray, uniforms: FloatArray, burn_in: int,
):  # type: ignore[no-untyped-def]  # fmt: skip
    """Run :func:`_chain` with the walker's constants (read when called, so that a
    change of :data:`~irl_bench.algorithms.policy_walk.LOOKAHEAD` reaches both chains)."""

    def c(x: object, dtype: type) -> np.ndarray:  # a writable copy: one specialisation
        return np.array(x, dtype=dtype, order="C", copy=True)  # (read-only arrays are another)

    return _chain(
        c(psi, dtype=np.float64), c(probs, dtype=np.float64), c(succ, dtype=np.int64),
        c(arrivals, dtype=np.float64), float(gamma), c(start_policy, dtype=np.int64),
        c(seen, dtype=np.int64), c(counts_t, dtype=np.float64), c(n_seen, dtype=np.float64),
        float(alpha), bool(gaussian), float(prior_scale), c(theta0, dtype=np.float64),
        c(coords, dtype=np.int64), c(moves, dtype=np.float64), c(uniforms, dtype=np.float64),
        int(burn_in), policy_walk.GREEDY_TOL, policy_walk.LOOKAHEAD, policy_walk.MAX_CHANGE,
        REFRESH_FOLDS,
    )  # fmt: skip


def warm_up() -> float:
    """Compile the chain (or load it from Numba's cache) on a tiny model; the seconds it
    took.  ``python -m irl_bench.algorithms._policy_walk_jit`` runs it, so that a machine
    can pay the compilation before its first fit (CI does, before the tests)."""
    import time

    start = time.perf_counter()
    n_states, n_actions, n_succ, d = 4, 2, 2, 2
    probs = np.full((n_states, n_actions, n_succ), 0.5)
    succ = (np.arange(n_states)[:, None] + np.arange(n_succ)[None, :]) % n_states
    psi = np.eye(n_states, d)
    arrivals = np.einsum("san,snd->sad", probs, psi[succ])
    seen = np.arange(n_states)
    counts_t = np.ones((n_actions, n_states))
    compiled_chain(
        psi, probs, succ, arrivals, 0.9, np.zeros(n_states, dtype=np.int64), seen, counts_t,
        counts_t.sum(axis=0), 1.0, True, 1.0, np.zeros(d), np.array([0, 1]),
        np.array([0.1, -0.1]), np.array([0.5, 0.5]), 1,
    )  # fmt: skip
    return time.perf_counter() - start


if __name__ == "__main__":
    print(f"birl's compiled chain ready in {warm_up():.1f} s (cache: {numba.config.CACHE_DIR})")  # type: ignore[attr-defined]
