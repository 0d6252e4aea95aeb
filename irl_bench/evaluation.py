"""Scoring reward estimates on the true reward (docs/protocol.md section 4).

Every metric is exact: expectations over the dynamics are computed, never sampled.
For a batch of estimated rewards ``r_hat[K, S]`` (rewards of the arrival state):

* ``pi_hat`` is the greedy policy of value iteration (``gamma = mdp.gamma``) on
  ``r_hat``.  Actions whose ``Q`` lies within :data:`TIE_ATOL` (relative to the
  scale of ``Q``) of the best are ties, broken by the lowest action index, so
  the policy does not depend on floating-point noise of the planner.
* ``J(pi)`` is the expected undiscounted true return over ``H = mdp.horizon``
  steps, ``sum_{t=1..H} E[r(s_t)]``, from :func:`~irl_bench.planning.finite_horizon_values`.
* ``paper_total``: ``sum_i V_pi(start_states[i])`` over the run's ten start states
  (the paper's figure); ``expected_return``: ``J`` from ``mdp.initial`` (uniform
  on Grid16); ``normalized_return = (J(pi_hat) - J(pi_unif)) / (J(pi*) - J(pi_unif))``
  and ``regret = J(pi*) - J(pi_hat)`` with ``pi*`` greedy on the true reward and
  ``pi_unif`` uniform over actions; ``policy_agreement``: the share of states
  whose greedy action is optimal for the true reward (ties count).
* ``epic``: the EPIC pseudometric of Gleave et al. (2021), see :func:`epic_distance`;
  ``reward_corr``: Pearson correlation of ``r_hat`` and ``r`` over states.

An estimate that is a policy and no reward (an algorithm with ``learns = "policy"``,
such as GAIL) is scored by :meth:`Evaluator.evaluate_policies`: its own exact return
replaces ``pi_hat``'s, and the reward metrics are NaN (not applicable).

A policy's value is computed once per distinct policy, so two estimates with the
same greedy policy get bit-identical scores (``true-theta`` has ``regret == 0``
and ``normalized_return == 1`` exactly).

Each metric is one :class:`Metric` in a registry (:func:`register_metric`,
:func:`metrics`): its results column and the schema version that introduced it,
whether it is policy-derived, whether leaderboards summarise it, its definition and
its computation from a :class:`Batch` of what the evaluator knows.
"""

from __future__ import annotations

import dataclasses
import types
from collections.abc import Callable, Mapping
from typing import Any

import numpy as np

from irl_bench.envs.gym_env import GridWorldEnv
from irl_bench.mdp import TabularMDP
from irl_bench.planning import finite_horizon_values, optimal_actions, value_iteration
from irl_bench.type_aliases import FloatArray, IntArray

#: Relative tolerance under which two actions' ``Q`` values are a tie.
TIE_ATOL = 1e-8
#: Tolerance of value iteration on ``V`` (well below the tie tolerance).
VI_TOL = 1e-11
#: Variance (relative to the squared scale) under which a reward counts as constant.
CONSTANT_RTOL = 1e-12
#: EPIC distance assigned when either reward is constant (correlation taken as 0).
EPIC_UNDEFINED = float(np.sqrt(0.5))


# --------------------------------------------------------------------------- planning


def _tie_tolerance(q: FloatArray) -> FloatArray:
    """``[..., 1, 1]`` absolute tie tolerance per batch member, scaled by ``max |Q|``."""
    scale = np.abs(q).max(axis=(-2, -1), keepdims=True)
    return TIE_ATOL * np.maximum(scale, 1.0)


def tie_broken_greedy(q: FloatArray) -> IntArray:
    """``[..., S]`` the lowest-index action within the tie tolerance of ``max_a Q``."""
    best = q >= q.max(axis=-1, keepdims=True) - _tie_tolerance(q)  # best[..., s, a]
    return np.argmax(best, axis=-1).astype(np.int64)


