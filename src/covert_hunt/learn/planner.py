"""A diffusion planner is a policy: observations in, actions out, its plan kept for inspection.

Planning (Decision Diffuser / MADiff style): sample a joint trajectory of H plan states with the
scheduler's reverse process, the first step inpainted with the current (joint-view) state and
classifier-free guidance toward a target return; then each hunter acts with its own inverse
dynamics f_phi^i(s_now^i, s_next^i) toward the next planned state (or, ``inverse_model='vehicle'``,
steers for it with the vehicle's known limits). Plans are made for every
running episode (and, decentralised, for every hunter's own view) in one batched network call
per denoising step, and remade every ``replan_every`` decisions.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
import torch
from diffusers import DDIMScheduler, DDPMScheduler

from covert_hunt.learn.configs import check_choices, check_ranges
from covert_hunt.learn.features import (
    EgoFeatures,
    TargetTracker,
    plan_origin,
    plan_state,
    planned_relative_positions,
    teammate_observations,
    to_plan_frame,
)
from covert_hunt.learn.guidance import CovertGuidance
from covert_hunt.policies.base import Policy, avoidance, velocity_to_action
from covert_hunt.policies.decode import decode_hunters

INVERSE_MODELS = ("learned", "vehicle")


@dataclass(frozen=True)
class SamplingConfig:
    """How a trained diffusion planner samples its plans and acts on them: the options an ``@``
    row (``amadp@inverse_model=learned,covert_guidance=0``) or ``--plan-opt`` change at
    evaluation, apart from what the planner learned (its training config holds this one)."""

    sampler: str = "ddim"
    """evaluation sampler: ddpm (all K steps) or ddim"""
    sampling_steps: int = 20
    """DDIM steps at evaluation (10 halves a decision's cost; on validation episodes it changed
    success by -1.5 [-8, +5] points against 20, not shown either way; docs/amadp.md)"""
    guidance: float = 1.2
    """classifier-free guidance weight w at sampling (Decision Diffuser default)"""
    target_covert: float = 1.0
    """test-time covert condition: the fraction of covert steps asked of a plan (1: throughout)"""
    replan_every: int = 8
    """decisions between replans (8 x 20 s = 160 s of a 800 s plan)"""
    decentralised: bool = True
    """CTDE: each hunter plans from its own observation"""
    covert_guidance: float = 1000.0
    """D-guided sampling (beyond the paper): step [m^2 per unit ln D] down the gradient of a
    penalty on the planned formations' D at every denoising step (learn/guidance.py); 0: off,
    the paper's sampling. With ``inverse_model=vehicle`` (the default) it makes
    the planner covert without a guard: 1.5 % of the steps after the first covert one violate
    the bound against 39.9 % for the paper's execution (docs/log/amadp.md)"""
    covert_guidance_radius: float = 0.0
    """D-guided sampling for a target this many metres off the planned one, at its worst (the jammer
    further, the transmitters nearer: the covert guard's worst case, learn/guidance.py); 0: the
    planned target itself. A sampling option (``--plan-opt``): give the guard's radius so the
    planner proposes what the guard keeps (docs/log/guard.md)"""
    inverse_model: str = "vehicle"
    """how a hunter acts toward its planned next state: learned (f_phi, eq. 23: the paper's) or
    vehicle (beyond the paper, the default: while the target is sensed, steer
    for the planned position relative to the target's predicted one within the vehicle's speed,
    with the scripted controllers' obstacle repulsion; f_phi, still trained, acts while it is
    not; learn/planner.py)"""

    def __post_init__(self):
        check_choices(self, {"sampler": ("ddpm", "ddim"), "inverse_model": INVERSE_MODELS})
        check_ranges(self, {"sampling_steps": (1, None), "guidance": (0.0, None), "target_covert": (0.0, 1.0),
                            "replan_every": (1, None), "covert_guidance": (0.0, None),
                            "covert_guidance_radius": (0.0, None)})


