"""The adversarial loop AIRL and GAIL share: a discriminator against SB3 PPO.

Both papers alternate the same two steps (Fu, Luo and Levine 2018, Algorithm 1; Ho and
Ermon 2016, Algorithm 1; docs/protocol.md section 14):

1. the policy collects a rollout in the environment;
2. a discriminator is trained by logistic regression to tell expert transitions
   (label 1) from the policy's (label 0); the policy is then updated by PPO on a reward
   computed from the new discriminator.

Here the environment is ``env_fn(num_envs=n_envs)``'s reward-free vector env, seen by
PPO through :class:`TransitionVecEnv` (an SB3 ``VecEnv`` that pays nothing and records
each step's ``(s, a, s')``).  At the end of each rollout :class:`AdversarialCallback`
trains the discriminator on the expert transitions against this rollout and the last
``history - 1`` ones (AIRL's appendix D.3), then writes the learned reward into PPO's
rollout buffer and recomputes the advantages, so PPO's update of this round uses the
discriminator trained on this round's samples, as both algorithms order their steps.
SB3's bootstrap at truncation (``gamma V(s_T)``, added to the step's reward in the
buffer) is kept: the environment pays 0, so what the buffer holds before the relabelling
is exactly that bootstrap.

Budget: PPO learns in whole rollouts of ``n_steps x n_envs`` steps, so a fit takes
``floor(budget / (n_steps n_envs))`` of them (:func:`rollout_plan`) and never reaches the
step that would raise :class:`~irl_bench.algorithms.base.BudgetExceededError`.

Randomness: one generator ``rng`` per fit gives PPO's seed (torch's global generator,
which samples actions, and the policy's initial weights), the environment's seed and the
discriminator's minibatches.  SB3 seeds the global ``random``, ``numpy`` and ``torch``
generators; :func:`preserved_global_rngs` gives the caller back its own states.

SB3 and torch are heavy to import: only the algorithms' ``fit`` imports this module.
"""

from __future__ import annotations

import collections
import contextlib
import dataclasses
import random
import time
from collections.abc import Callable, Iterator, Sequence
from typing import Any, Protocol

import gymnasium as gym
import numpy as np
import torch
from gymnasium.vector import AutoresetMode
from stable_baselines3 import PPO
from stable_baselines3.common.base_class import BaseAlgorithm
from stable_baselines3.common.callbacks import BaseCallback
from stable_baselines3.common.policies import ActorCriticPolicy
from stable_baselines3.common.vec_env.base_vec_env import VecEnvObs, VecEnvStepReturn

from irl_bench.algorithms.adversarial_config import AdversarialConfig
from irl_bench.algorithms.base import EnvFactory
from irl_bench.demos.dataset import Demonstrations
from irl_bench.envs.sb3 import SharedVecEnv
from irl_bench.mdp import MDPError
from irl_bench.ppo import one_torch_thread
from irl_bench.type_aliases import FloatArray, IntArray


@dataclasses.dataclass(frozen=True)
class Transitions:
    """A batch of transitions ``(s, a, s')``, each ``[n]`` int64."""

    states: IntArray
    actions: IntArray
    next_states: IntArray

    def __len__(self) -> int:
        return int(self.states.shape[0])

    @staticmethod
    def concatenate(parts: Sequence[Transitions]) -> Transitions:
        return Transitions(
            np.concatenate([p.states for p in parts]),
            np.concatenate([p.actions for p in parts]),
            np.concatenate([p.next_states for p in parts]),
        )

    def take(self, index: IntArray) -> Transitions:
        return Transitions(self.states[index], self.actions[index], self.next_states[index])


class Discriminator(Protocol):
    """The part that differs between AIRL and GAIL."""

    def parameters(self) -> list[torch.Tensor]:
        """The tensors Adam trains."""
        ...

    def logits(self, batch: Transitions, log_pi: torch.Tensor) -> torch.Tensor:
        """``[n]`` logit of ``D = P(expert | s, a, s')``, given ``log pi(a|s)`` ``[n]``."""
        ...

    def policy_reward(self, batch: Transitions, log_pi: FloatArray) -> FloatArray:
        """``[n]`` the reward PPO maximises on these transitions."""
        ...