def greedy_policies(mdp: TabularMDP, rewards: FloatArray) -> IntArray:
    """``[K, S]`` greedy policies of value iteration on each arrival-state reward ``[K, S]``."""
    q, _ = value_iteration(mdp.sparse_transition, rewards, mdp.gamma, tol=VI_TOL)  # Q[k, s, a]
    return tie_broken_greedy(q)


# --------------------------------------------------------------------------- EPIC


def canonicalize(
    reward: FloatArray, state_dist: FloatArray, action_dist: FloatArray, gamma: float
) -> FloatArray:
    """Canonically shaped transition reward (Gleave et al. 2021, Definition 4.1).

    ``C(R)(s, a, s') = R(s, a, s') + E[gamma R(s', A, S') - R(s, A, S') - gamma R(S, A, S')]``
    with ``S, S' ~ state_dist`` and ``A ~ action_dist`` independent.  ``reward`` is
    ``[..., S, A, S]``; the result has the same shape.  Potential shaping
    ``gamma Phi(s') - Phi(s)`` cancels exactly.
    """
    reward = np.asarray(reward, dtype=np.float64)
    # m[..., x] = E_{A, S'}[R(x, A, S')]
    m = np.einsum("...xat,a,t->...x", reward, action_dist, state_dist)
    m_bar = m @ state_dist  # E_{S, A, S'}[R(S, A, S')]
    return (
        reward
        + gamma * m[..., None, None, :]
        - m[..., :, None, None]
        - gamma * m_bar[..., None, None, None]
    )


def _weighted_correlation(x: FloatArray, y: FloatArray, weights: FloatArray) -> FloatArray:
    """Pearson correlation over the last axis under ``weights`` (summing to 1).

    A constant ``x`` or ``y`` (variance below :data:`CONSTANT_RTOL` of its squared
    scale) has no defined correlation; it is given 0, "no information".
    """
    xc = x - (x @ weights)[..., None]
    yc = y - (y @ weights)[..., None]
    var_x = (xc * xc) @ weights
    var_y = (yc * yc) @ weights
    cov = (xc * yc) @ weights
    scale_x = np.max(np.abs(x), axis=-1) ** 2
    scale_y = np.max(np.abs(y), axis=-1) ** 2
    degenerate = (var_x <= CONSTANT_RTOL * scale_x) | (var_y <= CONSTANT_RTOL * scale_y)
    with np.errstate(invalid="ignore", divide="ignore"):
        rho = cov / np.sqrt(var_x * var_y)
    return np.where(degenerate, 0.0, np.clip(rho, -1.0, 1.0))


def epic_distance(
    reward_a: FloatArray,
    reward_b: FloatArray,
    coverage: FloatArray,
    *,
    gamma: float,
    state_dist: FloatArray | None = None,
    action_dist: FloatArray | None = None,
) -> FloatArray:
    """EPIC distance between transition rewards ``[..., S, A, S]`` (dense, general form).

    ``D = sqrt((1 - rho) / 2)`` with ``rho`` the Pearson correlation of the canonical
    rewards under ``coverage[s, a, s']`` (a distribution over transitions).  Canonical
    shaping uses ``state_dist`` and ``action_dist`` (uniform by default).  Lies in
    [0, 1]; 0 exactly when one reward is a positive rescaling of the other up to
    potential shaping.  A constant canonical reward gives ``sqrt(1/2)``.
    """
    reward_a = np.asarray(reward_a, dtype=np.float64)
    n_states, n_actions = reward_a.shape[-3], reward_a.shape[-2]
    ds = np.full(n_states, 1.0 / n_states) if state_dist is None else state_dist
    da = np.full(n_actions, 1.0 / n_actions) if action_dist is None else action_dist
    ca = canonicalize(reward_a, ds, da, gamma).reshape(*reward_a.shape[:-3], -1)
    cb = canonicalize(reward_b, ds, da, gamma).reshape(*np.shape(reward_b)[:-3], -1)
    rho = _weighted_correlation(ca, cb, np.asarray(coverage, dtype=np.float64).ravel())
    return np.sqrt(np.maximum(1.0 - rho, 0.0) / 2.0)