def make_scheduler(kind: str, config: dict):
    """DDPM or DDIM built from the same recorded training-scheduler arguments."""
    if kind == "ddpm":
        return DDPMScheduler.from_config(config)
    if kind == "ddim":
        return DDIMScheduler.from_config(config)
    raise ValueError(f"sampler must be 'ddpm' or 'ddim', got '{kind}'")


@torch.no_grad()
def sample_plans(net, scheduler, first, returns, episode_time, steps: int, guidance: float,
                 temperature: float, generator: torch.Generator, state=None, guide=None,
                 noise: torch.Tensor | None = None) -> torch.Tensor:
    """Reverse diffusion of joint plans (B, M, H, F) with the first step fixed to ``first``
    (plan frame), toward the conditions ``returns`` (B, C), conditioned on ``state`` (the
    denoiser's state input, (B, M, state_dim); ``first`` when None). ``guide`` (x -> x), applied
    after every denoising step, steers the samples (:class:`~covert_hunt.learn.guidance.CovertGuidance`).
    ``noise``: the initial sample (B, M, H, F), drawn here at ``temperature`` when None."""
    B, M, F = first.shape
    H = net.horizon
    scheduler.set_timesteps(steps)
    x = temperature * torch.randn((B, M, H, F), generator=generator) if noise is None else noise.clone()
    keep = torch.cat([torch.ones(B), torch.zeros(B)])
    state2 = (first if state is None else state).repeat(2, 1, 1)
    for k in scheduler.timesteps:
        x[:, :, 0] = first
        kk = torch.full((2 * B,), int(k), dtype=torch.long)
        eps = net(x.repeat(2, 1, 1, 1), kk, returns.repeat(2, 1), episode_time.repeat(2), keep, state2)
        eps_c, eps_u = eps[:B], eps[B:]
        x = scheduler.step(eps_u + guidance * (eps_c - eps_u), k, x, generator=generator).prev_sample
        if guide is not None:
            x = guide(x)
    x[:, :, 0] = first
    return x


