"""deep-maxent: the MLP reward trained by the MCE gradient (protocol section 9)."""

from __future__ import annotations

import numpy as np
import pytest
import torch

from irl_bench import make_mdp
from irl_bench.algorithms import _mce_math as mm
from irl_bench.algorithms.deep_maxent import (
    DeepMaxEnt,
    DeepMaxEntConfig,
    init_params,
    loss_and_backward,
)
from irl_bench.algorithms.mce import MCEIRL, MCEIRLConfig
from irl_bench.demos.dataset import Demonstrations
from irl_bench.experts.sampling import generate_demonstrations
from irl_bench.mdp import TabularMDP

T = 20

#: A few Adam steps: enough to tell fits apart, cheap enough for a unit test.
QUICK = DeepMaxEntConfig(iterations=15)


@pytest.fixture(scope="module")
def mdp() -> TabularMDP:
    return make_mdp("Grid16-seed140")


@pytest.fixture(scope="module")
def demos(mdp: TabularMDP) -> Demonstrations:
    return generate_demonstrations(mdp, "myopic", 25, rng=np.random.default_rng(140))


@pytest.mark.parametrize("activation", ["tanh", "softplus"])
def test_network_gradient_matches_finite_differences(mdp: TabularMDP, activation: str) -> None:
    dyn = mm.dynamics(mdp.sparse_transition)
    rng = np.random.default_rng(3)
    visits = rng.random(mdp.n_states)
    visits *= T / visits.sum()
    start = rng.dirichlet(np.ones(mdp.n_states))
    x = torch.from_numpy(np.array(mdp.features))
    params = init_params([5, 6], [9, 7, 4, 1])  # two trials at once
    problem = (x, activation, 0.3, dyn, visits, start, T)
    loss, _ = loss_and_backward(params, *problem)
    h = 1e-6
    with torch.no_grad():
        for p in params:
            flat = p.view(-1)
            for index in rng.choice(flat.numel(), size=4, replace=False):
                saved = flat[index].item()
                flat[index] = saved + h
                plus = loss_and_backward(params, *problem)[0].sum()
                flat[index] = saved - h
                minus = loss_and_backward(params, *problem)[0].sum()
                flat[index] = saved
                analytic = p.grad.view(-1)[index].item()
                assert analytic == pytest.approx((plus - minus) / (2 * h), rel=1e-5, abs=1e-8)
    # the loss is the negative penalised dual of each trial's reward
    assert loss.shape == (2,)


def test_linear_network_gives_the_mce_irl_reward(mdp: TabularMDP, demos) -> None:
    """Both maximise the same concave dual over the same linear rewards, so run to
    convergence they agree up to the constant (the intercept direction is flat: mce-irl
    pins it, the network keeps its initial value).  1e-6 allows for both optimisers'
    stopping rules on an objective whose curvature is about 1 per demonstration."""
    linear = DeepMaxEnt(
        DeepMaxEntConfig(
            hidden=(), weight_decay=0.0, optimiser="lbfgs", iterations=500, gtol=1e-11, ftol=0.0
        )
    ).fit(mdp, demos, rng=np.random.default_rng(0))
    mce = MCEIRL(MCEIRLConfig(gtol=1e-11, ftol=0.0, maxiter=1000)).fit(
        mdp, demos, rng=np.random.default_rng(0)
    )
    assert linear.theta is not None and linear.theta.shape == (9,)
    np.testing.assert_allclose(linear.reward, mdp.features @ linear.theta, atol=1e-12)
    centred = linear.reward - linear.reward.mean()
    np.testing.assert_allclose(centred, mce.reward - mce.reward.mean(), atol=1e-6)
    # not a trivial agreement: the reward is far from constant and from the truth
    assert np.ptp(centred) > 0.1
    assert not np.allclose(centred, mdp.reward - mdp.reward.mean(), atol=0.1)