def arrival_distribution(mdp: TabularMDP) -> FloatArray:
    """``[S]`` law of ``s'`` when ``(s, a)`` is uniform and ``s' ~ P(. | s, a)``."""
    return mdp.arrival_distribution()


def state_reward_epic(mdp: TabularMDP, rewards: FloatArray) -> FloatArray:
    """``[K]`` EPIC distance of arrival-state rewards ``[K, S]`` to the true reward.

    For ``R(s, a, s') = r(s')`` and uniform ``S, S'``, Definition 4.1 gives
    ``C(R)(s, a, s') = r(s') + gamma rbar - rbar - gamma rbar = r(s') - rbar`` with
    ``rbar`` the uniform mean of ``r``: the canonical reward depends on ``s'`` only.
    Under the coverage ``(s, a)`` uniform, ``s' ~ P``, the Pearson correlation of two
    such rewards is therefore their correlation over ``s'`` weighted by
    :func:`arrival_distribution` (constants do not change a correlation).  This
    equals :func:`epic_distance` on the dense ``[S, A, S]`` tensors, at ``O(S)`` cost.
    """
    rho = _weighted_correlation(
        np.asarray(rewards, dtype=np.float64), mdp.reward, arrival_distribution(mdp)
    )
    return np.sqrt(np.maximum(1.0 - rho, 0.0) / 2.0)


def reward_correlation(mdp: TabularMDP, rewards: FloatArray) -> FloatArray:
    """``[K]`` Pearson correlation over states (uniform weights) with the true reward;
    0 for a constant estimate (see :func:`_weighted_correlation`)."""
    weights = np.full(mdp.n_states, 1.0 / mdp.n_states)
    return _weighted_correlation(np.asarray(rewards, dtype=np.float64), mdp.reward, weights)


# --------------------------------------------------------------------------- the metrics


@dataclasses.dataclass(frozen=True)
class Batch:
    """What :meth:`Evaluator.evaluate` knows of ``K`` estimates when a metric scores them."""

    evaluator: Evaluator
    """The MDP, the start states and the true reward's ``Q*``, ``pi*``, ``J(pi*)`` and
    ``J(pi_unif)`` (computed once per evaluator)."""
    rewards: FloatArray
    """``[K, S]`` the estimated arrival-state rewards ``r_hat``."""
    policies: IntArray
    """``[K, S]`` their tie-broken greedy policies ``pi_hat``."""
    paper_totals: FloatArray
    """``[K]`` ``sum_i V_pi_hat(start_states[i])``."""
    returns: FloatArray
    """``[K]`` ``J(pi_hat)``, the H-step true return from ``mdp.initial``."""
    action_probs: FloatArray | None = None
    """``[K, S, A]`` the estimates' action probabilities when they are policies
    (:meth:`Evaluator.evaluate_policies`); ``policies`` is then each state's most probable
    action and ``rewards`` is NaN.  None for reward estimates."""


