"""The Gymnasium environments: registration, API checkers, dynamics, seeding, rendering."""

from __future__ import annotations

import re
import warnings

import gymnasium
import numpy as np
import pytest
from gymnasium.utils.env_checker import check_env as gymnasium_check_env
from scipy import stats
from stable_baselines3.common.env_checker import check_env as sb3_check_env

import irl_bench  # noqa: F401  registers the ids
from irl_bench import MDPError, TabularMDP, make_mdp
from irl_bench.envs import suite_config
from irl_bench.envs.gym_env import (
    CELL_PIXELS,
    DEFAULT_LAYOUT_SEED,
    GridWorldEnv,
    heat_map,
    register_envs,
    registered_ids,
)
from irl_bench.planning import finite_horizon_values, greedy_policy, value_iteration

IDS = registered_ids("Grid16")


def test_every_paper_seed_and_the_generic_id_are_registered() -> None:
    seeds = suite_config()["suite"]["seeds"]
    expected = [f"irl_bench/Grid16-seed{n}-v0" for n in seeds] + ["irl_bench/Grid16-v0"]
    assert IDS == expected
    for env_id in IDS:
        assert gymnasium.spec(env_id).max_episode_steps == 50


def test_registering_again_changes_nothing_and_warns_nothing() -> None:
    before = {env_id: gymnasium.spec(env_id) for env_id in IDS}
    with warnings.catch_warnings():
        warnings.simplefilter("error")
        assert register_envs() == IDS
    assert registered_ids("Grid16") == IDS
    assert all(gymnasium.spec(env_id) is spec for env_id, spec in before.items())


@pytest.mark.parametrize("env_id", IDS)
def test_gymnasium_and_sb3_checkers_pass(env_id: str) -> None:
    with warnings.catch_warnings():
        warnings.simplefilter("error")  # a checker's warning is a failure here
        env = gymnasium.make(env_id)
        gymnasium_check_env(env.unwrapped)
        sb3_check_env(gymnasium.make(env_id))
        for mode in ("ansi", "rgb_array"):
            gymnasium_check_env(gymnasium.make(env_id, render_mode=mode).unwrapped)


@pytest.mark.parametrize("env_id", IDS)
def test_made_environment_carries_its_layout(env_id: str) -> None:
    env = gymnasium.make(env_id)
    match = re.fullmatch(r"irl_bench/Grid16-seed(\d+)-v0", env_id)
    seed = int(match[1]) if match else 140  # the generic id's layout, as the docs promise
    assert DEFAULT_LAYOUT_SEED == 140
    assert env.unwrapped.mdp is make_mdp(seed)
    assert env.observation_space == gymnasium.spaces.Discrete(256)
    assert env.action_space == gymnasium.spaces.Discrete(4)


def test_generic_id_takes_any_layout_seed() -> None:
    env = gymnasium.make("irl_bench/Grid16-v0", layout_seed=7)
    mdp, by_seed = env.unwrapped.mdp, make_mdp("Grid16-seed7")
    np.testing.assert_array_equal(mdp.transition, by_seed.transition)
    np.testing.assert_array_equal(mdp.features, by_seed.features)
    np.testing.assert_array_equal(mdp.theta_true, by_seed.theta_true)
    np.testing.assert_array_equal(mdp.rbf_centres, by_seed.rbf_centres)
    assert mdp.layout_seed == 7
    # The generic id with a paper seed is the paper's layout.
    paper = gymnasium.make("irl_bench/Grid16-v0", layout_seed=60).unwrapped.mdp
    assert paper is gymnasium.make("irl_bench/Grid16-seed60-v0").unwrapped.mdp


def test_constructor_needs_exactly_one_source() -> None:
    with pytest.raises(MDPError, match="exactly one of mdp=<TabularMDP> or layout_seed=<int>"):
        GridWorldEnv()
    with pytest.raises(MDPError, match="got both"):
        GridWorldEnv(mdp=make_mdp(140), layout_seed=140)
    with pytest.raises(MDPError, match="unknown render_mode 'human'"):
        GridWorldEnv(layout_seed=140, render_mode="human")
    env = GridWorldEnv(mdp=make_mdp(20))
    assert env.mdp is make_mdp(20)


def rollout(env: gymnasium.Env, seed: int, actions: np.ndarray) -> list[tuple]:
    obs, info = env.reset(seed=seed)
    out = [(obs, info["row"], info["col"])]
    for a in actions:
        obs, reward, terminated, truncated, info = env.step(int(a))
        out.append((obs, reward, terminated, truncated, info["row"], info["col"]))
    return out


