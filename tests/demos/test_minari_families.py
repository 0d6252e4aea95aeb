"""Minari datasets of every environment family and size (issue 22, part 5): written by
``demos --format minari``, read back by ``run --demos minari:...``, the environment
recorded by its full id and parameters and checked on read; small metadata, and the
earlier layout (features in the metadata) still read."""

from __future__ import annotations

import json
import re
from pathlib import Path
from typing import TYPE_CHECKING

import numpy as np
import pytest

from irl_bench.demos.dataset import Demonstrations
from irl_bench.demos.minari import FEATURES_FILE
from irl_bench.envs import make_mdp
from irl_bench.experts.sampling import generate_demonstrations
from irl_bench.results import read_results

if TYPE_CHECKING:
    from tests.demos.conftest import Cli

minari = pytest.importorskip("minari")
pytest.importorskip("h5py")

#: (name, the Gymnasium id its dataset records): every packaged family and grid size, a
#: seed with an id of its own and one without, and family parameters in brackets.
FAMILIES = [
    ("Grid8-seed1", "irl_bench/Grid8-seed1-v0"),
    ("Grid8-seed7", "irl_bench/Grid8-v0"),
    ("Grid16-seed140", "irl_bench/Grid16-seed140-v0"),
    ("Grid16-seed999", "irl_bench/Grid16-v0"),
    ("Grid32-seed0", "irl_bench/Grid32-seed0-v0"),
    ("Grid64-seed2", "irl_bench/Grid64-seed2-v0"),
    ("Garnet-seed0", "irl_bench/Garnet-seed0-v0"),
    ("Garnet-seed12345", "irl_bench/Garnet-v0"),
    ("Garnet[n_states=256]-seed0", "irl_bench/Garnet-v0"),
    ("Grid16[slip=0.1]-seed140", "irl_bench/Grid16-v0"),
    ("ObjectWorld-seed0", "irl_bench/ObjectWorld-seed0-v0"),
    ("ObjectWorld-seed9", "irl_bench/ObjectWorld-v0"),
]
#: The same for the family of ``user_suite`` (tests/demos/conftest.py).
USER_FAMILIES = [
    ("UserChain-seed1", "user_suite/UserChain-seed1-v0"),
    ("UserChain-seed5", "user_suite/UserChain-v0"),
    ("UserChain[n_states=12]-seed1", "user_suite/UserChain-v0"),
]


@pytest.fixture(autouse=True)
def local_minari_root(tmp_path: Path, monkeypatch: pytest.MonkeyPatch) -> Path:
    """Every test keeps Minari's local datasets in its own directory (never ~/.minari)."""
    root = tmp_path / "minari-root"
    monkeypatch.setenv("MINARI_DATASETS_PATH", str(root))
    return root


def _expected(name: str) -> Demonstrations:
    """What ``demos --env NAME --n 2 --horizon 3 --seed 4`` generates."""
    return generate_demonstrations(
        make_mdp(name), n=2, horizon=3, rng=np.random.default_rng(4), data_seed=4
    )


def _round_trip(tmp_path: Path, cli: Cli, name: str, gym_id: str) -> None:
    """Write with the CLI (into a directory and under Minari's root by an id) and read
    back exactly, with the environment recorded by its full id and parameters."""
    base = ["demos", "--env", name, "--n", "2", "--horizon", "3", "--seed", "4"]
    code, out, err = cli(*base, "--out", str(tmp_path / "ds"), "--format", "minari")
    assert code == 0, err
    expected = _expected(name)
    back = Demonstrations.from_minari(tmp_path / "ds")
    assert back.equals(expected)  # states, actions, features, experts, policy, seeds
    assert back.env_id == expected.env_id and back.experts == expected.experts
    assert np.array_equal(back.betas, expected.betas, equal_nan=True)
    dataset = minari.MinariDataset(tmp_path / "ds" / "data")
    assert dataset.env_spec.id == gym_id
    mdp = make_mdp(name)
    assert dataset.env_spec.kwargs["layout_seed"] == mdp.layout_seed
    assert dataset.storage.metadata["irl_bench"]["demonstrations"]["env_id"] == expected.env_id
    code, out, err = cli(*base, "--out", "minari:irl_bench/family-test-v0")
    assert code == 0, err
    assert Demonstrations.from_minari("irl_bench/family-test-v0", mdp=mdp).equals(expected)
    code, out, err = cli("demos", "--show", "minari:irl_bench/family-test-v0")
    assert code == 0 and f"environment  {expected.env_id} " in out, err