@dataclasses.dataclass(frozen=True)
class Metric:
    """One metric: its results column, how it is computed, and how it is reported.

    Declaring a metric is one :func:`register_metric` call; the results schema (a new
    column of schema version ``version``), the reader (older files read it as NaN),
    ``irl-bench results upgrade`` (which computes it from the stored reward), the
    evaluator's output, the leaderboard summaries and :func:`metrics_table` (the
    definitions in docs/protocol.md section 6) all read it from the registry.
    """

    name: str
    """Column name in the results file (lower case, digits and ``_``)."""
    version: int
    """Results-schema version that introduced the column (1 for the first wave's)."""
    policy: bool
    """True when the metric depends on the estimate only through its greedy policy:
    reproduced across machines whenever the policy is (docs/protocol.md section 8)."""
    summary: bool
    """True when its mean over runs is reported in leaderboard summaries beside
    ``paper_total`` (every metric but ``paper_total`` itself)."""
    description: str
    """Its definition, one line of Markdown (the table of docs/protocol.md section 6)."""
    compute: Callable[[Batch], FloatArray]
    """``[K]`` the metric of each estimate of a :class:`Batch`."""
    higher_is_better: bool = True
    """False for a metric that is better when lower (``regret``, ``epic``): the
    leaderboard's marks then go to the lowest mean, and P(X > Y) reads "X better"."""

    def __post_init__(self) -> None:
        if (
            not isinstance(self.name, str)
            or not self.name.isidentifier()
            or (self.name != self.name.lower())
        ):
            raise ValueError(
                f"a metric name is a lower-case identifier (a results column); got {self.name!r}"
            )
        if isinstance(self.version, bool) or not isinstance(self.version, int) or self.version < 1:
            raise ValueError(
                f"metric {self.name}: version is a results-schema version >= 1; "
                f"got {self.version!r}"
            )
        if not callable(self.compute):
            raise ValueError(f"metric {self.name}: compute must be callable(batch) -> [K] array")
        if not isinstance(self.higher_is_better, bool):
            raise ValueError(f"metric {self.name}: higher_is_better must be True or False")
        if "\n" in self.description or "|" in self.description:
            raise ValueError(f"metric {self.name}: the description is one line without '|'")


_REGISTRY: dict[str, Metric] = {}
_BUILT_IN: set[str] = set()
#: The metric leaderboards rank by: listed first among the summary metrics.
HEADLINE_METRIC = "normalized_return"


def register_metric(metric: Metric) -> Metric:
    """Add ``metric`` to the registry (after every registered one, in schema order).

    A new metric comes with a new results-schema version: its version is at least the
    latest registered metric's, so the columns of earlier versions stay as they are.
    """
    if metric.name in _REGISTRY:
        raise ValueError(f"metric {metric.name!r} is registered already")
    latest = max((m.version for m in _REGISTRY.values()), default=1)
    if metric.version < latest:
        raise ValueError(
            f"metric {metric.name}: version {metric.version} is older than the latest "
            f"metric's ({latest}); a new metric needs a new results-schema version"
        )
    _REGISTRY[metric.name] = metric
    return metric


def unregister_metric(name: str) -> None:
    """Remove a metric added by :func:`register_metric` (the built-in ones stay)."""
    if name in _BUILT_IN:
        raise ValueError(f"metric {name!r} is built in; files of its schema version exist")
    if name not in _REGISTRY:
        raise ValueError(f"unknown metric {name!r}; registered: {', '.join(_REGISTRY)}")
    del _REGISTRY[name]


def metrics() -> tuple[Metric, ...]:
    """Every registered metric, in the order of the results schema."""
    return tuple(_REGISTRY.values())


def metric_names() -> tuple[str, ...]:
    """Names of every registered metric, in the order of the results schema."""
    return tuple(_REGISTRY)


def policy_metrics() -> tuple[str, ...]:
    """Metrics that depend on the estimate only through its greedy policy."""
    return tuple(m.name for m in _REGISTRY.values() if m.policy)


def summary_metrics() -> tuple[str, ...]:
    """Metrics whose means leaderboard summaries report beside ``paper_total``:
    :data:`HEADLINE_METRIC` first, then the others in schema order."""
    names = [m.name for m in _REGISTRY.values() if m.summary]
    return tuple(sorted(names, key=lambda name: name != HEADLINE_METRIC))


def higher_is_better(name: str) -> bool:
    """Whether the metric ``name`` is better when higher (``paper_total`` and a name the
    registry does not hold, such as a plugin's column: True)."""
    metric = _REGISTRY.get(name)
    return True if metric is None else metric.higher_is_better


def metrics_table() -> str:
    """The Markdown table of every metric's definition (docs/protocol.md section 6)."""
    lines = ["| metric | definition |", "|---|---|"]
    lines += [f"| `{m.name}` | {m.description} |" for m in _REGISTRY.values()]
    return "\n".join(lines) + "\n"


