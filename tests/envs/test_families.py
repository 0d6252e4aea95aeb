"""Environment families (docs/protocol.md section 11): every registered id passes the
checkers, the builders match independent references, names and parameters resolve,
bad input is refused with the file and key named, and large models stay sparse."""

from __future__ import annotations

import subprocess
import sys
import warnings
from pathlib import Path

import gymnasium
import numpy as np
import pytest
from gymnasium.utils.env_checker import check_env as gymnasium_check_env
from stable_baselines3.common.env_checker import check_env as sb3_check_env

import irl_bench  # noqa: F401  registers the ids
from irl_bench import MDPError, TabularMDP, make_mdp
from irl_bench.algorithms import get
from irl_bench.demos.dataset import DemonstrationError
from irl_bench.envs import env_sizes
from irl_bench.envs.families import OBJECT_WORLD_OFFSETS, garnet
from irl_bench.envs.families.grid import grid_sparse_transition, grid_transition
from irl_bench.envs.gym_env import TabularEnv, registered_ids
from irl_bench.envs.registry import SuiteError, load_suite_file, parse_name, suites
from irl_bench.evaluation import Evaluator, arrival_distribution
from irl_bench.experts.sampling import ExpertConfig, generate_demonstrations
from irl_bench.limits import MEASURED_SIZES, EnvSizes, estimate_run
from irl_bench.mdp import sparsify

FAMILIES = ["Grid8", "Grid16", "Grid32", "Grid64", "ObjectWorld", "Garnet"]
OTHER_IDS = [i for i in registered_ids() if not i.startswith("irl_bench/Grid16")]


def test_every_family_is_registered_with_seeded_and_parametrised_ids() -> None:
    assert set(FAMILIES) <= set(suites())
    for family in FAMILIES:
        suite = suites()[family]
        ids = registered_ids(family)
        assert ids == [suite.seed_id(s) for s in suite.seeds] + [suite.gym_id], family
        assert len(suite.seeds) >= 3


@pytest.mark.parametrize("env_id", OTHER_IDS)
def test_gymnasium_and_sb3_checkers_pass_on_every_family_id(env_id: str) -> None:
    # Made outside the strict block: gymnasium.make says "out of date" for an id with a
    # newer version (ObjectWorld-v0 since v1), which is not a checker's warning.
    envs = [gymnasium.make(env_id, render_mode=mode) for mode in (None, "ansi", "rgb_array")]
    with warnings.catch_warnings():
        warnings.simplefilter("error")  # a checker's warning is a failure here
        gymnasium_check_env(envs[0].unwrapped)
        sb3_check_env(gymnasium.make(envs[0].spec))
        for env in envs[1:]:
            gymnasium_check_env(env.unwrapped)


@pytest.mark.parametrize("family", ["Garnet", "ObjectWorld", "Grid8"])
def test_renders_show_the_agent_and_every_state(family: str) -> None:
    env = gymnasium.make(f"irl_bench/{family}-v0", render_mode="ansi")
    state, _ = env.reset(seed=1)
    mdp = env.unwrapped.mdp
    text = env.render()
    assert f"state {state}" in text and f"[{mdp.reward[state]:+.2f}]" in text
    assert text.count("[") == 1 and len(text.split()) >= mdp.n_states
    frame = gymnasium.make(f"irl_bench/{family}-v0", render_mode="rgb_array")
    frame.reset(seed=1)
    picture = frame.render()
    assert picture.dtype == np.uint8 and picture.ndim == 3
    # one 16-pixel cell per state, rounded up to a rectangle
    assert picture.shape[0] * picture.shape[1] >= mdp.n_states * 16 * 16


def test_parametrised_id_takes_the_seed_and_family_parameters() -> None:
    env = gymnasium.make("irl_bench/Garnet-v0", layout_seed=3, n_states=64, branching=2)
    mdp = env.unwrapped.mdp
    assert mdp is make_mdp("Garnet[n_states=64,branching=2]-seed3")
    assert mdp.name == "Garnet[branching=2,n_states=64]-seed3" and mdp.n_states == 64
    assert make_mdp(mdp.name) is mdp  # the canonical name reads back
    assert make_mdp("Garnet-seed3", n_states=64, branching=2) is mdp
    with pytest.raises(MDPError, match="n_states must lie in"):
        gymnasium.make("irl_bench/Garnet-v0", layout_seed=3, n_states=1)
    with pytest.raises(MDPError, match="unknown parameter 'n_state'.*did you mean 'n_states'"):
        gymnasium.make("irl_bench/Garnet-v0", layout_seed=3, n_state=64)


