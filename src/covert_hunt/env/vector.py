"""Batched envs on the batched core: N episodes in one :class:`HuntWorld`, not N env copies.

* :class:`TargetVectorEnv`, a Gymnasium ``VectorEnv`` for the target's side, what
  ``gymnasium.make_vec("CovertHuntTarget-v0", num_envs=N)`` returns. Spaces, rewards and the
  scripted hunters are those of :class:`~covert_hunt.env.target_env.CovertHuntTargetEnv`.
* :class:`HunterVectorEnv`, the hunters' side in PettingZoo's parallel API with a leading
  episode axis: observations, rewards, terminations and truncations are dicts of per-agent
  ``(N, ...)`` arrays; the target's policy (the shipped DDPG evader by default) runs inside.

Both reset finished episodes in the same step (Gymnasium's ``AutoresetMode.SAME_STEP``): the
step that ends an episode returns the first observation of the next one, and the last
observation of the one that ended in ``infos["final_obs"]`` (rows where ``infos["_final_obs"]``).
:mod:`covert_hunt.env.sb3` turns either into a Stable-Baselines3 ``VecEnv``.

Seeding: ``reset(seed=s)`` makes every later episode a function of ``s`` (episode b's k-th start
has entropy ``(s, b, k)`` in the world), so two vector envs reset with one seed and stepped
with the same actions stay identical.
"""

from __future__ import annotations

import gymnasium
import numpy as np
from gymnasium.vector import AutoresetMode
from gymnasium.vector.utils import batch_space

from covert_hunt.config import ConfigError, EnvConfig
from covert_hunt.env.spaces import action_box, observation_box, speed_bound
from covert_hunt.policies import Policy, make_hunter_policy, make_target_policy
from covert_hunt.policies.ddpg_evader import apply_residual
from covert_hunt.world import HuntWorld
from covert_hunt.world.scenario import evader_reward


def _check_num_envs(num_envs) -> int:
    if not isinstance(num_envs, (int, np.integer)) or isinstance(num_envs, bool) or num_envs < 1:
        raise ConfigError(f"num_envs must be an integer >= 1, got {num_envs!r}")
    return int(num_envs)


def _step_info(info) -> dict:
    return {"kl": info.kl.copy(), "covert_ok": info.covert_ok.copy(), "detected": info.detected.copy(),
            "captured": info.captured.copy()}


class _Batched:
    """What both envs share: the world, autoreset, the seeding of per-episode choices."""

    render_mode = None  # no rendering of a batch; the single-episode envs render

    def __init__(self, cfg: EnvConfig | None, num_envs: int):
        self.cfg = cfg or EnvConfig()
        self.num_envs = _check_num_envs(num_envs)
        self.world = HuntWorld(self.cfg, batch_size=self.num_envs)
        self._rng = np.random.default_rng()

    def _start(self, seed) -> None:
        if seed is not None:
            self._rng = np.random.default_rng(seed)
        self.world.reset(seed=int(self._rng.integers(2**62)) if seed is None else seed)

    def _autoreset(self, done: np.ndarray, final_obs, infos: dict) -> None:
        """Start the next episode wherever one ended, reporting what it ended on."""
        if not done.any():
            return
        infos["final_obs"] = final_obs
        infos["_final_obs"] = done.copy()
        self.world.reset(mask=done)
        self._restarted(done)

    def _restarted(self, mask: np.ndarray) -> None:
        """Per-episode state of the policies inside, for the episodes in ``mask``."""


