"""Stable-Baselines3 ``VecEnv`` views of the batched envs, so SB3 trains at the core's speed.

* ``SB3VecEnv(TargetVectorEnv(N))``: N target envs.
* ``SB3VecEnv(HunterVectorEnv(N))``: N x M sub-envs, one per hunter of each episode, with one
  policy shared by all hunters (parameter sharing, as SuperSuit's ``pettingzoo_env_to_vec_env``
  gives for a PettingZoo env): sub-env ``b * M + i`` is hunter i of episode b, its reward the
  shared eq. 16-19 reward of episode b.

SB3's conventions: ``dones = terminated | truncated``, and a finished sub-env's ``infos[k]`` holds
``terminal_observation`` and ``TimeLimit.truncated``. Wrap with SB3's ``VecMonitor`` for episode
returns in the logs.

    from stable_baselines3 import PPO
    from stable_baselines3.common.vec_env import VecMonitor
    from covert_hunt.env.sb3 import SB3VecEnv
    from covert_hunt.env.vector import TargetVectorEnv

    env = VecMonitor(SB3VecEnv(TargetVectorEnv(num_envs=64)))
    PPO("MlpPolicy", env, n_steps=64, batch_size=1024).learn(50_000)
"""

from __future__ import annotations

import numpy as np
from stable_baselines3.common.vec_env import VecEnv

from covert_hunt.env.vector import HunterVectorEnv, TargetVectorEnv


class SB3VecEnv(VecEnv):
    """A :class:`TargetVectorEnv` or :class:`HunterVectorEnv` as an SB3 ``VecEnv``."""

    def __init__(self, env: TargetVectorEnv | HunterVectorEnv):
        if not isinstance(env, (TargetVectorEnv, HunterVectorEnv)):
            raise TypeError(f"SB3VecEnv wraps a TargetVectorEnv or a HunterVectorEnv, not {type(env).__name__}")
        self.env = env
        self._hunters = isinstance(env, HunterVectorEnv)
        self._agents = env.world.M if self._hunters else 1
        if self._hunters:
            agent = env.possible_agents[0]
            obs_space, act_space = env.observation_space(agent), env.action_space(agent)
        else:
            obs_space, act_space = env.single_observation_space, env.single_action_space
        super().__init__(env.num_envs * self._agents, obs_space, act_space)
        self._actions = None

    # -------------------------------------------------------------- layout
    def _flat(self, obs) -> np.ndarray:
        """(N, M, d) hunters' or (N, d) target's observations to (num_envs, d)."""
        if self._hunters:
            obs = np.stack([obs[a] for a in self.env.possible_agents], 1)
        return np.asarray(obs, dtype=np.float32).reshape(self.num_envs, -1)

    def _per_agent(self, values: np.ndarray) -> np.ndarray:
        """(N,) per-episode values repeated for each of its agents."""
        return np.repeat(values, self._agents)

    # ------------------------------------------------------------- VecEnv
    def reset(self):
        seed = self._seeds[0] if self._seeds and self._seeds[0] is not None else None
        obs, _ = self.env.reset(seed=seed)
        self._reset_seeds()
        return self._flat(obs)

    def step_async(self, actions: np.ndarray) -> None:
        self._actions = np.asarray(actions, dtype=float).reshape(self.env.num_envs, self._agents, 2)

    def step_wait(self):
        if self._hunters:
            actions = {a: self._actions[:, i] for i, a in enumerate(self.env.possible_agents)}
            obs, rewards, terms, truncs, infos = self.env.step(actions)
            agent = self.env.possible_agents[0]
            reward, terminated, truncated = rewards[agent], terms[agent], truncs[agent]
        else:
            obs, reward, terminated, truncated, infos = self.env.step(self._actions[:, 0])
        done = terminated | truncated
        flat = self._flat(obs)
        out = [{} for _ in range(self.num_envs)]
        if done.any():
            final = infos["final_obs"]
            final = self._flat({a: final[:, i] for i, a in enumerate(self.env.possible_agents)}
                               if self._hunters else final)
            for k in np.flatnonzero(self._per_agent(done)):
                b = k // self._agents
                out[k] = {"terminal_observation": final[k],
                          "TimeLimit.truncated": bool(truncated[b] and not terminated[b])}
        return (flat, self._per_agent(reward).astype(np.float32), self._per_agent(done), out)

    def close(self) -> None:
        pass

    # Every sub-env is a view of one batched env: attributes and methods are the env's own.
    def _indices(self, indices) -> list[int]:
        return list(range(self.num_envs)) if indices is None else (
            [indices] if isinstance(indices, int) else list(indices))

    def get_attr(self, attr_name, indices=None):
        return [getattr(self.env, attr_name) for _ in self._indices(indices)]

    def set_attr(self, attr_name, value, indices=None):
        setattr(self.env, attr_name, value)

    def env_method(self, method_name, *method_args, indices=None, **method_kwargs):
        result = getattr(self.env, method_name)(*method_args, **method_kwargs)
        return [result for _ in self._indices(indices)]

    def env_is_wrapped(self, wrapper_class, indices=None):
        return [False for _ in self._indices(indices)]