# --------------------------------------------------------------------------- grids


@pytest.mark.parametrize("side", [2, 3, 8, 16])
def test_sparse_grid_builder_equals_the_dense_tensor_exactly(side: int) -> None:
    sparse = grid_sparse_transition(side, side, 0.05)
    reference = sparsify(grid_transition(side, side, 0.05))
    np.testing.assert_array_equal(sparse.successors, reference.successors)
    np.testing.assert_array_equal(sparse.probs, reference.probs)


def test_grid64_is_sparse_and_matches_the_grid_formula() -> None:
    mdp = make_mdp("Grid64-seed0")
    assert not mdp.has_dense_transition and mdp.n_states == 4096 and mdp.grid_shape == (64, 64)
    # interior cell: the intended move 0.95 + 0.05 / 4, each other move 0.0125
    s = 64 * 10 + 20
    for a, (dr, dc) in enumerate(((-1, 0), (0, 1), (1, 0), (0, -1))):
        target = 64 * (10 + dr) + 20 + dc
        p = mdp.step_probability(np.array(s), np.array(a), np.array(target))
        assert p == pytest.approx(0.9625, abs=1e-15)
    assert mdp.step_probability(np.array(s), np.array(0), np.array(s)) == 0.0
    # the RBF width of the suite file scales Grid16's with the side
    assert suites()["Grid64"].params["rbf_width"] == pytest.approx(0.1 * (16 / 64) ** 2)
    assert mdp.features.shape == (4096, 9) and np.all(mdp.features[:, 8] == -1.0)


def test_sparse_and_dense_forms_of_one_model_agree() -> None:
    dense = make_mdp("Grid16-seed140")
    sparse = TabularMDP(
        transition=dense.sparse_transition,  # type: ignore[arg-type]
        features=dense.features,
        theta_true=dense.theta_true,
        initial=dense.initial,
        grid_shape=(16, 16),
    )
    assert dense.has_dense_transition and not sparse.has_dense_transition
    np.testing.assert_allclose(sparse.expected_features, dense.expected_features, atol=1e-15)
    np.testing.assert_allclose(sparse.expected_reward, dense.expected_reward, atol=1e-14)
    np.testing.assert_allclose(arrival_distribution(sparse), arrival_distribution(dense), 1e-14)
    rng = np.random.default_rng(0)
    s, a, t = rng.integers(256, size=500), rng.integers(4, size=500), rng.integers(256, size=500)
    np.testing.assert_array_equal(sparse.step_probability(s, a, t), dense.transition[s, a, t])
    assert "_transition_dense" not in sparse.__dict__
    np.testing.assert_array_equal(sparse.transition, dense.transition)  # built on demand


# --------------------------------------------------------------------------- ObjectWorld