def test_same_episode_seed_and_actions_give_the_same_episode(rng) -> None:
    actions = rng.integers(0, 4, size=50)
    first = rollout(gymnasium.make("irl_bench/Grid16-seed140-v0"), 5, actions)
    again = rollout(gymnasium.make("irl_bench/Grid16-seed140-v0"), 5, actions)
    assert first == again
    other_seed = rollout(gymnasium.make("irl_bench/Grid16-seed140-v0"), 6, actions)
    assert [step[0] for step in first] != [step[0] for step in other_seed]


def test_layout_seed_and_episode_seed_are_separate(rng) -> None:
    # The dynamics are the same on every layout, so one episode seed and one action
    # sequence visit the same states; only the rewards differ.
    actions = rng.integers(0, 4, size=50)
    a = rollout(gymnasium.make("irl_bench/Grid16-seed20-v0"), 11, actions)
    b = rollout(gymnasium.make("irl_bench/Grid16-v0", layout_seed=999), 11, actions)
    assert [step[0] for step in a] == [step[0] for step in b]
    assert [step[1] for step in a[1:]] != [step[1] for step in b[1:]]


def test_rewards_and_info_describe_the_arrival_state() -> None:
    env = gymnasium.make("irl_bench/Grid16-seed140-v0")
    mdp = env.unwrapped.mdp
    obs, info = env.reset(seed=0)
    assert divmod(obs, 16) == (info["row"], info["col"])
    for t in range(20):
        obs, reward, _, _, info = env.step(t % 4)
        assert reward == mdp.reward[obs]
        assert divmod(obs, 16) == (info["row"], info["col"])


@pytest.mark.parametrize("make", ["registered", "direct"])
def test_episodes_truncate_at_the_horizon_and_never_terminate(make: str) -> None:
    if make == "registered":
        env = gymnasium.make("irl_bench/Grid16-seed100-v0")
    else:
        env = GridWorldEnv(layout_seed=100)
    for episode in range(3):
        env.reset(seed=episode)
        for t in range(1, 51):
            _, _, terminated, truncated, _ = env.step(env.action_space.sample())
            assert not terminated
            assert truncated == (t == 50)


def test_start_states_are_uniform() -> None:
    env = GridWorldEnv(layout_seed=140)
    env.reset(seed=1)
    starts = np.array([env.reset()[0] for _ in range(256 * 40)])
    counts = np.bincount(starts, minlength=256)
    assert stats.chisquare(counts).pvalue > 1e-3
    assert env.reset(options={"state": 37})[0] == 37
    with pytest.raises(ValueError, match=r"options\['state'\] must be a state index"):
        env.reset(options={"state": 256})


@pytest.mark.parametrize(("row", "col"), [(6, 9), (0, 0), (15, 0)])
@pytest.mark.parametrize("action", range(4))
@pytest.mark.slow  # over a second: the default suite stays under 90 s
def test_sampled_next_states_match_the_transition_tensor(row: int, col: int, action: int) -> None:
    env = GridWorldEnv(layout_seed=140)
    p = env.mdp.transition[16 * row + col, action]  # P[s, a, :]
    n = 4000
    env.reset(seed=1000 * row + 10 * col + action)
    next_states = np.empty(n, dtype=np.int64)
    for i in range(n):
        env.reset(options={"state": 16 * row + col})
        next_states[i] = env.step(action)[0]
    counts = np.bincount(next_states, minlength=256)
    support = p > 0
    assert counts[~support].sum() == 0, "reached a state the model gives probability 0"
    result = stats.chisquare(counts[support], n * p[support])
    assert result.pvalue > 1e-3, (counts[support], n * p[support])


def test_sampled_returns_match_exact_policy_evaluation() -> None:
    # Mean 50-step return of the optimal policy from one start state, simulated, against
    # the exact finite-horizon value (a z-test, 5 standard errors).
    env = GridWorldEnv(layout_seed=140)
    mdp = env.mdp
    q, _ = value_iteration(mdp.sparse_transition, mdp.reward, mdp.gamma)
    policy = greedy_policy(q)
    start = 16 * 12 + 13
    exact = finite_horizon_values(mdp.sparse_transition, mdp.reward, policy, mdp.horizon)[start]
    env.reset(seed=3)
    returns = []
    for _ in range(400):
        s, _ = env.reset(options={"state": start})
        total, truncated = 0.0, False
        while not truncated:
            s, r, _, truncated, _ = env.step(int(policy[s]))
            total += r
        returns.append(total)
    returns = np.asarray(returns)
    stderr = returns.std(ddof=1) / np.sqrt(returns.size)
    assert abs(returns.mean() - exact) < 5 * stderr + 1e-9


