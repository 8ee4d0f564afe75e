"""``covert_hunt_v0``: M hunter AUVs encircle an eavesdropping target (PettingZoo).

A thin adapter over one episode of :class:`covert_hunt.world.HuntWorld`; the physics lives
there and only there. ``parallel_env()`` is the parallel API; ``env()`` / ``raw_env()`` the AEC
API over it (PettingZoo's ``parallel_to_aec``: hunters act in turn, the world steps once every
hunter has). ``max_cycles`` overrides ``world.max_steps``. Render modes: ``rgb_array`` (a frame)
and ``human`` (a matplotlib window, shown by the interactive backend; none on a headless one).

Agents
    ``hunter_0`` (carries the jammer, never transmits), ``hunter_1`` ... ``hunter_{M-1}``
    (transmit once per decision in their own TDMA slot). With ``target_as_agent=True`` the
    target is the agent ``target``; otherwise a target policy runs inside (the shipped DDPG
    evader by default; ``target_policy="scripted"`` for the scripted one).

Spaces
    ======== ================================================================ ==========
    agent    observation (float32, layout ``world.hunter_layout`` / ``target_layout``) action
    ======== ================================================================ ==========
    hunter_i velocity/V_1 (2), heading cos/sin (2), position (2), t/h (1),       Box[-1,1]^2
             obstacles K x (x, y, r) (3K), other hunters (2(M-1)),
             target (x, y, sensed) (3), one-hot id (M)
    target   velocity/V_2 (2), heading (2), position (2), t/h (1), obstacles     Box[-1,1]^2
             (3K), hunters M x (x, y, known) (3M), alert (1)
    ======== ================================================================ ==========

    Positions are normalised to [-1, 1] over the arena. An action (a_0, a_1) commands heading
    theta = pi a_0 and through-water speed v = V_max (a_1 + 1)/2 (eq. 15), held for one decision
    period T_d and tracked by the autopilot.

Rewards
    Every hunter receives the shared reward of eq. 16-19
    (:func:`covert_hunt.world.scenario.hunter_reward`). The target (when an agent) receives the
    evader reward of :mod:`covert_hunt.env.target_env`.

Termination and truncation
    Terminated on capture: all hunters within R_2 of the target and the largest angular gap
    between them seen from the target below ``world.encirclement_max_gap_deg`` (180 deg: the
    target inside their convex hull). Truncated after ``world.max_steps`` decisions.

Info (per agent, the same dict for all)
    ``kl`` (per-step D), ``covert_ok``, ``detected``, ``captured``, ``collisions`` (hunters'
    contacts this step), ``distances`` (hunter-target, m), ``target_sensed``.

Version history
    v0: first release (dynamics, channel and rules of ``docs/model.md``).
"""

from __future__ import annotations

import gymnasium
import numpy as np
from pettingzoo import ParallelEnv

from covert_hunt.config import ConfigError, EnvConfig
from covert_hunt.env.spaces import action_box, observation_box, speed_bound
from covert_hunt.policies import Policy, make_target_policy
from covert_hunt.world import HuntWorld
from covert_hunt.world.core import ENV_ID
from covert_hunt.world.scenario import evader_reward

RENDER_MODES = ("rgb_array", "human")