class DiffusionPlanner(Policy):
    """Acts through a trained planner (AMADP or MADiff), batched over episodes and hunters.

    ``target`` is the condition asked of every plan: [normalised return-to-go] or [return,
    covert fraction]. ``covert_guidance`` > 0 steers every denoising step toward covert
    formations (D-guided sampling, :mod:`~covert_hunt.learn.guidance`). ``inverse_model``:
    ``learned`` acts through f_phi (eq. 23); ``vehicle`` (beyond the paper), while the target is
    sensed, steers each hunter for the position its plan asks of it at the end of the decision
    (:func:`vehicle_inverse_dynamics`), f_phi acting while it is not. Plans live in the frame
    of :func:`~covert_hunt.learn.features.to_plan_frame`; the denoiser is conditioned on the
    planning hunter's (normalised) egocentric view of every hunter, and each hunter's inverse
    dynamics reads its own egocentric features.
    """

    @property
    def plans_covertly(self) -> bool:
        """With D-guided sampling on, its plans are pushed under the bound at every denoising step."""
        return self.covert_guidance > 0

    def __init__(self, cfg, net, inverse_dynamics, norm, plan_norm, scheduler_config: dict, target,
                 sampler: str = "ddim", steps: int = 10, guidance: float = 1.2, temperature: float = 0.5,
                 replan_every: int = 4, decentralised: bool = True, seed: int = 0, name: str = "planner",
                 lookahead: int = 1, frame: str = "target", covert_guidance: float = 0.0,
                 covert_features: bool = False, clock: bool = True, inverse_model: str = "learned",
                 covert_guidance_radius: float = 0.0):
        super().__init__(cfg)
        if inverse_model not in INVERSE_MODELS:
            raise ValueError(f"inverse_model must be one of {INVERSE_MODELS}, got '{inverse_model}'")
        self.inverse_model = inverse_model
        self.net, self.inv, self.norm, self.plan_norm = net.eval(), inverse_dynamics.eval(), norm.eval(), plan_norm
        self.scheduler = make_scheduler(sampler, scheduler_config)
        self.steps = steps if sampler == "ddim" else scheduler_config["num_train_timesteps"]
        self.guidance, self.temperature = guidance, temperature
        self.target = torch.as_tensor(np.atleast_1d(np.asarray(target, np.float32)))
        self.replan_every = replan_every
        self.decentralised, self.name = decentralised, name
        self.lookahead = lookahead  # act toward the planned state this many decisions ahead
        self.frame = frame
        self.covert_guidance = covert_guidance  # D-guided sampling's weight (0: off)
        self.covert_guidance_radius = covert_guidance_radius  # its worst-case target offset [m]
        self.generator = torch.Generator().manual_seed(seed)
        self.M = cfg.world.num_hunters
        self.encoder = EgoFeatures(cfg, covert=covert_features, time=clock)  # as the networks were trained
        self.clock = clock
        self.tracker = TargetTracker(cfg)
        self.plan = None          # (B, M, H, F): each hunter's own planned trajectory (plan frame)
        self.origin = None        # (B, M, 4): each hunter's plan frame origin, own and target [m]
        self.age = None           # decisions since each episode's plan was made
        self.network_calls = 0

    def reset(self, batch_size, mask=None):
        self.tracker.reset(batch_size, mask)
        if self.age is None or mask is None or len(self.age) != batch_size:
            self.age = np.full(batch_size, 10**9)
            self.ended = np.zeros(batch_size, bool)
            self.plan = None
        else:
            self.age[np.asarray(mask, dtype=bool)] = 10**9
            self.ended[np.asarray(mask, dtype=bool)] = False

    def finish(self, ended):
        self.ended = np.asarray(ended, bool).copy()

    def _replan(self, obs, est, which):
        M, lay, arena = self.M, self.hunter_layout, self.cfg.world.arena_size
        # an episode that is over is not planned for, but its initial noise is drawn all the same,
        # so the running episodes' plans do not depend on which others have ended (DDIM draws
        # nothing after it; DDPM draws at every step, so under DDPM every due plan is computed)
        run = ~self.ended[which] if isinstance(self.scheduler, DDIMScheduler) else np.ones(int(which.sum()), bool)
        sub, sub_est = obs[which], est[which]                                   # (b, M, D), (b, M, 3)
        tnow = torch.as_tensor(lay.take(sub[:, 0], "time")[:, 0] * float(self.clock), dtype=torch.float32)
        if self.decentralised:  # every hunter rebuilds the joint picture from its own observation
            joint = np.stack([teammate_observations(sub[:, i], lay, i, M) for i in range(M)], 1)
            joint = joint.reshape(-1, M, joint.shape[-1])
            # the target estimate is shared knowledge: every teammate's equals the viewer's
            joint_est = np.repeat(sub_est[:, :, None], M, 2).reshape(-1, M, 3)
            tnow = tnow.repeat_interleave(M)
        else:
            joint, joint_est = sub, sub_est
        rows = np.repeat(run, M) if self.decentralised else run
        state = torch.as_tensor(plan_state(joint, lay, arena))
        origin = plan_origin(state)
        first = self.plan_norm(to_plan_frame(state, origin, self.frame))
        noise = self.temperature * torch.randn((len(rows), M, self.net.horizon, first.shape[-1]),
                                               generator=self.generator)
        self.age[which] = 0
        if not run.any():
            return
        keep = torch.as_tensor(rows)
        joint, joint_est, tnow, origin, first, noise = (joint[rows], joint_est[rows], tnow[keep], origin[keep],
                                                         first[keep], noise[keep])
        ego = self.norm(torch.as_tensor(self.encoder(joint, joint_est)))
        cond = self.target.expand(first.shape[0], -1)
        guide = None
        if self.covert_guidance > 0:
            guide = CovertGuidance(self.cfg, self.covert_guidance, self.plan_norm, origin, self.frame,
                                   radius=self.covert_guidance_radius)
        plans = sample_plans(self.net, self.scheduler, first, cond, tnow, self.steps, self.guidance,
                             self.temperature, self.generator, state=ego, guide=guide, noise=noise).numpy()
        origin = origin.numpy()
        self.network_calls += self.steps
        if self.decentralised:  # keep hunter i's slice of the plan it made from its own view
            diag = (np.arange(M), np.arange(M))
            plans = plans.reshape(int(run.sum()), M, M, *plans.shape[2:])[:, diag[0], diag[1]]
            origin = origin.reshape(int(run.sum()), M, M, 4)[:, diag[0], diag[1]]
        if self.plan is None or self.plan.shape[0] != obs.shape[0]:
            self.plan = np.zeros((obs.shape[0],) + plans.shape[1:], dtype=np.float32)
            self.origin = np.zeros((obs.shape[0], M, 4), dtype=np.float32)
        computed = np.flatnonzero(which)[run]
        self.plan[computed] = plans
        self.origin[computed] = origin

    def act(self, obs):
        obs = np.asarray(obs, dtype=np.float32)
        if self.age is None or len(self.age) != obs.shape[0]:
            self.reset(obs.shape[0])
        est = self.tracker.update(obs)
        due = self.age >= self.replan_every
        if due.any():
            self._replan(obs, est, due)
        H = self.plan.shape[2]
        nxt = self.plan[np.arange(len(obs)), :, np.minimum(self.age + self.lookahead, H - 1)]  # (B, M, F)
        state = torch.as_tensor(plan_state(obs, self.hunter_layout, self.cfg.world.arena_size))
        now = self.plan_norm(to_plan_frame(state, torch.as_tensor(self.origin), self.frame))
        ego = self.norm(torch.as_tensor(self.encoder(obs, est)))
        with torch.no_grad():
            act = self.inv(now, torch.as_tensor(nxt), ego).numpy().astype(np.float64)
        if self.inverse_model == "vehicle":
            rel, _ = planned_relative_positions(torch.as_tensor(nxt)[:, :, None], self.plan_norm,
                                                torch.as_tensor(self.origin), self.frame)
            act = vehicle_inverse_dynamics(self.cfg, self.hunter_layout, obs, rel[:, :, 0].double().numpy(),
                                           est[..., :2], act)
        self.age += 1
        return act