def test_invalid_action_is_rejected() -> None:
    env = GridWorldEnv(layout_seed=140)
    env.reset(seed=0)
    with pytest.raises(ValueError, match=r"action must be an integer in \[0, 4\); got 4"):
        env.step(4)


def test_ansi_render_shows_rewards_and_the_agent() -> None:
    env = gymnasium.make("irl_bench/Grid16-seed140-v0", render_mode="ansi")
    obs, info = env.reset(seed=2)
    text = env.render()
    assert isinstance(text, str)
    lines = text.splitlines()
    assert len(lines) == 1 + 16
    assert f"state {obs} (row {info['row']}, col {info['col']})" in lines[0]
    grid = lines[1:]
    assert sum(line.count("[") for line in grid) == 1
    agent_line = grid[info["row"]]
    cells = [agent_line[i : i + 7] for i in range(0, len(agent_line), 7)]
    assert len(cells) == 16
    reward = env.unwrapped.mdp.reward[obs]
    assert cells[info["col"]] == f"[{reward:+.2f}]"
    assert float(grid[0][1:6]) == pytest.approx(env.unwrapped.mdp.reward[0], abs=0.005)


def test_rgb_render_is_a_heat_map_with_the_agent() -> None:
    env = gymnasium.make("irl_bench/Grid16-seed140-v0", render_mode="rgb_array")
    mdp = env.unwrapped.mdp
    obs, info = env.reset(seed=2)
    frame = env.render()
    assert isinstance(frame, np.ndarray)
    assert frame.dtype == np.uint8 and frame.shape == (16 * CELL_PIXELS, 16 * CELL_PIXELS, 3)
    colours = heat_map(mdp.reward.reshape(16, 16))
    # Corners of every cell show the cell's reward colour; the agent's centre is black.
    corner = frame[::CELL_PIXELS, ::CELL_PIXELS]
    np.testing.assert_array_equal(corner, colours)
    centre = CELL_PIXELS // 2
    row, col = info["row"], info["col"]
    np.testing.assert_array_equal(
        frame[row * CELL_PIXELS + centre, col * CELL_PIXELS + centre], [0, 0, 0]
    )
    others = np.ones((16, 16), dtype=bool)
    others[row, col] = False
    np.testing.assert_array_equal(
        frame[centre::CELL_PIXELS, centre::CELL_PIXELS][others], colours[others]
    )


def test_heat_map_runs_from_blue_to_red() -> None:
    colours = heat_map(np.array([-3.0, 0.0, 5.0]))
    assert colours[0, 2] > colours[0, 0] and colours[2, 0] > colours[2, 2]
    np.testing.assert_array_equal(heat_map(np.zeros(3)), heat_map(np.ones(3)))


def test_render_without_mode_warns_and_returns_none() -> None:
    env = GridWorldEnv(layout_seed=140)
    env.reset(seed=0)
    with pytest.warns(UserWarning, match="without a render_mode"):
        assert env.render() is None


def test_any_grid_model_can_be_simulated() -> None:
    # A 1 x 2 grid: action 1 (right) from cell 0 always reaches cell 1.
    transition = np.zeros((2, 4, 2))
    transition[:, :, :] = np.eye(2)[:, None, :]
    transition[0, 1] = [0.0, 1.0]
    mdp = TabularMDP(
        transition=transition,
        features=np.eye(2),
        theta_true=np.array([0.0, 2.0]),
        initial=np.array([1.0, 0.0]),
        horizon=3,
        grid_shape=(1, 2),
        name="tiny",
    )
    env = GridWorldEnv(mdp=mdp, render_mode="ansi")
    assert env.reset(seed=0)[0] == 0
    assert env.step(1)[:4] == (1, 2.0, False, False)
    assert env.step(3)[:4] == (1, 2.0, False, False)
    assert env.step(0)[:4] == (1, 2.0, False, True)
    assert env.render().splitlines()[1] == " +0.00 [+2.00]"