def _run_on(tmp_path: Path, cli: Cli, name: str) -> None:
    """``run --demos minari:...`` fits on a dataset ``demos`` wrote."""
    code, _, err = cli(
        "demos", "--env", name, "--n", "2", "--horizon", "3", "--out", f"{tmp_path}/ds/"
    )
    assert code == 0, err
    results = tmp_path / "runs.csv"
    code, _, err = cli(
        "run",
        "--algo",
        "meirl-unif",
        "--env",
        name,
        "--trials",
        "1",
        "--demos",
        f"minari:{tmp_path / 'ds'}",
        "--results",
        str(results),
    )
    assert code == 0, err
    frame = read_results(results)
    assert len(frame) > 0 and set(frame["data_policy"]) == {"myopic"}
    assert set(frame["env_id"]) == {_expected(name).env_id}


@pytest.mark.parametrize(("name", "gym_id"), FAMILIES, ids=[f[0] for f in FAMILIES])
@pytest.mark.slow  # over a second: the default suite stays under 90 s
def test_every_family_round_trips_through_minari(
    tmp_path: Path, cli: Cli, name: str, gym_id: str
) -> None:
    _round_trip(tmp_path, cli, name, gym_id)


@pytest.mark.parametrize(("name", "gym_id"), USER_FAMILIES, ids=[f[0] for f in USER_FAMILIES])
def test_a_user_suite_round_trips_through_minari(
    tmp_path: Path, cli: Cli, user_suite: str, name: str, gym_id: str
) -> None:
    _round_trip(tmp_path, cli, name, gym_id)


#: One name of each family runs in the default suite, the other sizes and seeds as slow.
RUN_CHEAP = {"Grid8-seed1", "Garnet[n_states=256]-seed0", "ObjectWorld-seed0"}


@pytest.mark.parametrize(
    "name",
    [
        pytest.param(name, marks=() if name in RUN_CHEAP else pytest.mark.slow)
        for name, _ in FAMILIES
    ],
)
def test_run_fits_on_a_minari_dataset_of_every_family(tmp_path: Path, cli: Cli, name: str) -> None:
    _run_on(tmp_path, cli, name)


def test_run_fits_on_a_minari_dataset_of_a_user_suite(
    tmp_path: Path, cli: Cli, user_suite: str
) -> None:
    _run_on(tmp_path, cli, "UserChain[n_states=12]-seed5")


def test_default_dataset_id_of_a_parametrised_name(tmp_path: Path) -> None:
    """``Garnet[n_states=256]-seed0`` is no Minari id: the default id spells it with dashes."""
    _expected("Garnet[n_states=256]-seed0").to_minari(tmp_path / "ds")
    meta = minari.MinariDataset(tmp_path / "ds" / "data").storage.metadata
    assert meta["dataset_id"] == "irl_bench/Garnet-n_states-256-seed0-myopic-v0"


@pytest.mark.parametrize(
    ("written", "used", "message"),
    [
        ("Grid8-seed1", "Grid8-seed2", "layout seed 1 .* Grid8-seed2 has layout seed 2"),
        ("Grid8-seed1", "Grid16-seed1", "Discrete\\(64\\) .* Grid16-seed1 has 256 states"),
        ("Garnet-seed0", "Grid16[rows=10,cols=10]-seed0", "family Garnet"),
        (
            "Garnet[n_states=256]-seed0",
            "Garnet[n_states=256,branching=4]-seed0",
            "other family parameters",
        ),
        # same states, same moves possible: only the recorded parameters tell them apart
        ("Grid16-seed140", "Grid16[slip=0.1]-seed140", "other family parameters"),
        ("UserChain-seed1", "UserChain[stay=0.5]-seed1", "other family parameters"),
    ],
)
def test_a_dataset_of_another_environment_is_refused(
    tmp_path: Path, cli: Cli, user_suite: str, written: str, used: str, message: str
) -> None:
    code, _, err = cli(
        "demos", "--env", written, "--n", "2", "--horizon", "3", "--out", f"{tmp_path}/ds/"
    )
    assert code == 0, err
    source = f"minari:{tmp_path / 'ds'}"
    results = tmp_path / "runs.csv"
    run = ["run", "--algo", "meirl-unif", "--env", used, "--trials", "1", "--demos", source]
    for argv in ([*run, "--results", str(results)], ["demos", "--show", source, "--env", used]):
        code, _, err = cli(*argv)
        assert code == 2, err
        assert err.count("\n") == 1 and "Traceback" not in err
        assert re.search(message, err), err
    assert not results.exists()