def _object_world_reference(mdp: TabularMDP) -> tuple[np.ndarray, np.ndarray]:
    """Reward and continuous features by brute force over the objects, cell by cell."""
    size = mdp.grid_shape[0]
    cells, inner, outer = (mdp.info[k] for k in ("object_cells", "inner_colours", "outer_colours"))
    reward = np.zeros(size * size)
    features = np.zeros((size * size, 4))
    for s in range(size * size):
        r, c = divmod(s, size)
        nearest = {("in", 0): np.inf, ("in", 1): np.inf, ("out", 0): np.inf, ("out", 1): np.inf}
        for cell, ci, co in zip(cells, inner, outer, strict=True):
            d = float(np.hypot(r - cell // size, c - cell % size))
            nearest["in", ci] = min(nearest["in", ci], d)
            nearest["out", co] = min(nearest["out", co], d)
        features[s] = [nearest["in", 0], nearest["in", 1], nearest["out", 0], nearest["out", 1]]
        if nearest["out", 0] <= 3 and nearest["out", 1] <= 2:
            reward[s] = 1.0
        elif nearest["out", 0] <= 3:
            reward[s] = -1.0
    return reward, features


@pytest.mark.parametrize("seed", [0, 3])
def test_object_world_reward_and_features_match_a_brute_force_reference(seed: int) -> None:
    mdp = make_mdp(f"ObjectWorld-seed{seed}")
    assert mdp.n_states == 1024 and mdp.n_actions == 5 and mdp.theta_true is None
    assert len(mdp.info["object_cells"]) == 51 and len(set(mdp.info["object_cells"])) == 51
    reward, features = _object_world_reference(mdp)
    np.testing.assert_array_equal(mdp.reward, reward)
    np.testing.assert_allclose(mdp.features, features, rtol=0, atol=1e-12)
    assert {-1.0, 0.0, 1.0} == set(np.unique(mdp.reward))
    # the reward is not linear in the features: least squares leaves a clear residual
    design = np.column_stack([mdp.features, np.ones(1024)])
    fit, *_ = np.linalg.lstsq(design, mdp.reward, rcond=None)
    assert np.abs(design @ fit - mdp.reward).max() > 0.5


def test_object_world_discrete_features_are_distance_thresholds() -> None:
    cont = make_mdp("ObjectWorld-seed1")
    disc = make_mdp("ObjectWorld[features=discrete]-seed1")
    np.testing.assert_array_equal(disc.reward, cont.reward)
    assert disc.features.shape == (1024, 2 * 2 * 32)
    within = disc.features.reshape(1024, 2, 2, 32)  # [s, inner/outer, colour, d - 1]
    distance = cont.features.reshape(1024, 2, 2)
    for d in (1, 2, 5, 32):
        np.testing.assert_array_equal(within[..., d - 1], (distance <= d).astype(float))


def test_object_world_moves_slip_uniformly_over_five_actions() -> None:
    mdp = make_mdp("ObjectWorld-seed0")
    s = 32 * 5 + 7  # interior
    for a, (dr, dc) in enumerate(OBJECT_WORLD_OFFSETS):
        target = 32 * (5 + dr) + 7 + dc
        p = mdp.step_probability(np.array(s), np.array(a), np.array(target))
        assert p == pytest.approx(0.7 + 0.3 / 5, abs=1e-15)
        other = 32 * 5 + 7 if (dr, dc) != (0, 0) else 32 * 4 + 7
        q = mdp.step_probability(np.array(s), np.array(a), np.array(other))
        assert q == pytest.approx(0.3 / 5, abs=1e-15)


def test_true_theta_gives_the_true_reward_when_theta_true_is_none() -> None:
    mdp = make_mdp("ObjectWorld-seed2")
    demos = generate_demonstrations(mdp, n=2, horizon=5, rng=np.random.default_rng(0))
    estimate = get("true-theta")().fit(mdp, demos, rng=np.random.default_rng(0))
    assert estimate.theta is None
    np.testing.assert_array_equal(estimate.reward, mdp.reward)
    metrics = Evaluator(mdp, np.arange(10)).evaluate(estimate.reward)
    assert metrics["regret"][0] == 0.0 and metrics["epic"][0] == 0.0


# --------------------------------------------------------------------------- Garnet


@pytest.mark.parametrize(("n_states", "branching"), [(64, 1), (100, 3), (300, 5)])
def test_garnet_rows_have_b_successors_and_sparse_linear_rewards(
    n_states: int, branching: int
) -> None:
    mdp = make_mdp(f"Garnet[n_states={n_states},branching={branching}]-seed4")
    dense = mdp.transition  # small enough to read whole
    assert dense.shape == (n_states, 4, n_states)
    np.testing.assert_array_equal((dense > 0).sum(axis=2), branching)
    np.testing.assert_allclose(dense.sum(axis=2), 1.0, atol=1e-12)
    np.testing.assert_array_equal(mdp.features.sum(axis=1), 3.0)
    assert set(np.unique(mdp.features)) == {0.0, 1.0}
    np.testing.assert_array_equal(mdp.reward, mdp.features @ mdp.theta_true)
    assert np.all(np.abs(mdp.theta_true) <= 1.0)
    assert mdp.coordinates.shape == (n_states, 2)
    assert mdp.coordinates.min() >= 0.0 and mdp.coordinates.max() <= 15.0


def test_garnet_layouts_are_fixed_by_the_seed() -> None:
    a, b = make_mdp("Garnet-seed1"), make_mdp("Garnet-seed2")
    again = parse_name("Garnet-seed1").suite.load_builder()(
        seed=1, name="x", family="Garnet", **suites()["Garnet"].params
    )
    np.testing.assert_array_equal(again.sparse_transition.probs, a.sparse_transition.probs)
    np.testing.assert_array_equal(again.features, a.features)
    assert not np.array_equal(a.features, b.features)


# --------------------------------------------------------------------------- experts


@pytest.mark.parametrize("env", ["Garnet-seed0", "ObjectWorld-seed0", "Grid8-seed1"])
def test_state_dependent_experts_on_every_family(env: str) -> None:
    mdp = make_mdp(env)
    config = ExpertConfig(omega=0.05, mu0=-0.5, sigma2=0.2)
    eta = config.expert_features(mdp)
    u = mdp.state_coordinates
    centres = np.array(config.centres)
    reference = np.exp(-0.05 * ((u[:, None, :] - centres[None]) ** 2).sum(axis=2))
    np.testing.assert_allclose(eta[:, :4], reference, rtol=1e-15)
    np.testing.assert_array_equal(eta[:, 4], -0.5)
    demos = generate_demonstrations(
        mdp, n=5, horizon=8, rng=np.random.default_rng(1), experts=config
    )
    demos.check_compatible(mdp)  # every step is a possible transition
    assert demos.env_id == f"irl_bench/{env}-v0"


def test_grid_coordinates_scale_the_corners_to_the_grid_size() -> None:
    for side in (8, 16, 64):
        mdp = make_mdp(f"Grid{side}-seed{0 if side != 16 else 140}")
        corners = mdp.state_coordinates[[0, side * side - 1]]
        np.testing.assert_array_equal(corners, [[0.0, 0.0], [15.0, 15.0]])
    grid16 = make_mdp("Grid16-seed140")
    row, col = np.divmod(np.arange(256), 16)
    np.testing.assert_array_equal(grid16.state_coordinates, np.stack([row, col], 1))


def test_demos_of_one_family_are_refused_on_another() -> None:
    garnet = make_mdp("Garnet[n_states=64]-seed0")
    demos = generate_demonstrations(garnet, n=3, horizon=4, rng=np.random.default_rng(0))
    assert demos.env_id == "Garnet[n_states=64]-seed0"
    demos.check_compatible(garnet)
    with pytest.raises(DemonstrationError, match="family Garnet.*Grid8"):
        demos.check_compatible(make_mdp("Grid8-seed0"))
    with pytest.raises(
        DemonstrationError, match=r"layout seed 0.*pass --env Garnet\[n_states=64\]-seed0 "
    ):
        demos.check_compatible(make_mdp("Garnet[n_states=64]-seed1"))
    with pytest.raises(DemonstrationError, match="other family parameters"):
        demos.check_compatible(make_mdp("Garnet[n_states=64,branching=2]-seed0"))


# --------------------------------------------------------------------------- scale


@pytest.mark.slow  # over a second: the default suite stays under 90 s
def test_fit_and_evaluation_on_4096_states_never_build_the_dense_tensor() -> None:
    for env in ("Grid64-seed1", "Garnet[n_states=4096]-seed1"):
        mdp = make_mdp(env)
        demos = generate_demonstrations(mdp, n=10, horizon=10, rng=np.random.default_rng(0))
        demos.check_compatible(mdp)
        rewards = []
        for algo in ("meirl-det", "mce-irl", "true-theta"):
            fit = get(algo)().fit(mdp, demos, rng=np.random.default_rng(1))
            rewards.append(fit.reward)
        metrics = Evaluator(mdp, np.arange(20)).evaluate(np.array(rewards))
        assert metrics["regret"][2] == 0.0
        assert "_transition_dense" not in mdp.__dict__, env


# --------------------------------------------------------------------------- bad input


@pytest.mark.parametrize(
    ("name", "message"),
    [
        ("Granet-seed1", "did you mean family 'Garnet'"),
        ("Garnet[n_states=1]-seed1", "n_states must lie in"),
        ("Garnet[n_states=abc]-seed1", "n_states must be a int"),
        ("Garnet[colour=2]-seed1", "unknown parameter 'colour'"),
        ("Garnet[n_states]-seed1", "key=value"),
        ("ObjectWorld[slip=1.5]-seed1", "slip must lie in"),
        ("ObjectWorld[features=fuzzy]-seed1", "features must be 'continuous' or 'discrete'"),
        ("Garnet-seed99999999999", r"\[0, 2\*\*32\)"),
        ("irl_bench/Garnet-seed1-v7", "Garnet is irl_bench/...-v0"),
        ("Grid64[rows=100000]-seed0", "rows must lie in"),
    ],
)
def test_bad_names_are_refused_with_a_clear_message(name: str, message: str) -> None:
    with pytest.raises(MDPError, match=message):
        make_mdp(name)


def _suite_file(tmp_path: Path, text: str) -> Path:
    path = tmp_path / "bad.toml"
    path.write_text(text, encoding="utf-8")
    return path


GOOD = """
[suite]
name = "Tiny"
builder = "irl_bench.envs.families:garnet"
seeds = [1]
[params]
n_states = 10
n_actions = 2
branching = 2
n_features = 3
active_features = 1
horizon = 5
gamma = 0.9
"""


@pytest.mark.parametrize(
    "builder",
    [
        "irl_bench.envs.families:garnet",
        "irl_bench.envs.families.garnet:garnet",
        "irl_bench.families:garnet",  # the spelling of wave 2's suite files
        "irl_bench.families.garnet:garnet",
    ],
)
def test_builder_spellings_new_and_old_load_the_same_builder(tmp_path: Path, builder: str) -> None:
    path = _suite_file(tmp_path, GOOD.replace("irl_bench.envs.families:garnet", builder))
    suite = load_suite_file(path)
    assert suite.load_builder() is garnet
    assert suite.build(1).n_states == 10


def test_a_run_is_priced_at_its_environments_sizes() -> None:
    """limits prices a request by the states, actions and features of its own family."""
    assert env_sizes("Grid16-seed140") == EnvSizes(256, 4, 9) == MEASURED_SIZES
    assert env_sizes("Grid64-seed0") == EnvSizes(4096, 4, 9)
    assert env_sizes("ObjectWorld-seed0") == EnvSizes(1024, 5, 4)
    assert env_sizes("Garnet[n_states=256,n_features=12]-seed0") == EnvSizes(256, 4, 12)
    assert env_sizes("Nope-seed1") is None  # building it reports why
    run = {"n_demos": 100, "horizon": 20, "trials": 2, "n_estimators": 3}
    grid8, grid16, grid64 = (
        estimate_run(**run, sizes=env_sizes(f"Grid{side}-seed0")) for side in (8, 16, 64)
    )
    assert grid8.bytes < grid16.bytes < grid64.bytes
    assert estimate_run(**run).bytes == grid16.bytes  # unknown: priced as measured


@pytest.mark.parametrize(
    ("change", "message"),
    [
        (("[suite]", "[suite\n"), "not valid TOML"),
        (('builder = "irl_bench.envs.families:garnet"', ""), r"\[suite\] builder must be"),
        (('builder = "irl_bench.envs.families:garnet"', 'builder = "no.such:thing"'), "cannot be"),
        (('builder = "irl_bench.envs.families:garnet"', 'builder = "garnet"'), "module:function"),
        (('name = "Tiny"', 'name = "Tiny"\ncolour = 1'), r"unknown key \[suite\] colour"),
        (("n_features = 3", "n_feature = 3"), r"\[params\] n_feature is not a parameter"),
        (("gamma = 0.9", ""), r"\[params\] misses gamma"),
        (("seeds = [1]", "seeds = [-1]"), r"\[suite\] seeds must be"),
        (('name = "Tiny"', 'name = "Tiny-seed"'), r"\[suite\] name"),
        (("[params]", "[parameters]"), r"unknown table \[parameters\]"),
    ],
)
def test_malformed_suite_files_name_the_file_and_key(
    tmp_path: Path, change: tuple[str, str], message: str
) -> None:
    assert load_suite_file(_suite_file(tmp_path, GOOD)).name == "Tiny"
    path = _suite_file(tmp_path, GOOD.replace(*change))
    with pytest.raises(SuiteError, match=message) as error:
        load_suite_file(path)
    assert str(path) in str(error.value)


def _cli(*args: str) -> subprocess.CompletedProcess[str]:
    return subprocess.run(
        [sys.executable, "-m", "irl_bench", *args], capture_output=True, text=True, timeout=300
    )


@pytest.mark.slow
def test_cli_refuses_bad_environments_with_exit_2_and_one_line(tmp_path: Path) -> None:
    out = tmp_path / "rows.csv"
    for env, message in [
        ("Garnet[n_states=0]-seed1", "n_states must lie in"),
        ("Granet-seed1", "did you mean"),
        ("ObjectWorld[size=x]-seed0", "size must be a int"),
    ]:
        done = _cli("run", "--algo", "meirl-det", "--env", env, "--results", str(out))
        assert done.returncode == 2, done.stderr
        assert message in done.stderr and "Traceback" not in done.stderr
        assert len(done.stderr.strip().splitlines()) == 1
    assert not out.exists()
    listed = _cli("list")
    assert listed.returncode == 0
    for family in FAMILIES:
        assert f"irl_bench/{family}-v0" in listed.stdout


@pytest.mark.slow  # over a second: the default suite stays under 90 s
def test_cli_runs_a_non_grid_family(tmp_path: Path) -> None:
    out = tmp_path / "rows.csv"
    done = _cli(
        "run", "--algo", "meirl-det", "--env", "Garnet-seed1", "--n", "5", "--trials", "1",
        "--results", str(out),
    )  # fmt: skip
    assert done.returncode == 0, done.stderr
    assert "irl_bench/Garnet-seed1-v0" in out.read_text(encoding="utf-8")


def test_tabular_env_takes_a_model_or_a_suite() -> None:
    mdp = make_mdp("Garnet-seed2")
    assert TabularEnv(mdp=mdp).mdp is mdp
    assert TabularEnv(suite="Garnet", layout_seed=2).mdp is mdp
    with pytest.raises(MDPError, match="needs exactly one"):
        TabularEnv()
    with pytest.raises(MDPError, match="unknown environment family 'Nope'"):
        TabularEnv(suite="Nope", layout_seed=1)
    with pytest.raises(MDPError, match="needs a grid model"):
        irl_bench.envs.gym_env.GridWorldEnv(mdp=mdp)


# --------------------------------------------------------------------------- protocols


@pytest.mark.parametrize(
    ("name", "family", "cells"), [("objectworld", "ObjectWorld-v1", 60), ("garnet", "Garnet", 60)]
)
def test_family_protocols_expand_and_validate(name: str, family: str, cells: int) -> None:
    from irl_bench.algorithms.registry import BUILTINS
    from irl_bench.experiment.protocol import load_protocol
    from irl_bench.experiment.sweep import validate_protocol

    protocol = load_protocol(name)
    validate_protocol(protocol)
    assert len(protocol.cells()) == cells
    baselines = {"true-theta", "random-theta"}  # the runner adds them to every cell
    # Every built-in algorithm fitted on the model (issue 20: birl on ObjectWorld too).  The
    # interactive ones have their own protocol, digiovanni2020-interactive.
    interactive = {"airl", "gail"}
    assert set(protocol.algos) == set(BUILTINS) - baselines - interactive
    assert len(protocol.seeds) >= 10 and protocol.trials >= 5  # issues 19 and 20
    assert {make_mdp(protocol.env.format(seed=s)).family for s in protocol.seeds} == {family}


@pytest.mark.slow  # seconds of CPU: the default suite stays under 90 s
def test_demos_plot_on_a_non_grid_family_is_refused_before_writing(tmp_path: Path) -> None:
    out = tmp_path / "g.npz"
    done = _cli(
        "demos", "--env", "Garnet-seed0", "--n", "3", "--out", str(out),
        "--plot", str(tmp_path / "figs"),
    )  # fmt: skip
    assert done.returncode == 2 and "is not a grid" in done.stderr
    assert not out.exists()
    done = _cli("demos", "--env", "ObjectWorld-seed1", "--n", "3", "--out", str(out))
    assert done.returncode == 0, done.stderr
    assert "irl_bench/ObjectWorld-seed1-v0" in done.stdout and out.exists()


@pytest.mark.parametrize("env", ["Grid16-seed140", "ObjectWorld-seed0", "Grid64-seed2"])
def test_models_pickle_in_the_form_they_were_given(env: str) -> None:
    import pickle

    mdp = make_mdp(env)
    if mdp.n_states <= 1024:  # (Grid64's dense tensor would be 512 MB)
        mdp.transition  # noqa: B018 - builds (and caches) the dense tensor of a sparse model
    copy = pickle.loads(pickle.dumps(mdp))
    assert copy.name == mdp.name and copy.has_dense_transition == mdp.has_dense_transition
    np.testing.assert_array_equal(copy.reward, mdp.reward)
    np.testing.assert_array_equal(copy.sparse_transition.probs, mdp.sparse_transition.probs)
    assert copy.info == mdp.info
    assert "_transition_dense" not in copy.__dict__
