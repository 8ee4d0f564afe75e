"""``CovertHuntTarget-v0``: the target's side of the hunt as a Gymnasium env (for the evader).

The hunters are scripted inside: at each reset one behaviour is drawn from ``hunter_policies``
with the env's seeded generator, so a learner faces a mix (covert-aware, greedy, ...). The
physics is the batched world with B = 1.

Observation: the target's vector (``covert_hunt.world.scenario.target_layout``).
Action: Box[-1, 1]^2, heading theta = pi a_0 and speed v = V_2 (a_1 + 1)/2.
Reward (:func:`covert_hunt.world.scenario.evader_reward`): ``ALIVE_BONUS`` per decision survived, half the mean hunter
distance in km, ``GAP_WEIGHT`` * (largest gap in blocked escape directions / pi - 1) (negative
once the ring closes: the capture rule's own measure, privileged training-time information the
policy never observes), ``-CAPTURE_PENALTY`` on capture, ``+ESCAPE_BONUS`` on reaching the
horizon, ``-COLLISION_PENALTY`` per contact with a wall or an obstacle. Terminated on capture;
truncated after ``world.max_steps`` decisions.

With ``base_policy`` (e.g. the scripted evader) the action is a *residual*: the learner's
output bends the base policy's velocity (:func:`covert_hunt.policies.ddpg_evader.apply_residual`),
so learning starts from the base behaviour and can only add to it.
"""

from __future__ import annotations

import gymnasium
import numpy as np

from covert_hunt.config import EnvConfig
from covert_hunt.env.spaces import action_box, observation_box, speed_bound
from covert_hunt.policies import make_hunter_policy, make_target_policy
from covert_hunt.policies.ddpg_evader import apply_residual
from covert_hunt.world import HuntWorld
from covert_hunt.world.scenario import evader_reward


class CovertHuntTargetEnv(gymnasium.Env):
    metadata = {"render_modes": ["rgb_array"], "render_fps": 10}

    def __init__(self, config: EnvConfig | None = None, hunter_policies=("covert", "greedy"),
                 render_mode: str | None = None, base_policy=None, residual_scale: float = 1.0):
        self.cfg = config or EnvConfig()
        if render_mode not in (None, "rgb_array"):
            raise ValueError(f"render_mode '{render_mode}' is not supported; use None or 'rgb_array'")
        self.render_mode = render_mode
        self.world = HuntWorld(self.cfg, batch_size=1)
        self.hunter_policies = [make_hunter_policy(p, self.cfg) if isinstance(p, str) else p
                                for p in hunter_policies]
        self.hunters = self.hunter_policies[0]
        self.base = make_target_policy(base_policy, self.cfg) if isinstance(base_policy, str) else base_policy
        self.residual_scale = residual_scale
        self.observation_space = observation_box(self.world.target_layout,
                                                 speed_bound(self.cfg, self.cfg.world.target_max_speed))
        self.action_space = action_box()

    def reset(self, *, seed=None, options=None):
        super().reset(seed=seed)
        self.world.reset(seed=int(self.np_random.integers(2**62)))
        self.hunters = self.hunter_policies[int(self.np_random.integers(len(self.hunter_policies)))]
        self.hunters.reset(1)
        if self.base is not None:
            self.base.reset(1)
        return self.world.target_observation()[0], {"hunters": self.hunters.name}

    def step(self, action):
        if self.world.done[0]:  # as the PettingZoo env does: an ended episode is not stepped on
            raise RuntimeError("step() called on a finished episode; call reset() first")
        hunter_actions = self.hunters.act(self.world.hunter_observations())
        target_action = np.asarray(action, dtype=float)[None]
        if self.base is not None:
            obs = self.world.target_observation()
            target_action = apply_residual(self.base.act(obs), target_action, self.residual_scale,
                                           self.cfg.world.target_max_speed)
        _, terminated, truncated, info = self.world.step(hunter_actions, target_action)
        reward = float(evader_reward(info, terminated, truncated, self.cfg)[0])
        out = {"kl": float(info.kl[0]), "detected": bool(info.detected[0]),
               "captured": bool(info.captured[0]), "hunters": self.hunters.name}
        return self.world.target_observation()[0], reward, bool(terminated[0]), bool(truncated[0]), out

    def render(self):
        if self.render_mode is None:
            return None
        from covert_hunt.viz.plots import render_frame
        w = self.world
        return render_frame(w.vehicles[0, :, :2], w.obstacles[0], self.cfg.world.arena_size,
                            self.cfg.world.attack_radius)
