"""The PPO cross-check reports the steps it trained: SB3 trains whole rollouts."""

from __future__ import annotations

import numpy as np
import pytest

from irl_bench import TabularMDP

pytest.importorskip("stable_baselines3")

from irl_bench.ppo import cross_check, format_cross_checks, train_ppo, trained_steps  # noqa: E402


def test_trained_steps_rounds_up_to_whole_rollouts() -> None:
    assert trained_steps(64) == 1024  # n_steps 256 x 4 environments
    assert trained_steps(1024) == 1024
    assert trained_steps(1025) == 2048
    assert trained_steps(65, n_steps=8) == 96


@pytest.mark.parametrize(("steps", "expected"), [(64, 64), (65, 96)])
@pytest.mark.slow  # over a second: the default suite stays under 90 s
def test_train_ppo_trains_what_trained_steps_says(
    grid140: TabularMDP, steps: int, expected: int
) -> None:
    model = train_ppo(grid140, None, steps=steps, seed=0, n_steps=8, batch_size=32, n_epochs=1)
    assert model.num_timesteps == expected == trained_steps(steps, n_steps=8)


@pytest.mark.slow  # over a second: the default suite stays under 90 s
def test_cross_check_reports_the_steps_it_trained(grid140: TabularMDP) -> None:
    check = cross_check(
        grid140, grid140.reward, algo="x", trial=0, vi_expected_return=0.0, steps=64,
        seed=1, n_episodes=2,
    )  # fmt: skip
    assert (check.steps, check.requested_steps) == (1024, 64)
    header = format_cross_checks([check]).splitlines()[0]
    assert "PPO trained 1024 steps on each estimate, 64 requested, rounded up" in header
    assert np.isfinite(check.ppo_exact_return)