def logistic_loss(expert_logits: torch.Tensor, policy_logits: torch.Tensor) -> torch.Tensor:
    """The discriminator's cross-entropy, ``-E_expert[log D] - E_policy[log(1 - D)]``
    with ``D = sigmoid(logit)`` (AIRL's appendix A.1; GAIL's eq. 17 with its ``D`` read as
    ``1 - D``): ``mean softplus(-l_E) + mean softplus(l_pi)``, stable for any logit."""
    softplus = torch.nn.functional.softplus
    return softplus(-expert_logits).mean() + softplus(policy_logits).mean()


def expert_transitions(demos: Demonstrations, n_states: int, n_actions: int) -> Transitions:
    """Every ``(s_t, a_t, s_{t+1})`` of the demonstrations (``t < T - 1``: the last step's
    arrival state is not recorded), checked against the environment's spaces."""
    n_demo_states = demos.expert_features.shape[0]
    if n_demo_states != n_states or demos.n_actions != n_actions:
        raise ValueError(
            f"demonstrations of {n_demo_states} states and {demos.n_actions} actions do not "
            f"fit the environment's Discrete({n_states}) states and Discrete({n_actions}) "
            "actions: use demonstrations of the cell's world"
        )
    if demos.states.shape[-1] < 2:
        raise ValueError(
            "demonstrations need at least 2 steps per trajectory to give a transition "
            f"(s, a, s'); got T = {demos.states.shape[-1]}"
        )
    return Transitions(
        demos.states[..., :-1].reshape(-1),
        demos.actions[..., :-1].reshape(-1),
        demos.states[..., 1:].reshape(-1),
    )