def _normalized_return(batch: Batch) -> FloatArray:
    ev = batch.evaluator
    spread = ev.j_star - ev.j_uniform
    with np.errstate(invalid="ignore", divide="ignore"):
        return (batch.returns - ev.j_uniform) / spread


def _policy_agreement(batch: Batch) -> FloatArray:
    ev = batch.evaluator
    if batch.action_probs is not None:  # the probability of an optimal action, on average
        return (batch.action_probs * ev.optimal).sum(axis=-1).mean(axis=-1)
    return ev.optimal[np.arange(ev.mdp.n_states), batch.policies].mean(axis=-1)


for _metric in (
    Metric(
        "paper_total",
        1,
        policy=True,
        summary=False,
        description="`sum_{i=1..10} V_pi_hat(s^(i))` over the run's start states "
        "(the paper's figure)",
        compute=lambda batch: batch.paper_totals,
    ),
    Metric(
        "expected_return",
        1,
        policy=True,
        summary=True,
        description="`J(pi_hat)`, the same 50-step return from the uniform start distribution",
        compute=lambda batch: batch.returns,
    ),
    Metric(
        "normalized_return",
        1,
        policy=True,
        summary=True,
        description="`(J(pi_hat) - J(pi_unif)) / (J(pi*) - J(pi_unif))`",
        compute=_normalized_return,
    ),
    Metric(
        "regret",
        1,
        policy=True,
        summary=True,
        description="`J(pi*) - J(pi_hat)`",
        compute=lambda batch: batch.evaluator.j_star - batch.returns,
        higher_is_better=False,
    ),
    Metric(
        "policy_agreement",
        1,
        policy=True,
        summary=True,
        description="`(1/S) sum_s 1[ Q*(s, pi_hat(s)) >= max_a Q*(s, a) - tau* ]`: the share "
        "of states whose greedy action is optimal for the true reward, ties included "
        "(`tau*` is the tie tolerance of `Q*`)",
        compute=_policy_agreement,
    ),
    Metric(
        "epic",
        1,
        policy=False,
        summary=True,
        description="the EPIC distance below, in `[0, 1]`",
        compute=lambda batch: state_reward_epic(batch.evaluator.mdp, batch.rewards),
        higher_is_better=False,
    ),
    Metric(
        "reward_corr",
        1,
        policy=False,
        summary=True,
        description="Pearson correlation of `r_hat(s)` and `r(s)` over the 256 states, "
        "uniform weights",
        compute=lambda batch: reward_correlation(batch.evaluator.mdp, batch.rewards),
    ),
):
    register_metric(_metric)
    _BUILT_IN.add(_metric.name)
del _metric

#: The built-in metrics with the results-schema version of their column, in schema
#: order (a snapshot for importers; the library reads :func:`metrics`).
METRIC_VERSIONS: Mapping[str, int] = types.MappingProxyType({m.name: m.version for m in metrics()})
#: Names of the built-in metrics, in the order of the results schema.
METRICS: tuple[str, ...] = metric_names()
#: The built-in metrics that depend on the estimate only through its greedy policy.
#: Across machines they are reproduced whenever the policy is (docs/protocol.md section 8).
POLICY_METRICS: tuple[str, ...] = policy_metrics()


# --------------------------------------------------------------------------- scores


