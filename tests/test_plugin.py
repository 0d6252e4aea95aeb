"""The example plugin ``examples/irl-bench-mlirl``: really installed, found through its
entry point, and correct as an estimator."""

from __future__ import annotations

import importlib
import importlib.metadata
import json
import os
import shutil
import subprocess
import sys
import textwrap
from pathlib import Path

import numpy as np
import pytest

from irl_bench import make_mdp
from irl_bench.demos import Demonstrations
from irl_bench.mdp import TabularMDP

EXAMPLE = Path(__file__).resolve().parents[1] / "examples" / "irl-bench-mlirl"
PLUGIN_NAME = "ml-boltzmann"


# ------------------------------------------------------------- installed package


@pytest.fixture(scope="module")
def site(tmp_path_factory) -> Path:
    """The plugin pip-installed (offline, no dependencies) into a fresh directory."""
    root = tmp_path_factory.mktemp("plugin")
    source = root / "source"  # a copy: building writes build/ and *.egg-info in place
    shutil.copytree(EXAMPLE, source, ignore=shutil.ignore_patterns("build", "*.egg-info"))
    target = root / "site"
    command = [
        sys.executable,
        "-m",
        "pip",
        "install",
        "--no-deps",
        "--no-build-isolation",
        "--no-index",
        "--disable-pip-version-check",
        "--quiet",
        "--target",
        str(target),
        str(source),
    ]
    result = subprocess.run(command, capture_output=True, text=True, timeout=300)
    assert result.returncode == 0, f"pip install failed:\n{result.stdout}\n{result.stderr}"
    return target


def _run(code: str, site: Path | None, *args: str) -> subprocess.CompletedProcess[str]:
    env = dict(os.environ)
    if site is not None:
        env["PYTHONPATH"] = os.pathsep.join(filter(None, [str(site), env.get("PYTHONPATH")]))
    command = [sys.executable, *args] if not code else [sys.executable, "-c", code]
    return subprocess.run(command, capture_output=True, text=True, env=env, timeout=300)


def test_installed_plugin_resolves_through_entry_point_and_fits(site: Path) -> None:
    code = textwrap.dedent(
        """
        import json, sys
        import numpy as np
        from irl_bench import make_mdp
        from irl_bench.algorithms import available, get
        from irl_bench.demos import Demonstrations

        assert "irl_bench_mlirl" not in sys.modules
        cls = get("ml-boltzmann")
        module = sys.modules[cls.__module__]
        mdp = make_mdp("Grid16-seed20")
        rng = np.random.default_rng(0)
        states = rng.integers(256, size=(4, 5, 20))
        actions = rng.integers(4, size=(4, 5, 20))
        demos = Demonstrations(states=states, actions=actions, expert_features=np.zeros((256, 5)))
        estimate = cls().fit(mdp, demos, rng=np.random.default_rng(1))
        print(json.dumps({
            "module": cls.__module__, "file": module.__file__, "name": cls.name,
            "config": type(cls().config).__name__, "listed": available().get("ml-boltzmann"),
            "shape": list(estimate.reward.shape),
            "finite": bool(np.all(np.isfinite(estimate.reward))),
            "n_updates": estimate.n_updates,
        }))
        """
    )
    result = _run(code, site)
    assert result.returncode == 0, result.stderr
    report = json.loads(result.stdout)
    assert report["module"].startswith("irl_bench_mlirl")
    assert Path(report["file"]).is_relative_to(site)  # the installed copy, not the source
    assert report["name"] == PLUGIN_NAME and report["config"] == "MLIRLConfig"
    assert report["listed"].startswith("plugin: max-likelihood")
    assert report["shape"] == [256] and report["finite"] and report["n_updates"] >= 1


def test_list_command_shows_the_plugin(site: Path) -> None:
    result = _run("", site, "-m", "irl_bench", "list")
    assert result.returncode == 0, result.stderr
    lines = [line.split(None, 1) for line in result.stdout.splitlines() if line.strip()]
    rows = {parts[0]: parts[1] for parts in lines if len(parts) == 2}
    assert rows.get(PLUGIN_NAME, "").startswith("plugin: max-likelihood"), result.stdout
    assert "meirl-em" in rows and "random-theta" in rows