def rollout_plan(budget: int, n_envs: int, n_steps: int) -> tuple[int, int]:
    """``(n_steps, rounds)``: the rollout length per copy (``n_steps``, shortened when
    the budget holds less than one rollout) and the number of whole rollouts, so that
    ``rounds * n_steps * n_envs <= budget``."""
    if isinstance(budget, bool) or not isinstance(budget, (int, np.integer)):
        raise TypeError(f"budget must be an integer number of environment steps; got {budget!r}")
    if budget < 2 * n_envs:
        raise ValueError(
            f"budget of {budget} environment steps is below one PPO rollout of at least "
            f"2 steps on each of n_envs = {n_envs} copies ({2 * n_envs} steps); give a larger "
            "budget or a smaller n_envs"
        )
    steps = min(int(n_steps), int(budget) // n_envs)
    return steps, int(budget) // (steps * n_envs)


@contextlib.contextmanager
def preserved_global_rngs() -> Iterator[None]:
    """Restore the global ``random``, ``numpy`` and ``torch`` generators on exit (SB3
    seeds them all)."""
    states = (random.getstate(), np.random.get_state(), torch.get_rng_state())  # noqa: NPY002
    try:
        yield
    finally:
        random.setstate(states[0])
        np.random.set_state(states[1])  # noqa: NPY002
        torch.set_rng_state(states[2])


class TransitionVecEnv(SharedVecEnv):
    """A reward-free Gymnasium vector env of a tabular world as an SB3 ``VecEnv`` that
    pays 0 and records each step's ``(s, a, s')`` in :attr:`record` (``[n_steps,
    n_envs]`` arrays, in step order since :meth:`clear`).

    Any autoreset mode of the wrapped env works: with ``SAME_STEP`` the arrival state of
    an ended copy is ``infos["final_obs"]``; with ``NEXT_STEP`` or ``DISABLED`` the ended
    copies are reset here (a reset is not a step, so it costs no budget), as SB3 expects a
    done copy's next observation to be its new episode's first.
    """

    def __init__(self, venv: gym.vector.VectorEnv, capacity: int) -> None:
        obs_space, act_space = venv.single_observation_space, venv.single_action_space
        if not isinstance(obs_space, gym.spaces.Discrete) or not isinstance(
            act_space, gym.spaces.Discrete
        ):
            raise TypeError(
                "adversarial IRL needs a tabular world: Discrete(S) observations and "
                f"Discrete(A) actions; got {obs_space} and {act_space}"
            )
        self.venv = venv
        self.mode = AutoresetMode(venv.metadata.get("autoreset_mode", AutoresetMode.NEXT_STEP))
        self.capacity = int(capacity)
        shape = (self.capacity, venv.num_envs)
        self.record = {k: np.zeros(shape, dtype=np.int64) for k in ("s", "a", "s_next")}
        self.count = 0
        self._obs = np.zeros(venv.num_envs, dtype=np.int64)
        self._actions: np.ndarray | None = None
        super().__init__(venv.num_envs, obs_space, act_space)

    def clear(self) -> None:
        self.count = 0

    def recorded(self) -> Transitions:
        """The transitions since :meth:`clear`, step-major (step ``t``, copy ``i`` at
        ``t * n_envs + i``, the order of PPO's rollout buffer flattened)."""
        n = self.count
        return Transitions(
            self.record["s"][:n].reshape(-1),
            self.record["a"][:n].reshape(-1),
            self.record["s_next"][:n].reshape(-1),
        )

    def reset(self) -> VecEnvObs:
        obs, _ = self.venv.reset(seed=self._seeds[0])
        self._reset_seeds()
        self._reset_options()
        self._obs = np.asarray(obs, dtype=np.int64).copy()
        self.reset_infos = [{} for _ in range(self.num_envs)]
        return self._obs.copy()

    def step_async(self, actions: np.ndarray) -> None:
        self._actions = np.asarray(actions, dtype=np.int64).reshape(self.num_envs)

    def step_wait(self) -> VecEnvStepReturn:
        if self._actions is None:
            raise MDPError("call step_async(actions) before step_wait()")
        actions, self._actions = self._actions, None
        obs, _, terminated, truncated, infos = self.venv.step(actions)
        obs = np.asarray(obs, dtype=np.int64).copy()
        terminated, truncated = np.asarray(terminated), np.asarray(truncated)
        dones = terminated | truncated
        arrived = obs.copy()  # s' of each copy
        if dones.any():
            if self.mode is AutoresetMode.SAME_STEP:
                ended = np.flatnonzero(dones)
                arrived[ended] = [int(infos["final_obs"][i]) for i in ended]
            elif dones.all():
                obs = np.asarray(self.venv.reset()[0], dtype=np.int64).copy()
            else:
                fresh, _ = self.venv.reset(options={"reset_mask": dones})
                obs[dones] = np.asarray(fresh, dtype=np.int64)[dones]
        if self.count < self.capacity:
            row = self.count
            self.record["s"][row], self.record["a"][row] = self._obs, actions
            self.record["s_next"][row] = arrived
            self.count += 1
        self._obs = obs
        out: list[dict[str, Any]] = []
        for i in range(self.num_envs):
            info: dict[str, Any] = {}
            if dones[i]:
                info["terminal_observation"] = int(arrived[i])
                info["TimeLimit.truncated"] = bool(truncated[i] and not terminated[i])
            out.append(info)
        return obs.copy(), np.zeros(self.num_envs, dtype=np.float32), dones, out


def policy_table(model: BaseAlgorithm, n_states: int) -> tuple[FloatArray, FloatArray]:
    """``(probs [S, A], log_probs [S, A])`` of the PPO policy in every state, float64."""
    obs = torch.as_tensor(np.arange(n_states), dtype=torch.int64)
    policy = model.policy
    assert isinstance(policy, ActorCriticPolicy)
    with torch.no_grad():
        distribution = policy.get_distribution(obs).distribution
        assert isinstance(distribution, torch.distributions.Categorical)
        log_probs = torch.log_softmax(distribution.logits.to(torch.float64), dim=-1)
    log_pi = log_probs.numpy()
    return np.exp(log_pi), log_pi


class AdversarialCallback(BaseCallback):
    """At each rollout's end: train the discriminator, relabel PPO's buffer."""

    def __init__(
        self,
        recorder: TransitionVecEnv,
        discriminator: Discriminator,
        expert: Transitions,
        settings: AdversarialConfig,
        rng: np.random.Generator,
    ) -> None:
        super().__init__(verbose=0)
        self.recorder = recorder
        self.discriminator = discriminator
        self.expert = expert
        self.settings = settings
        self.rng = rng
        self.n_states = int(recorder.observation_space.n)  # type: ignore[attr-defined]
        self.optimiser = torch.optim.Adam(
            discriminator.parameters(), lr=settings.disc_learning_rate
        )
        self.history: collections.deque[Transitions] = collections.deque(maxlen=settings.history)
        self.losses: list[float] = []
        self.log_pi: FloatArray = np.zeros(0)

    def _on_rollout_start(self) -> None:
        # The policy is fixed during a rollout: its log-probabilities once per round.
        self.recorder.clear()
        _, self.log_pi = policy_table(self.model, self.n_states)

    def _on_step(self) -> bool:
        return True

    def _on_rollout_end(self) -> None:
        samples = self.recorder.recorded()
        self.history.append(samples)
        self.losses.append(self.train_discriminator(Transitions.concatenate(list(self.history))))
        assert isinstance(self.model, PPO)
        buffer = self.model.rollout_buffer
        reward = self.discriminator.policy_reward(
            samples, self.log_pi[samples.states, samples.actions]
        )
        # buffer.rewards[t, i] holds only SB3's truncation bootstrap (the env pays 0).
        buffer.rewards += reward.reshape(buffer.rewards.shape).astype(buffer.rewards.dtype)
        buffer.compute_returns_and_advantage(
            last_values=self.locals["values"], dones=self.locals["dones"]
        )

    def train_discriminator(self, policy_samples: Transitions) -> float:
        """``disc_steps`` Adam steps on balanced minibatches; the last step's loss."""
        size = self.settings.disc_batch_size
        log_pi = torch.as_tensor(self.log_pi)
        loss = torch.zeros(())
        for _ in range(self.settings.disc_steps):
            expert = self.expert.take(self.rng.integers(len(self.expert), size=size))
            policy = policy_samples.take(self.rng.integers(len(policy_samples), size=size))
            loss = logistic_loss(
                self.discriminator.logits(expert, log_pi[expert.states, expert.actions]),
                self.discriminator.logits(policy, log_pi[policy.states, policy.actions]),
            )
            self.optimiser.zero_grad()
            loss.backward()  # type: ignore[no-untyped-call]
            self.optimiser.step()
        return float(loss.detach())


@dataclasses.dataclass(frozen=True)
class LoopResult:
    """What a fit of the loop returns."""

    model: PPO
    env_steps: int
    losses: FloatArray
    """``[rounds]`` the discriminator's last minibatch loss of each round."""
    seconds: float


def run_adversarial(
    env_fn: EnvFactory,
    demos: Demonstrations,
    *,
    budget: int,
    rng: np.random.Generator,
    settings: AdversarialConfig,
    make_discriminator: Callable[[int, int], Discriminator],
) -> tuple[LoopResult, Discriminator]:
    """Train ``make_discriminator(S, A)`` against SB3 PPO within ``budget`` steps."""
    began = time.perf_counter()
    n_steps, rounds = rollout_plan(budget, settings.n_envs, settings.n_steps)
    ppo_seed, env_seed = (int(x) for x in rng.integers(2**31 - 1, size=2))
    with one_torch_thread(), preserved_global_rngs():
        venv = env_fn(num_envs=settings.n_envs)
        if not isinstance(venv, gym.vector.VectorEnv):
            raise TypeError(
                f"env_fn(num_envs=...) must return a Gymnasium vector env; got "
                f"{type(venv).__name__}"
            )
        recorder = TransitionVecEnv(venv, capacity=n_steps)
        n_states = int(recorder.observation_space.n)  # type: ignore[attr-defined]
        n_actions = int(recorder.action_space.n)  # type: ignore[attr-defined]
        expert = expert_transitions(demos, n_states, n_actions)
        discriminator = make_discriminator(n_states, n_actions)
        model = PPO(
            "MlpPolicy",
            recorder,
            n_steps=n_steps,
            batch_size=min(settings.ppo_batch_size, n_steps * settings.n_envs),
            n_epochs=settings.ppo_epochs,
            learning_rate=settings.ppo_learning_rate,
            gamma=settings.gamma,
            gae_lambda=settings.gae_lambda,
            ent_coef=settings.ent_coef,
            policy_kwargs={"net_arch": list(settings.net_arch)},
            seed=ppo_seed,
            device="cpu",
            verbose=0,
        )
        recorder.seed(env_seed)  # PPO seeded the env with its own seed; ours wins
        callback = AdversarialCallback(recorder, discriminator, expert, settings, rng)
        model.learn(total_timesteps=rounds * n_steps * settings.n_envs, callback=callback)
        venv.close()
    result = LoopResult(
        model=model,
        env_steps=int(model.num_timesteps),
        losses=np.asarray(callback.losses, dtype=np.float64),
        seconds=time.perf_counter() - began,
    )
    return result, discriminator