class Evaluator:
    """Scores batches of estimated rewards on one MDP and one set of start states.

    Everything that does not depend on the estimate (``Q*``, ``pi*``, ``J(pi*)``,
    ``J(pi_unif)``, the EPIC coverage) is computed once here.
    """

    def __init__(self, mdp: TabularMDP, start_states: IntArray) -> None:
        start_states = np.asarray(start_states)
        if start_states.ndim != 1 or not np.issubdtype(start_states.dtype, np.integer):
            raise ValueError(
                f"start_states must be a 1-d integer array of state indices; got "
                f"{start_states.dtype} {start_states.shape}"
            )
        if start_states.size and (start_states.min() < 0 or start_states.max() >= mdp.n_states):
            raise ValueError(f"start_states must lie in [0, {mdp.n_states}); got {start_states}")
        self.mdp: TabularMDP = mdp
        self.start_states = start_states.astype(np.int64)
        self.transition = mdp.sparse_transition
        q_star, _ = value_iteration(self.transition, mdp.reward, mdp.gamma, tol=VI_TOL)
        self.q_star: FloatArray = q_star
        """``[S, A]`` optimal action values of the true reward."""
        self.optimal: np.ndarray = optimal_actions(
            q_star, atol=float(_tie_tolerance(q_star).item())
        )
        """``[S, A]`` bool: the actions optimal for the true reward (ties included)."""
        self.pi_star: IntArray = tie_broken_greedy(q_star)
        """``[S]`` the greedy policy of the true reward."""
        self.values_star: FloatArray = self._values(self.pi_star[None])[0]
        """``[S]`` H-step true value of ``pi*`` from each start state."""
        uniform = np.full((mdp.n_states, mdp.n_actions), 1.0 / mdp.n_actions)
        self.values_uniform: FloatArray = finite_horizon_values(
            self.transition, mdp.reward, uniform, mdp.horizon
        )
        """``[S]`` H-step true value of the uniform policy."""
        self.j_star: float = float(self.values_star @ mdp.initial)
        self.total_star: float = float(self.values_star[self.start_states].sum())
        self.j_uniform: float = float(self.values_uniform @ mdp.initial)

    def _values(self, policies: IntArray) -> FloatArray:
        """``[K, S]`` H-step true values of deterministic policies ``[K, S]``."""
        return finite_horizon_values(self.transition, self.mdp.reward, policies, self.mdp.horizon)

    def policy_scores(self, policies: IntArray) -> tuple[FloatArray, FloatArray]:
        """``(paper_total [K], J [K])`` of deterministic policies ``[K, S]``.

        Each distinct policy is evaluated once and ``pi*`` takes the numbers computed
        at construction, so a score depends on the policy alone, to the last bit.
        """
        policies = np.asarray(policies, dtype=np.int64)
        unique, inverse = np.unique(policies, axis=0, return_inverse=True)
        inverse = inverse.reshape(-1)
        values = self._values(unique)  # V[u, s]
        totals = values[:, self.start_states].sum(axis=-1)[inverse]
        returns = (values @ self.mdp.initial)[inverse]
        is_star = (policies == self.pi_star).all(axis=-1)
        totals[is_star] = self.total_star
        returns[is_star] = self.j_star
        return totals, returns

    def evaluate(self, rewards: FloatArray) -> dict[str, FloatArray]:
        """Every registered metric (:func:`metrics`) of estimated rewards ``[K, S]`` or ``[S]``."""
        rewards = np.asarray(rewards, dtype=np.float64)
        single = rewards.ndim == 1
        rewards = np.atleast_2d(rewards)
        if rewards.ndim != 2 or rewards.shape[1] != self.mdp.n_states:
            raise ValueError(
                f"rewards must have shape [K, S={self.mdp.n_states}]; got {rewards.shape}"
            )
        if not np.all(np.isfinite(rewards)):
            bad = int(np.flatnonzero(~np.isfinite(rewards).all(axis=1))[0])
            raise ValueError(f"estimate {bad} has a non-finite reward; cannot plan on it")
        # Identical estimates (the oracle's trials) are planned once.
        unique, inverse = np.unique(rewards, axis=0, return_inverse=True)
        policies = greedy_policies(self.mdp, unique)[inverse.reshape(-1)]  # pi_hat[k, s]
        totals, j_hat = self.policy_scores(policies)
        batch = Batch(self, rewards, policies, totals, j_hat)
        out = {metric.name: metric.compute(batch) for metric in metrics()}
        if single:
            return {key: value[:1] for key, value in out.items()}
        return out

    def evaluate_policies(self, policies: FloatArray) -> dict[str, FloatArray]:
        """Every registered metric of estimates that are policies ``[K, S, A]`` (action
        probabilities; an algorithm that learns no reward, ``learns = "policy"``).

        The policy-derived metrics score the policy itself, exactly: ``paper_total`` and
        ``J`` by exact policy evaluation of the stochastic policy on the true model
        (:func:`~irl_bench.planning.finite_horizon_values`), ``normalized_return`` and
        ``regret`` from that ``J``, ``policy_agreement`` as the mean probability of an
        optimal action.  Metrics of the reward (``policy = False``: ``epic``,
        ``reward_corr``) do not apply and are NaN.
        """
        probs = np.asarray(policies, dtype=np.float64)
        n_states, n_actions = self.mdp.n_states, self.mdp.n_actions
        if probs.ndim == 2:
            probs = probs[None]
        if probs.ndim != 3 or probs.shape[1:] != (n_states, n_actions):
            raise ValueError(
                f"policies must have shape [K, S={n_states}, A={n_actions}]; got {probs.shape}"
            )
        if not np.all(np.isfinite(probs)) or np.any(probs < 0):
            raise ValueError("policies must hold finite, non-negative action probabilities")
        if not np.allclose(probs.sum(axis=-1), 1.0, rtol=0.0, atol=1e-6):
            raise ValueError("every policy row must sum to 1 (action probabilities)")
        values = finite_horizon_values(  # V[k, s]
            self.transition, self.mdp.reward, probs, self.mdp.horizon
        )
        totals = values[:, self.start_states].sum(axis=-1)
        returns = values @ self.mdp.initial
        rewards = np.full((probs.shape[0], n_states), np.nan)
        batch = Batch(self, rewards, probs.argmax(axis=-1), totals, returns, action_probs=probs)
        return {
            m.name: m.compute(batch) if m.policy else np.full(probs.shape[0], np.nan)
            for m in metrics()
        }


