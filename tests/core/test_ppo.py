"""The PPO cross-check: the reward wrapper, the one-hot observations, and PPO's reach."""

from __future__ import annotations

import numpy as np
import pytest

from irl_bench import TabularMDP
from irl_bench.envs.gym_env import GridWorldEnv
from irl_bench.evaluation import Evaluator
from irl_bench.ppo import EstimatedReward, OneHotObservation, cross_check


def test_estimated_reward_is_the_arrival_states(grid140: TabularMDP, rng) -> None:
    estimate = rng.standard_normal(grid140.n_states)
    env = OneHotObservation(EstimatedReward(GridWorldEnv(mdp=grid140), estimate))
    obs, _ = env.reset(seed=4)
    assert obs.shape == (256,) and obs.dtype == np.float32 and obs.sum() == 1.0
    assert env.observation_space.contains(obs)
    for _ in range(60):
        obs, reward, terminated, truncated, info = env.step(int(rng.integers(4)))
        state = int(np.argmax(obs))
        assert reward == estimate[state]
        assert info["true_reward"] == grid140.reward[state]
        assert not terminated
        if truncated:
            obs, _ = env.reset()
    with pytest.raises(ValueError, match="shape"):
        EstimatedReward(GridWorldEnv(mdp=grid140), np.zeros(3))


@pytest.mark.slow  # over a second: the default suite stays under 90 s
def test_cross_check_trains_on_one_torch_thread_and_restores_the_setting(
    grid140: TabularMDP, monkeypatch: pytest.MonkeyPatch
) -> None:
    torch = pytest.importorskip("torch")
    import irl_bench.ppo

    seen: list[int] = []
    real = irl_bench.ppo.evaluate_true_return

    def recording(*args, **kwargs):  # type: ignore[no-untyped-def]
        seen.append(torch.get_num_threads())
        return real(*args, **kwargs)

    monkeypatch.setattr(irl_bench.ppo, "evaluate_true_return", recording)
    before = torch.get_num_threads()
    torch.set_num_threads(2)
    try:
        check = cross_check(
            grid140, grid140.reward, algo="true-theta", trial=0, vi_expected_return=0.0,
            steps=64, seed=0, n_episodes=2,
        )  # fmt: skip
        assert torch.get_num_threads() == 2
    finally:
        torch.set_num_threads(before)
    assert seen == [1]
    assert check.n_episodes == 2 and np.isfinite(check.ppo_exact_return)


@pytest.mark.slow
def test_ppo_on_the_true_reward_nearly_reaches_the_optimum(grid140: TabularMDP) -> None:
    """Measured on one torch thread (PPO seeds 0, 1, 2; 100,000 steps; about 30 s of CPU
    each): normalized return 0.944, 0.976, 0.964, i.e. 97.8%, 99.0%, 98.6% of J(pi*).
    At 50,000 steps the same seeds gave 0.82, 0.89, 0.76, too close to any bar.  Stated
    bar: 0.9 normalized."""
    ev = Evaluator(grid140, np.arange(10))
    check = cross_check(
        grid140,
        grid140.reward,
        algo="true-theta",
        trial=0,
        vi_expected_return=ev.j_star,
        steps=100_000,
        seed=0,
        n_episodes=200,
    )
    normalized = (check.ppo_exact_return - ev.j_uniform) / (ev.j_star - ev.j_uniform)
    assert normalized >= 0.9, normalized
    assert check.ppo_exact_return <= ev.j_star + 1e-9
    assert abs(check.ppo_return - check.ppo_exact_return) < 4 * check.ppo_return_se