class CovertHuntParallelEnv(ParallelEnv):
    metadata = {"name": ENV_ID, "render_modes": list(RENDER_MODES), "is_parallelizable": True,
                "render_fps": 10}

    def __init__(self, config: EnvConfig | None = None, target_policy: str | Policy = "ddpg",
                 target_as_agent: bool = False, render_mode: str | None = None, max_cycles: int | None = None):
        self.cfg = config or EnvConfig()
        if render_mode not in (None, *RENDER_MODES):
            raise ValueError(f"render_mode '{render_mode}' is not supported; use None, 'rgb_array' or 'human'")
        if max_cycles is not None:
            if not isinstance(max_cycles, (int, np.integer)) or isinstance(max_cycles, bool) or max_cycles < 1:
                raise ConfigError(f"max_cycles must be an integer >= 1, got {max_cycles!r}")
            self.cfg = self.cfg.override([f"world.max_steps={int(max_cycles)}"])
        self.render_mode = render_mode
        self._window = None
        self.world = HuntWorld(self.cfg, batch_size=1)
        M = self.world.M
        self.hunters = [f"hunter_{i}" for i in range(M)]
        self.target_as_agent = target_as_agent
        self.possible_agents = self.hunters + (["target"] if target_as_agent else [])
        self.agents: list[str] = []
        self.target_policy = None if target_as_agent else (
            make_target_policy(target_policy, self.cfg) if isinstance(target_policy, str) else target_policy)
        w = self.cfg.world
        hunter_box = observation_box(self.world.hunter_layout, speed_bound(self.cfg, w.hunter_max_speed))
        target_box = observation_box(self.world.target_layout, speed_bound(self.cfg, w.target_max_speed))
        act = action_box()
        self.observation_spaces = {a: hunter_box for a in self.hunters}
        self.action_spaces = {a: act for a in self.hunters}
        if target_as_agent:
            self.observation_spaces["target"] = target_box
            self.action_spaces["target"] = act
        gs = self.world.global_state().shape[1]
        self.state_space = gymnasium.spaces.Box(-2.0, 2.0, (gs,), dtype=np.float32)
        self._target_obs = None

    def observation_space(self, agent):
        return self.observation_spaces[agent]

    def action_space(self, agent):
        return self.action_spaces[agent]

    def _observations(self):
        obs = dict(zip(self.hunters, self.world.hunter_observations()[0], strict=True))
        self._target_obs = self.world.target_observation()
        if self.target_as_agent:
            obs["target"] = self._target_obs[0]
        return obs

    def reset(self, seed=None, options=None):
        self.world.reset(seed=seed)
        if self.target_policy is not None:
            self.target_policy.reset(1)
        self.agents = list(self.possible_agents)
        return self._observations(), {a: {} for a in self.agents}

    def step(self, actions):
        if not self.agents:
            raise RuntimeError("step() called on a finished episode; call reset() first")
        missing = [a for a in self.agents if a not in actions]
        if missing:
            raise KeyError(f"actions missing for agents {missing}")
        hunter_actions = np.stack([np.asarray(actions[a], dtype=float) for a in self.hunters])[None]
        if self.target_as_agent:
            target_action = np.asarray(actions["target"], dtype=float)[None]
        else:
            target_action = self.target_policy.act(self._target_obs)
        reward, terminated, truncated, info = self.world.step(hunter_actions, target_action)
        obs = self._observations()
        step_info = {"kl": float(info.kl[0]), "covert_ok": bool(info.covert_ok[0]),
                     "detected": bool(info.detected[0]), "captured": bool(info.captured[0]),
                     "collisions": info.collisions[0, :-1].copy(), "distances": info.distances[0].copy(),
                     "target_sensed": bool(info.target_sensed[0])}
        rewards = {a: float(reward[0]) for a in self.hunters}
        if self.target_as_agent:
            rewards["target"] = float(evader_reward(info, terminated, truncated, self.cfg)[0])
        terms = {a: bool(terminated[0]) for a in self.agents}
        truncs = {a: bool(truncated[0]) for a in self.agents}
        infos = {a: dict(step_info) for a in self.agents}
        if terminated[0] or truncated[0]:
            self.agents = []
        return obs, rewards, terms, truncs, infos

    def state(self):
        return self.world.global_state()[0]

    def render(self):
        if self.render_mode is None:
            gymnasium.logger.warn("render() without render_mode; pass render_mode='rgb_array'")
            return None
        from covert_hunt.viz.plots import render_frame
        w = self.world
        frame = render_frame(w.vehicles[0, :, :2], w.obstacles[0], self.cfg.world.arena_size,
                             self.cfg.world.attack_radius)
        if self.render_mode == "rgb_array":
            return frame
        self._show(frame)
        return None

    def _show(self, frame) -> None:
        """Draw ``frame`` in a window that lives as long as the env (``human`` mode)."""
        import matplotlib.pyplot as plt

        if self._window is None:
            fig, ax = plt.subplots()
            ax.set_axis_off()
            self._window = (fig, ax.imshow(frame))
        else:
            self._window[1].set_data(frame)
        self._window[0].canvas.draw_idle()
        if plt.get_backend().lower() != "agg":  # a headless backend has no window to refresh
            plt.pause(1.0 / self.metadata["render_fps"])

    def close(self):
        if self._window is not None:
            import matplotlib.pyplot as plt

            plt.close(self._window[0])
            self._window = None


def parallel_env(config: EnvConfig | None = None, **kwargs) -> CovertHuntParallelEnv:
    """The PettingZoo parallel environment ``covert_hunt_v0`` (see this module's docstring)."""
    return CovertHuntParallelEnv(config, **kwargs)


def raw_env(config: EnvConfig | None = None, **kwargs):
    """The AEC environment (PettingZoo's ``parallel_to_aec`` of :func:`parallel_env`)."""
    from pettingzoo.utils.conversions import parallel_to_aec

    return parallel_to_aec(parallel_env(config, **kwargs))


def env(config: EnvConfig | None = None, **kwargs):
    """The AEC environment, as PettingZoo's ``env()`` convention names it (order-enforcing)."""
    return raw_env(config, **kwargs)