def evaluate(mdp: TabularMDP, rewards: FloatArray, start_states: IntArray) -> dict[str, FloatArray]:
    """Metrics ``{name: [K]}`` of estimated arrival-state rewards ``[K, S]`` (see module doc)."""
    return Evaluator(mdp, start_states).evaluate(rewards)


# --------------------------------------------------------------------------- Monte Carlo


def monte_carlo_paper_total(
    env_or_mdp: Any,
    policy: IntArray,
    start_states: IntArray,
    n_episodes: int,
    rng: np.random.Generator,
) -> tuple[float, float]:
    """Sampled ``paper_total`` of a deterministic ``policy[S]``: ``n_episodes`` episodes
    from each start state through the Gymnasium environment (its own dynamics, its own
    50-step truncation), true reward.  Returns ``(estimate, standard_error)``.

    ``env_or_mdp`` is a :class:`~irl_bench.envs.gym_env.GridWorldEnv` (possibly wrapped) or a
    :class:`TabularMDP`, for which one is built.  The episodes are seeded from ``rng``.
    """
    env = GridWorldEnv(mdp=env_or_mdp) if isinstance(env_or_mdp, TabularMDP) else env_or_mdp
    if n_episodes < 2:
        raise ValueError(f"n_episodes must be at least 2 for a standard error; got {n_episodes}")
    policy = np.asarray(policy, dtype=np.int64)
    env.reset(seed=int(rng.integers(2**32)))
    total, variance = 0.0, 0.0
    for start in np.asarray(start_states, dtype=np.int64):
        returns = np.empty(n_episodes)
        for episode in range(n_episodes):
            state, _ = env.reset(options={"state": int(start)})
            ret, done = 0.0, False
            while not done:
                state, reward, terminated, truncated, _ = env.step(int(policy[state]))
                ret += float(reward)
                done = terminated or truncated
            returns[episode] = ret
        total += returns.mean()
        variance += returns.var(ddof=1) / n_episodes
    return total, float(np.sqrt(variance))