@pytest.mark.slow  # over a second: the default suite stays under 90 s
def test_linear_network_with_adam_approaches_mce_irl(mdp: TabularMDP, demos) -> None:
    adam = DeepMaxEnt(
        DeepMaxEntConfig(hidden=(), weight_decay=0.0, learning_rate=0.02, iterations=400)
    ).fit(mdp, demos, rng=np.random.default_rng(0))
    mce = MCEIRL(MCEIRLConfig(gtol=1e-11, ftol=0.0, maxiter=1000)).fit(
        mdp, demos, rng=np.random.default_rng(0)
    )
    gap = np.abs((adam.reward - adam.reward.mean()) - (mce.reward - mce.reward.mean())).max()
    assert gap < 1e-6  # 400 Adam steps on this 9-parameter concave problem: about 5e-10
    assert adam.params["final_objective"] <= mce.params["dual"] + 1e-9  # mce-irl is the max


def test_batched_adam_trials_equal_single_fits_exactly(mdp: TabularMDP, demos) -> None:
    algorithm = DeepMaxEnt(QUICK)
    trials = algorithm.fit_trials(mdp, demos, [np.random.default_rng(s) for s in (1, 2, 3)])
    for seed, trial in zip((1, 2, 3), trials, strict=True):
        single = algorithm.fit(mdp, demos, rng=np.random.default_rng(seed))
        np.testing.assert_array_equal(trial.reward, single.reward)
        # the reported objective is a sum whose order BLAS picks by batch size
        np.testing.assert_allclose(trial.objective, single.objective, rtol=1e-13)
    assert not np.allclose(trials[0].reward, trials[1].reward)


def test_lbfgs_trials_equal_single_fits(mdp: TabularMDP, demos) -> None:
    algorithm = DeepMaxEnt(DeepMaxEntConfig(optimiser="lbfgs", hidden=(8,), iterations=10))
    trials = algorithm.fit_trials(mdp, demos, [np.random.default_rng(s) for s in (4, 5)])
    for seed, trial in zip((4, 5), trials, strict=True):
        single = algorithm.fit(mdp, demos, rng=np.random.default_rng(seed))
        np.testing.assert_array_equal(trial.reward, single.reward)


def test_init_seed_is_one_draw_from_the_fit_rng(mdp: TabularMDP, demos) -> None:
    rng = np.random.default_rng(9)
    estimate = DeepMaxEnt(QUICK).fit(mdp, demos, rng=rng)
    replay = np.random.default_rng(9)
    assert estimate.params["seed"] == int(replay.integers(0, 2**63 - 1))
    assert rng.bit_generator.state == replay.bit_generator.state
    # the seed fixes the initial weights: the same seed gives the same network
    first = init_params([estimate.params["seed"]] * 2, [9, 32, 32, 1])
    second = init_params([estimate.params["seed"]], [9, 32, 32, 1])
    for a, b in zip(first, second, strict=True):
        torch.testing.assert_close(a[0], b[0], rtol=0, atol=0)
        torch.testing.assert_close(a[1], b[0], rtol=0, atol=0)


def test_training_raises_the_objective(mdp: TabularMDP, demos) -> None:
    estimate = DeepMaxEnt(DeepMaxEntConfig(iterations=60)).fit(
        mdp, demos, rng=np.random.default_rng(0)
    )
    assert estimate.n_updates == 60 == estimate.objective.size
    assert estimate.theta is None  # a nonlinear reward has no linear parameters
    # better than where it started, and than any constant reward (the uniform policy,
    # whose dual is -T log A)
    assert estimate.objective[-1] > estimate.objective[0] + 0.1
    assert estimate.objective[-1] > -T * np.log(mdp.n_actions) + 0.1


def test_threads_and_float64(mdp: TabularMDP, demos) -> None:
    previous = torch.get_num_threads()
    estimate = DeepMaxEnt(DeepMaxEntConfig(iterations=2, threads=1)).fit(
        mdp, demos, rng=np.random.default_rng(0)
    )
    assert torch.get_num_threads() == previous
    assert estimate.reward.dtype == np.float64


def test_config_normalises_and_rejects(mdp: TabularMDP) -> None:
    assert DeepMaxEntConfig(hidden=[4, 5]).hidden == (4, 5)  # type: ignore[arg-type]
    for bad in (
        {"hidden": (0,)},
        {"activation": "sigmoid"},
        {"optimiser": "sgd"},
        {"weight_decay": -1.0},
        {"learning_rate": 0.0},
        {"iterations": 0},
        {"threads": 0},
        {"start": "first"},
    ):
        with pytest.raises(ValueError):
            DeepMaxEntConfig(**bad)  # type: ignore[arg-type]