def vehicle_inverse_dynamics(cfg, layout, obs: np.ndarray, planned: np.ndarray, target_velocity: np.ndarray,
                             fallback: np.ndarray, reach: float = 60.0) -> np.ndarray:
    """Actions (B, M, 2) that take each hunter to its planned position relative to the target,
    ``planned`` (B, M, 2) [m], at the end of this decision, from the known vehicle limits.

    The target's position then is predicted from the hunters' velocity estimate
    ``target_velocity`` (B, M, 2) [m/s] (the one the features read); the commanded velocity is the
    displacement over the decision period, capped at V_max, plus the scripted controllers' obstacle
    and wall repulsion (:func:`~covert_hunt.policies.base.avoidance`: a plan does not see rocks
    to the metre). Where the target is unsensed there is nothing to be relative to, and
    ``fallback`` (the learned inverse dynamics' actions) is returned. Why it exists: a plan's next
    state is met to a few metres by f_phi only where it looks like the data; D-guided plans do not
    (docs/amadp.md), and the covert geometry is a matter of metres."""
    w = cfg.world
    view = decode_hunters(obs, layout, w.arena_size, w.hunter_max_speed)
    goal = view.target[:, None] + target_velocity * w.decision_period + planned
    desired = (goal - view.hunters) / w.decision_period
    desired = desired + w.hunter_max_speed * avoidance(view.hunters, view.obstacles, w.arena_size, reach)
    return np.where(view.sensed[:, None, None], velocity_to_action(desired, w.hunter_max_speed), fallback)