def test_plugin_is_unknown_without_the_installation() -> None:
    if any(
        e.name == PLUGIN_NAME for e in importlib.metadata.entry_points(group="irl_bench.algorithms")
    ):
        pytest.skip("the example plugin is installed in this environment")
    code = (
        "from irl_bench.algorithms import UnknownAlgorithmError, get\n"
        "try:\n    get('ml-boltzmann')\nexcept UnknownAlgorithmError as e:\n    print(e)\n"
    )
    result = _run(code, None)
    assert result.returncode == 0, result.stderr
    assert result.stdout.startswith("unknown algorithm 'ml-boltzmann'")


# ------------------------------------------------------------- the estimator itself


@pytest.fixture(scope="module")
def mlirl():
    """The plugin module imported from its source directory."""
    with pytest.MonkeyPatch.context() as patch:
        patch.syspath_prepend(str(EXAMPLE))
        module = importlib.import_module("irl_bench_mlirl")
        yield module
    for name in [name for name in sys.modules if name.startswith("irl_bench_mlirl")]:
        del sys.modules[name]


def _tiny_problem(seed: int) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """``phi [5, 4, 3]`` and 40 (state, action) steps."""
    rng = np.random.default_rng(seed)
    phi = rng.normal(size=(5, 4, 3))
    states = rng.integers(5, size=40)
    actions = rng.integers(4, size=40)
    return phi, states, actions


def test_log_likelihood_equals_direct_sum_over_steps(mlirl) -> None:
    phi, states, actions = _tiny_problem(0)
    w = np.array([0.7, -1.3, 0.4])
    counts = mlirl.action_counts(states, actions, 5, 4)
    assert counts.sum() == 40 and counts[states[0], actions[0]] >= 1
    value, _, _ = mlirl.log_likelihood(w, counts, phi, l2=0.3)
    direct = 0.0
    for s, a in zip(states, actions, strict=True):
        utilities = [float(phi[s, b] @ w) for b in range(4)]
        direct += utilities[a] - np.log(sum(np.exp(u) for u in utilities))
    direct -= 0.5 * 0.3 * float(w @ w)
    assert value == pytest.approx(direct, rel=1e-12)


@pytest.mark.parametrize("l2", [0.0, 0.5])
def test_gradient_and_hessian_match_finite_differences(mlirl, l2: float) -> None:
    phi, states, actions = _tiny_problem(1)
    counts = mlirl.action_counts(states, actions, 5, 4)
    w = np.random.default_rng(2).normal(size=3)
    _, grad, hessian = mlirl.log_likelihood(w, counts, phi, l2)
    h = 1e-5
    fd_grad = np.empty(3)
    fd_hessian = np.empty((3, 3))
    for k in range(3):
        step = np.zeros(3)
        step[k] = h
        plus = mlirl.log_likelihood(w + step, counts, phi, l2)
        minus = mlirl.log_likelihood(w - step, counts, phi, l2)
        fd_grad[k] = (plus[0] - minus[0]) / (2 * h)
        fd_hessian[:, k] = (plus[1] - minus[1]) / (2 * h)
    np.testing.assert_allclose(grad, fd_grad, rtol=1e-7, atol=1e-7)
    np.testing.assert_allclose(hessian, fd_hessian, rtol=1e-6, atol=1e-6)
    np.testing.assert_allclose(hessian, hessian.T, atol=1e-12)


def test_newton_fit_reaches_the_global_maximum(mlirl) -> None:
    phi, states, actions = _tiny_problem(3)
    counts = mlirl.action_counts(states, actions, 5, 4)
    config = mlirl.MLIRLConfig(l2=0.1)
    w, trace = mlirl.fit_weights(counts, phi, config)
    value, grad, _ = mlirl.log_likelihood(w, counts, phi, config.l2)
    assert np.linalg.norm(grad) < 1e-6
    assert trace[-1] == pytest.approx(value) and np.all(np.diff(trace) >= 0)
    rng = np.random.default_rng(4)
    for _ in range(50):  # concave: no nearby point is higher
        other = w + 0.1 * rng.normal(size=3)
        assert mlirl.log_likelihood(other, counts, phi, config.l2)[0] < value