class TargetVectorEnv(_Batched, gymnasium.vector.VectorEnv):
    """N target envs on one batched world (see the module docstring).

    Each episode draws its hunters from ``hunter_policies`` at every start; every policy acts
    on the whole batch and each episode takes its own one's action (the policies keep
    per-episode memory, so running them on a subset would break it).
    """

    metadata = {"autoreset_mode": AutoresetMode.SAME_STEP, "render_modes": []}

    def __init__(self, num_envs: int = 8, config: EnvConfig | None = None,
                 hunter_policies=("covert", "greedy"), base_policy=None, residual_scale: float = 1.0):
        _Batched.__init__(self, config, num_envs)
        if not hunter_policies:
            raise ConfigError("hunter_policies is empty; name at least one hunter policy")
        self.hunter_policies = [make_hunter_policy(p, self.cfg) if isinstance(p, str) else p
                                for p in hunter_policies]
        self.base = make_target_policy(base_policy, self.cfg) if isinstance(base_policy, str) else base_policy
        self.residual_scale = residual_scale
        self.single_observation_space = observation_box(
            self.world.target_layout, speed_bound(self.cfg, self.cfg.world.target_max_speed))
        self.single_action_space = action_box()
        self.observation_space = batch_space(self.single_observation_space, self.num_envs)
        self.action_space = batch_space(self.single_action_space, self.num_envs)
        self._choice = np.zeros(self.num_envs, dtype=np.int64)
        self._names = np.array([p.name for p in self.hunter_policies])

    def reset(self, *, seed=None, options=None):
        self._start(seed)
        self._restarted(np.ones(self.num_envs, dtype=bool))
        return self.world.target_observation(), {"hunters": self._names[self._choice]}

    def _restarted(self, mask):
        self._choice[mask] = self._rng.integers(len(self.hunter_policies), size=int(mask.sum()))
        for p in self.hunter_policies:
            p.reset(self.num_envs, mask)
        if self.base is not None:
            self.base.reset(self.num_envs, mask)

    def _hunter_actions(self):
        obs = self.world.hunter_observations()
        if len(self.hunter_policies) == 1:
            return self.hunter_policies[0].act(obs)
        actions = np.zeros((self.num_envs, self.world.M, 2))
        for k, policy in enumerate(self.hunter_policies):
            mine = self._choice == k
            actions[mine] = policy.act(obs)[mine]
        return actions

    def step(self, actions):
        actions = np.asarray(actions, dtype=float).reshape(self.num_envs, 2)
        hunter_actions = self._hunter_actions()
        if self.base is not None:
            actions = apply_residual(self.base.act(self.world.target_observation()), actions,
                                     self.residual_scale, self.cfg.world.target_max_speed)
        _, terminated, truncated, info = self.world.step(hunter_actions, actions)
        reward = evader_reward(info, terminated, truncated, self.cfg)
        infos = {**_step_info(info), "hunters": self._names[self._choice]}
        obs = self.world.target_observation()
        self._autoreset(terminated | truncated, obs, infos)
        if "final_obs" in infos:
            obs = self.world.target_observation()
        return obs, reward, terminated, truncated, infos


class HunterVectorEnv(_Batched):
    """The hunters' parallel env over N episodes at once (see the module docstring).

    ``observation_space(agent)`` and ``action_space(agent)`` are one agent's single-episode
    spaces, as in :class:`~covert_hunt.env.covert_hunt_v0.CovertHuntParallelEnv`; every array
    returned has the episode axis first. Every hunter receives the shared reward of eq. 16-19.
    """

    metadata = {"name": "covert_hunt_v0_vector", "autoreset_mode": AutoresetMode.SAME_STEP}

    def __init__(self, num_envs: int = 8, config: EnvConfig | None = None,
                 target_policy: str | Policy = "ddpg"):
        _Batched.__init__(self, config, num_envs)
        self.possible_agents = [f"hunter_{i}" for i in range(self.world.M)]
        self.agents = list(self.possible_agents)
        self.target_policy = make_target_policy(target_policy, self.cfg) if isinstance(target_policy, str) \
            else target_policy
        self._obs_space = observation_box(self.world.hunter_layout,
                                          speed_bound(self.cfg, self.cfg.world.hunter_max_speed))
        self._act_spaces = {a: action_box() for a in self.possible_agents}

    def observation_space(self, agent: str) -> gymnasium.spaces.Box:
        return self._obs_space

    def action_space(self, agent: str) -> gymnasium.spaces.Box:
        return self._act_spaces[agent]

    def _split(self, obs: np.ndarray) -> dict:
        return {a: obs[:, i] for i, a in enumerate(self.possible_agents)}

    def reset(self, seed=None, options=None):
        self._start(seed)
        self._restarted(np.ones(self.num_envs, dtype=bool))
        return self._split(self.world.hunter_observations()), {}

    def _restarted(self, mask):
        self.target_policy.reset(self.num_envs, mask)

    def step(self, actions: dict):
        missing = [a for a in self.possible_agents if a not in actions]
        if missing:
            raise KeyError(f"actions missing for agents {missing}")
        hunter_actions = np.stack([np.asarray(actions[a], dtype=float).reshape(self.num_envs, 2)
                                   for a in self.possible_agents], 1)
        target_action = self.target_policy.act(self.world.target_observation())
        reward, terminated, truncated, info = self.world.step(hunter_actions, target_action)
        infos = _step_info(info)
        obs = self.world.hunter_observations()
        self._autoreset(terminated | truncated, obs, infos)
        if "final_obs" in infos:
            obs = self.world.hunter_observations()
        agents = self.possible_agents
        return (self._split(obs), dict.fromkeys(agents, reward), dict.fromkeys(agents, terminated),
                dict.fromkeys(agents, truncated), infos)

    def close(self) -> None:
        pass