# --------------------------------------------------------------------------- metadata


@pytest.mark.parametrize("name", ["Grid8-seed1", "Grid64-seed2", "ObjectWorld-seed0"])
def test_metadata_is_small_on_every_size(cli: Cli, name: str) -> None:
    """``minari.list_local_datasets()`` prints the whole metadata: it stays under 2 KB
    (irl_bench's part under 1 KB) whatever the number of states; the features are a file."""
    code, _, err = cli("demos", "--env", name, "--n", "2", "--horizon", "3", "--out", "minari:t-v0")
    assert code == 0, err
    listed = minari.list_local_datasets()["t-v0"]
    assert len(json.dumps(listed["irl_bench"])) < 1024
    assert len(json.dumps(listed, default=str)) < 2048
    data = Path(minari.load_dataset("t-v0").storage.data_path)
    features = np.load(data / FEATURES_FILE, allow_pickle=False)
    assert np.array_equal(features, _expected(name).expert_features)


def _to_old_layout(path: Path) -> None:
    """Rewrite a dataset as irl_bench wrote it before issue 22: the features as a nested
    list in the metadata, no features file."""
    data = path / "data"
    meta = json.loads((data / "metadata.json").read_text())
    own = meta["irl_bench"]
    own["expert_features"] = np.load(data / FEATURES_FILE).tolist()
    own["layout"].update(
        episodes="episode e holds expert e % n_experts of data point e // n_experts",
        step_infos="expert, beta (NaN: none drawn, and at the last observation)",
        last_observation="drawn from the model's transition; not part of the data set",
    )
    (data / "metadata.json").write_text(json.dumps(meta))
    (data / FEATURES_FILE).unlink()


def test_datasets_of_the_earlier_layout_still_read(tmp_path: Path, cli: Cli) -> None:
    demos = _expected("Grid16-seed140")
    _to_old_layout(demos.to_minari(tmp_path / "old"))
    assert not (tmp_path / "old" / "data" / FEATURES_FILE).exists()
    assert (
        len(
            minari.MinariDataset(tmp_path / "old" / "data").storage.metadata["irl_bench"][
                "expert_features"
            ]
        )
        == 256
    )
    assert Demonstrations.from_minari(tmp_path / "old").equals(demos)
    code, out, err = cli("demos", "--show", f"minari:{tmp_path / 'old'}")
    assert code == 0 and "[S=256, p=5]" in out, err


@pytest.mark.parametrize(
    ("damage", "message"),
    [
        (lambda data: (data / FEATURES_FILE).unlink(), "features file .* is missing"),
        (
            lambda data: (data / FEATURES_FILE).write_bytes(
                (data / FEATURES_FILE).read_bytes()[:-8] + np.float64(7).tobytes()
            ),
            "does not match the SHA-256",
        ),
        (lambda data: (data / FEATURES_FILE).write_bytes(b"x" * 10**6), "holds 1000000 bytes"),
    ],
)
def test_a_damaged_features_file_is_refused(
    tmp_path: Path, cli: Cli, damage: object, message: str
) -> None:
    path = _expected("Grid8-seed1").to_minari(tmp_path / "ds")
    damage(path / "data")  # type: ignore[operator]
    code, _, err = cli("demos", "--show", f"minari:{path}")
    assert code == 2 and err.count("\n") == 1
    assert re.search(message, err), err