def _shared_beta_demos(mdp: TabularMDP, beta: float, steps: int, seed: int) -> Demonstrations:
    """Four experts, all ``pi(a|s) ∝ exp(beta R(s, a))``, in uniformly drawn states."""
    rng = np.random.default_rng(seed)
    states = rng.integers(mdp.n_states, size=(4, steps // 4, 1))
    logits = beta * mdp.expected_reward[states]  # U[i, n, t, a]
    probs = np.exp(logits - logits.max(axis=-1, keepdims=True))
    probs /= probs.sum(axis=-1, keepdims=True)
    actions = (rng.random(states.shape)[..., None] > probs.cumsum(axis=-1)).sum(axis=-1)
    return Demonstrations(
        states=states, actions=np.minimum(actions, 3), expert_features=np.zeros((256, 5))
    )


@pytest.mark.parametrize("layout", [20, 140])
def test_recovers_the_true_reward_from_rational_experts(mlirl, layout: int) -> None:
    # Measured over 30 data seeds with 4000 steps: reward correlation >= 0.989 and
    # ||w[:8]|| / (beta ||theta_true[:8]||) in [0.93, 1.11] on both layouts.
    mdp = make_mdp(layout)
    beta = 5.0
    demos = _shared_beta_demos(mdp, beta, steps=4000, seed=layout)
    estimate = mlirl.SharedBetaMLIRL().fit(mdp, demos, rng=np.random.default_rng(0))
    assert np.corrcoef(estimate.reward, mdp.reward)[0, 1] >= 0.98
    # The intercept feature is constant across actions, so only the first 8 weights
    # (and their scale, beta * theta) are identified.
    w = estimate.params["w"]
    ratio = np.linalg.norm(w[:8]) / (beta * np.linalg.norm(mdp.theta_true[:8]))
    assert 0.85 <= ratio <= 1.15
    assert abs(w[8]) < 1e-8


def test_random_experts_give_a_small_beta(mlirl) -> None:
    mdp = make_mdp(20)
    demos = _shared_beta_demos(mdp, beta=0.0, steps=4000, seed=1)
    estimate = mlirl.SharedBetaMLIRL().fit(mdp, demos, rng=np.random.default_rng(0))
    informed = _shared_beta_demos(mdp, beta=5.0, steps=4000, seed=1)
    informed_beta = mlirl.SharedBetaMLIRL().fit(mdp, informed, rng=np.random.default_rng(0))
    assert estimate.params["beta"] < 0.1 * informed_beta.params["beta"]


def test_fit_contract_and_no_randomness(mlirl) -> None:
    mdp = make_mdp(140)
    demos = _shared_beta_demos(mdp, beta=2.0, steps=400, seed=3)
    rng = np.random.default_rng(5)
    before = rng.bit_generator.state
    estimate = mlirl.SharedBetaMLIRL().fit(mdp, demos, rng=rng)
    assert rng.bit_generator.state == before
    assert np.linalg.norm(estimate.theta) == pytest.approx(1.0)
    np.testing.assert_allclose(estimate.theta * estimate.params["beta"], estimate.params["w"])
    np.testing.assert_allclose(estimate.reward, mdp.features @ estimate.theta)
    assert estimate.n_updates == len(estimate.objective) >= 1


def test_separable_data_stay_finite(mlirl) -> None:
    mdp = make_mdp(140)
    states = np.arange(256).reshape(4, 64, 1)
    best = mdp.expected_reward.argmax(axis=1)[states]  # deterministic, perfectly rational
    demos = Demonstrations(states=states, actions=best, expert_features=np.zeros((256, 5)))
    estimate = mlirl.SharedBetaMLIRL().fit(mdp, demos, rng=np.random.default_rng(0))
    assert np.isfinite(estimate.params["beta"])
    assert np.corrcoef(estimate.reward, mdp.reward)[0, 1] > 0.95  # measured 0.987


@pytest.mark.parametrize(
    ("field", "value", "message"),
    [
        ("l2", -1.0, "l2 must be >= 0"),
        ("max_iter", 0, "max_iter must be at least 1"),
        ("tol", 0.0, "tol must be > 0"),
    ],
)
def test_config_rejects_bad_settings(mlirl, field: str, value: float, message: str) -> None:
    with pytest.raises(ValueError, match=message):
        mlirl.MLIRLConfig(**{field: value})
