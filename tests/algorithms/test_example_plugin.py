"""The example plugin ``examples/irl-bench-projection``: really installed, found through its
entry point, and correct as an estimator."""

from __future__ import annotations

import importlib
import importlib.metadata
import json
import shutil
import sys
import textwrap
from pathlib import Path

import numpy as np
import pytest

from irl_bench import make_mdp
from irl_bench.demos.dataset import Demonstrations
from irl_bench.mdp import TabularMDP

EXAMPLE = Path(__file__).resolve().parents[2] / "examples" / "irl-bench-projection"
PLUGIN_NAME = "projection-irl"


# ------------------------------------------------------------- installed package


@pytest.fixture(scope="module")
def site(tmp_path_factory, install_offline) -> Path:
    """The plugin pip-installed (offline, no dependencies) into a fresh directory."""
    root = tmp_path_factory.mktemp("plugin")
    source = root / "source"  # a copy: building writes build/ and *.egg-info in place
    shutil.copytree(EXAMPLE, source, ignore=shutil.ignore_patterns("build", "*.egg-info"))
    return install_offline(source, root / "site")


@pytest.mark.slow
def test_installed_plugin_resolves_through_entry_point_and_fits(run_python, site: Path) -> None:
    code = textwrap.dedent(
        """
        import json, sys
        import numpy as np
        from irl_bench import make_mdp
        from irl_bench.algorithms import available, get
        from irl_bench.demos.dataset import Demonstrations

        assert "irl_bench_projection" not in sys.modules
        cls = get("projection-irl")
        module = sys.modules[cls.__module__]
        mdp = make_mdp("Grid16-seed20")
        rng = np.random.default_rng(0)
        states = rng.integers(256, size=(4, 5, 20))
        actions = rng.integers(4, size=(4, 5, 20))
        demos = Demonstrations(states=states, actions=actions, expert_features=np.zeros((256, 5)))
        estimate = cls().fit(mdp, demos, rng=np.random.default_rng(1))
        print(json.dumps({
            "module": cls.__module__, "file": module.__file__, "name": cls.name,
            "config": type(cls().config).__name__, "listed": available().get("projection-irl"),
            "shape": list(estimate.reward.shape),
            "finite": bool(np.all(np.isfinite(estimate.reward))),
            "n_updates": estimate.n_updates,
        }))
        """
    )
    result = run_python(site, "-c", code)
    assert result.returncode == 0, result.stderr
    report = json.loads(result.stdout)
    assert report["module"].startswith("irl_bench_projection")
    assert Path(report["file"]).is_relative_to(site)  # the installed copy, not the source
    assert report["name"] == PLUGIN_NAME and report["config"] == "ProjectionConfig"
    assert report["listed"].startswith("plugin: feature-expectation matching")
    assert report["shape"] == [256] and report["finite"] and report["n_updates"] >= 1


@pytest.mark.slow  # over a second: the default suite stays under 90 s
def test_list_command_shows_the_plugin(run_python, site: Path) -> None:
    result = run_python(site, "-m", "irl_bench", "list")
    assert result.returncode == 0, result.stderr
    lines = [line.split(None, 1) for line in result.stdout.splitlines() if line.strip()]
    rows = {parts[0]: parts[1] for parts in lines if len(parts) == 2}
    assert rows.get(PLUGIN_NAME, "").startswith("plugin: feature-expectation"), result.stdout
    assert "meirl-em" in rows and "random-theta" in rows


@pytest.mark.slow  # over a second: the default suite stays under 90 s
def test_plugin_is_unknown_without_the_installation(run_python) -> None:
    if any(
        e.name == PLUGIN_NAME for e in importlib.metadata.entry_points(group="irl_bench.algorithms")
    ):
        pytest.skip("the example plugin is installed in this environment")
    code = (
        "from irl_bench.algorithms import UnknownAlgorithmError, get\n"
        "try:\n    get('projection-irl')\nexcept UnknownAlgorithmError as e:\n    print(e)\n"
    )
    result = run_python(None, "-c", code)
    assert result.returncode == 0, result.stderr
    assert result.stdout.startswith("unknown algorithm 'projection-irl'")


# ------------------------------------------------------------- the estimator itself


@pytest.fixture(scope="module")
def projection():
    """The plugin module imported from its source directory."""
    with pytest.MonkeyPatch.context() as patch:
        patch.syspath_prepend(str(EXAMPLE))
        module = importlib.import_module("irl_bench_projection")
        yield module
    for name in [name for name in sys.modules if name.startswith("irl_bench_projection")]:
        del sys.modules[name]


