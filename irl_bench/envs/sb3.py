"""Stable-Baselines3's ``VecEnv`` interface over the native vector env.

SB3 is heavy to import, so nothing in :mod:`irl_bench` imports this module when it is
imported (the adversarial fits import it when they run); import it where SB3 is used::

    from stable_baselines3 import PPO
    from irl_bench.envs.sb3 import SB3VectorEnv

    venv = SB3VectorEnv.make("irl_bench/Grid16-seed140-v0", num_envs=16)
    PPO("MlpPolicy", venv, n_steps=64).learn(10_000)

SB3 resets a copy in the step that ends its episode and hands the ended episode's last
observation over in ``infos[i]["terminal_observation"]``: Gymnasium's ``SAME_STEP``
autoreset, which is the mode the wrapped environment must use.
"""

from __future__ import annotations

from collections.abc import Sequence
from typing import Any

import gymnasium
import numpy as np
from gymnasium.vector import AutoresetMode, VectorEnv
from stable_baselines3.common.vec_env.base_vec_env import (
    VecEnv,
    VecEnvIndices,
    VecEnvObs,
    VecEnvStepReturn,
)

from irl_bench.envs.vector import TabularVectorEnv
from irl_bench.mdp import MDPError


class SharedVecEnv(VecEnv):
    """What every SB3 ``VecEnv`` over one Gymnasium vector env (:attr:`venv`) of a tabular
    world shares: its copies share one model, so an attribute is the vector env's for
    every copy, nothing can be set or called per copy, no copy is wrapped, and there are
    no images.  :class:`SB3VectorEnv` and the adversarial fits' recording env
    (:class:`irl_bench.algorithms.adversarial.TransitionVecEnv`) derive from it."""

    venv: VectorEnv

    def close(self) -> None:
        self.venv.close()

    def get_attr(self, attr_name: str, indices: VecEnvIndices = None) -> list[Any]:
        value = getattr(self.venv, attr_name)
        return [value for _ in self._get_indices(indices)]

    def set_attr(self, attr_name: str, value: Any, indices: VecEnvIndices = None) -> None:
        raise MDPError(
            f"{type(self).__name__} copies share one environment; set attributes on .venv"
        )

    def env_method(
        self,
        method_name: str,
        *method_args: Any,
        indices: VecEnvIndices = None,
        **method_kwargs: Any,
    ) -> list[Any]:
        raise MDPError(
            f"{type(self).__name__} copies share one environment; call {method_name} on .venv"
        )

    def env_is_wrapped(
        self, wrapper_class: type[gymnasium.Wrapper], indices: VecEnvIndices = None
    ) -> list[bool]:
        return [False for _ in self._get_indices(indices)]

    def get_images(self) -> Sequence[np.ndarray | None]:
        return [None for _ in range(self.num_envs)]


class SB3VectorEnv(SharedVecEnv):
    """A :class:`~irl_bench.envs.vector.TabularVectorEnv` (in ``SAME_STEP`` autoreset
    mode), or a Gymnasium ``VectorWrapper`` of one (such as the budgeted env of an
    interactive fit, :mod:`irl_bench.experiment.budget`: its steps go through the
    wrapper), as an SB3 ``VecEnv``: observations ``[num_envs]`` state indices, rewards
    float32, ``dones = truncated``, and per copy an info dict with the single env's keys
    (``row``, ``col`` on grids), ``TimeLimit.truncated`` and, when done,
    ``terminal_observation``, as SB3's ``DummyVecEnv`` gives.

    ``seed(n)`` seeds the one generator of all copies at the next ``reset``.
    """

    def __init__(self, venv: VectorEnv) -> None:
        if not isinstance(venv, VectorEnv) or not isinstance(venv.unwrapped, TabularVectorEnv):
            raise MDPError(
                "SB3VectorEnv wraps a TabularVectorEnv or a VectorWrapper of one; got "
                f"{type(venv).__name__}"
                + (f" of {type(venv.unwrapped).__name__}" if isinstance(venv, VectorEnv) else "")
            )
        if venv.metadata["autoreset_mode"] is not AutoresetMode.SAME_STEP:
            raise MDPError(
                "SB3VectorEnv needs autoreset_mode='SameStep' (SB3 resets in the step that "
                f"ends an episode); the env uses {venv.metadata['autoreset_mode'].value!r}: "
                "build it with SB3VectorEnv.make(...) or pass autoreset_mode='SameStep'"
            )
        self.venv = venv
        self._actions: np.ndarray | None = None
        super().__init__(venv.num_envs, venv.single_observation_space, venv.single_action_space)

    @classmethod
    def make(cls, env_id: str, num_envs: int, **kwargs: Any) -> SB3VectorEnv:
        """``gymnasium.make_vec(env_id, num_envs, vectorization_mode="vector_entry_point",
        autoreset_mode="SameStep", **kwargs)`` wrapped for SB3."""
        venv = gymnasium.make_vec(
            env_id,
            num_envs=num_envs,
            vectorization_mode="vector_entry_point",
            autoreset_mode=AutoresetMode.SAME_STEP,
            **kwargs,
        )
        return cls(venv)  # type: ignore[arg-type]

    def reset(self) -> VecEnvObs:
        if any(self._options):
            raise MDPError("SB3VectorEnv takes no reset options; reset the wrapped venv instead")
        seed = self._seeds[0]
        obs, infos = self.venv.reset(seed=seed)
        self.reset_infos = self._split(infos, np.ones(self.num_envs, dtype=bool))
        self._reset_seeds()
        self._reset_options()
        return obs

    def step_async(self, actions: np.ndarray) -> None:
        self._actions = np.asarray(actions).reshape(self.num_envs)

    def step_wait(self) -> VecEnvStepReturn:
        if self._actions is None:
            raise MDPError("call step_async(actions) before step_wait()")
        obs, rewards, terminated, truncated, infos = self.venv.step(self._actions)
        self._actions = None
        dones = terminated | truncated
        per_env = self._split(infos, np.ones(self.num_envs, dtype=bool))
        if dones.any():
            # The info of the ended episode's last step, as DummyVecEnv reports it.
            finals = self._split(infos["final_info"], infos["_final_info"])
            for done in np.flatnonzero(dones):
                last = int(infos["final_obs"][done])
                per_env[done] = {**finals[done], "terminal_observation": last}
        for info, cut, ended in zip(per_env, truncated, terminated, strict=True):
            info["TimeLimit.truncated"] = bool(cut and not ended)
        return obs, rewards.astype(np.float32), dones, per_env

    def _split(self, infos: dict[str, Any], mask: np.ndarray) -> list[dict[str, Any]]:
        """One dict per copy from batched infos (keys ``k`` with masks ``_k``)."""
        keys = [k for k in infos if not k.startswith("_") and not k.startswith("final_")]
        out: list[dict[str, Any]] = [{} for _ in range(self.num_envs)]
        for key in keys:
            values, present = infos[key], infos[f"_{key}"] & mask
            for i in np.flatnonzero(present):
                out[i][key] = values[i].item()
        return out