def _random_mdp(seed: int) -> TabularMDP:
    rng = np.random.default_rng(seed)
    return TabularMDP(
        transition=rng.dirichlet(np.ones(5), size=(5, 3)),
        features=rng.normal(size=(5, 2)),
        theta_true=np.array([1.0, -1.0]),
        initial=np.full(5, 0.2),
        gamma=0.8,
    )


def test_feature_expectations_equal_a_step_by_step_reference(projection) -> None:
    mdp = _random_mdp(0)
    policy = np.array([0, 2, 1, 1, 0])
    start = np.array([0.5, 0.0, 0.25, 0.25, 0.0])
    expected = np.zeros(2)
    for s0 in range(5):  # enumerate every path of 3 steps
        for s1 in range(5):
            for s2 in range(5):
                p = (
                    start[s0]
                    * mdp.transition[s0, policy[s0], s1]
                    * mdp.transition[s1, policy[s1], s2]
                )
                psi = mdp.features
                expected += p * (psi[s0] + 0.8 * psi[s1] + 0.64 * psi[s2])
    got = projection.feature_expectations(mdp, policy, start, horizon=3)
    np.testing.assert_allclose(got, expected, rtol=1e-12)


def test_expert_feature_expectations_average_the_discounted_sums(projection) -> None:
    states = np.array([[[0, 1, 2], [3, 3, 4]]])  # one expert, two trajectories
    demos = Demonstrations(
        states=states, actions=np.zeros_like(states), expert_features=np.zeros((5, 1))
    )
    features = np.arange(10.0).reshape(5, 2)
    mu = projection.expert_feature_expectations(demos, features, gamma=0.5)
    by_hand = (
        features[0]
        + 0.5 * features[1]
        + 0.25 * features[2]
        + features[3]
        + 0.5 * features[3]
        + 0.25 * features[4]
    ) / 2
    np.testing.assert_allclose(mu, by_hand)
    np.testing.assert_allclose(projection.start_distribution(demos, 5), [0.5, 0, 0, 0.5, 0])


@pytest.mark.parametrize("layout", [20, 140])
@pytest.mark.slow  # over a second: the default suite stays under 90 s
def test_recovers_the_policy_of_optimal_experts(projection, layout: int) -> None:
    # Measured (100 trajectories of each of the 4 experts): t falls from 4.7 (layout 20)
    # and 3.1 (140) to 0.008 and 0.014; normalised return of the greedy policy 0.999 on both.
    from irl_bench.experts.sampling import generate_demonstrations
    from irl_bench.planning import expected_return, greedy_policy, value_iteration

    mdp = make_mdp(layout)
    demos = generate_demonstrations(mdp, "optimal", n=100, rng=np.random.default_rng(0))
    estimate = projection.ProjectionIRL().fit(mdp, demos, rng=np.random.default_rng(0))
    distances = -estimate.objective
    assert np.all(np.diff(distances) <= 1e-12)  # t never increases
    assert distances[-1] < 0.02 * distances[0]
    sparse = mdp.sparse_transition
    ours, best = (
        greedy_policy(value_iteration(sparse, r, mdp.gamma)[0])
        for r in (estimate.reward, mdp.reward)
    )
    uniform = np.full((256, 4), 0.25)
    value, top, floor = (
        expected_return(sparse, mdp.reward, pi, mdp.horizon, mdp.initial)
        for pi in (ours, best, uniform)
    )
    assert (value - floor) / (top - floor) >= 0.99


def test_fit_contract_and_no_randomness(projection) -> None:
    mdp = make_mdp(140)
    rng = np.random.default_rng(3)
    states = rng.integers(256, size=(4, 5, 20))
    demos = Demonstrations(
        states=states, actions=np.zeros_like(states), expert_features=np.zeros((256, 5))
    )
    before = rng.bit_generator.state
    estimate = projection.ProjectionIRL().fit(mdp, demos, rng=rng)
    assert rng.bit_generator.state == before
    np.testing.assert_allclose(estimate.reward, mdp.features @ estimate.theta)
    assert estimate.n_updates == len(estimate.objective) - 1 >= 1
    assert estimate.params["t"] == pytest.approx(-estimate.objective[-1])


@pytest.mark.parametrize(
    ("field", "value", "message"),
    [("eps", 0.0, "eps must be > 0"), ("max_iter", 0, "max_iter must be at least 1")],
)
def test_config_rejects_bad_settings(projection, field: str, value: float, message: str) -> None:
    with pytest.raises(ValueError, match=message):
        projection.ProjectionConfig(**{field: value})
