"""AMADP: the adaptive multi-agent diffusion policy (section III-D, eq. 20-24, Table I).

Read top to bottom: the config (Table I is the ``paper`` preset), the network (a temporal U-Net
shared by all hunters with adaptive attention at its bottleneck, eq. 21), the loss (eq. 24:
DDPM noise prediction with classifier-free condition dropout, plus per-hunter inverse dynamics),
the training loop (EMA, checkpoints with exact resume, periodic success-rate evaluation) and the
policy (a :class:`~covert_hunt.learn.planner.DiffusionPlanner`).

MADiff differs in one place: ``attention_at="bottleneck+skips"`` with ``attention="self"``.
"""

from __future__ import annotations

from dataclasses import dataclass, field, fields
from typing import ClassVar

import numpy as np
import torch
from diffusers import DDPMScheduler

from covert_hunt.config import ConfigError
from covert_hunt.data.samplers import TrajectoryWindows
from covert_hunt.data.schema import Dataset
from covert_hunt.learn.common import adam
from covert_hunt.learn.configs import check_choices, check_ranges
from covert_hunt.learn.features import (
    _POS,
    PLAN_FEATURES,
    PLAN_FRAMES,
    PLAN_UNIT,
    EgoFeatures,
    hide_teammates,
    plan_origin,
    plan_state,
    target_estimates,
    to_plan_frame,
)
from covert_hunt.learn.mlp import ObsNorm, top_episode_rows
from covert_hunt.learn.networks import InverseDynamics, TemporalUNet
from covert_hunt.learn.planner import DiffusionPlanner, SamplingConfig
from covert_hunt.learn.protocol import LearnerSpec, with_sampling_options


@dataclass
class AMADPConfig:
    """Hyper-parameters; defaults are the paper preset (Table I) where the paper gives them."""

    ADDED_OPTIONS: ClassVar[dict] = {"top_fraction": 1.0, "min_covert_share": 0.0, "features": "egocentric",
                                     "time_feature": True, "inverse_model": "learned", "inverse_pairs": 0,
                                     "covert_guidance": 0.0, "covert_guidance_radius": 0.0}
    """options added after runs were written, with the value those runs were trained with"""

    diffusion_steps: int = 200
    """K, DDPM steps (Table I)"""
    learning_rate: float = 1e-3
    """Adam learning rate (Table I: 1e-4; 1e-3 halves the planned-position error at 3 000 steps
    of this small denoiser, docs/log/amadp.md)"""
    train_steps: int = 10_000
    """gradient steps (Table I: 20 000, at its learning rate of 1e-4; at this preset's 1e-3 three
    seeds of 10 000 steps hunt and stay covert as 20 000 did, in half the time: ≤ 20 min on 2
    cores, docs/log/amadp.md)"""
    batch_size: int = 32
    """windows per batch (Table I)"""
    gamma: float = 0.9
    """discount of the return-to-go condition (Table I)"""
    return_scale: float = 3000.0
    """returns-to-go are divided by this (Table I)"""
    horizon: int = 40
    """H, planning-ahead decisions (Table I); divisible by 8"""
    dim: int = 16
    """U-Net base channels (stages dim x (1, 2, 4)); 16 trains the preset in < 20 min on 2 cores"""
    attention: str = "adaptive"
    """agent attention: off, self or adaptive (eq. 21)"""
    attention_at: str = "bottleneck"
    """where agents meet: bottleneck (AMADP) or bottleneck+skips (MADiff)"""
    prediction: str = "sample"
    """what the denoiser predicts: epsilon (the noise, eq. 24), sample (the clean plan tau_0,
    Diffuser's choice) or v_prediction (sqrt(a) eps - sqrt(1-a) tau_0, Salimans & Ho 2022)"""
    loss_weighting: str = "inverse_variance"
    """weights of the diffusion loss over (planned step, feature): uniform (eq. 24) or
    inverse_variance (each weighted by 1 / the variance of its change since the plan's first step
    in the data, floored at (3 m)^2 for positions, mean 1; WindowBatches.step_weights), so the
    next few steps, a few metres each, weigh as much as the uncertain far ones"""
    action_weight: float = 10.0
    """extra weight of the first planned step's velocity and heading in the diffusion loss: the
    channels the inverse dynamics reads as the action (Diffuser's action_weight, 10 there)"""
    readout: bool = True
    """a direct MLP path from the condition (state, step, returns) to every planned step beside
    the U-Net's convolutions (beyond the paper; docs/log/amadp.md)"""
    condition_dropout: float = 0.25
    """Bernoulli p of dropping y(tau) (eq. 24; Decision Diffuser default)"""
    ema_decay: float = 0.995
    """EMA of the denoiser's weights"""
    target_return_quantile: float = 0.9
    """test-time return condition: this quantile of the dataset's normalised returns-to-go"""
    covert_condition: bool = True
    """condition plans on the fraction of covert steps in the window beside the return
    (Decision Diffuser's constraint conditioning; beyond the paper), sampled with target_covert"""
    top_fraction: float = 0.8
    """train on the windows of the episodes whose return is in this top fraction only (%BC's
    filter, Chen et al. 2021, for the planner; beyond the paper); 1: the whole dataset, as the
    paper (0.8 lifts seed 0 from 74 % to 92 % success, docs/log/amadp.md)"""
    min_covert_share: float = 0.0
    """first keep only the episodes that are covert in at least this share of their steps from
    their first covert step on (a covert filter before top_fraction's; beyond the paper); 0: all"""
    features: str = "egocentric"
    """what the denoiser's state condition and the inverse dynamics read: egocentric
    (learn/features.py) or covert (the same and the formation's covert margin and each hunter's
    slack to the covert radius for the jammer's distance; beyond the paper)"""
    time_feature: bool = True
    """the denoiser's condition and the egocentric features carry the episode's clock t / h
    (False: always 0; learn/features.py)"""
    inverse_hidden: int = 256
    """units per hidden layer of each hunter's inverse dynamics"""
    inverse_pairs: int = 8
    """consecutive-state pairs per window the inverse dynamics trains on at each step, drawn at
    random (the same loss of eq. 24 in expectation; its 256-unit MLP on all H - 1 = 39 pairs of
    every window was a fifth of a training step, docs/log/amadp.md); 0: all of them"""
    plan_frame: str = "relative"
    """positions in the plan: target (relative to the target at each step), displacement (since
    the plan began) or relative (the target-frame position's change since the plan began: a
    planned step is metres, not a 300-m frame); learn/features.py, measured in docs/log/amadp.md"""
    plan_normaliser: bool = False
    """standardise every plan channel by its dataset mean and std (Decision Diffuser's normaliser);
    False: the plan frame's own units"""
    inverse_lookahead: int = 1
    """j: the inverse dynamics maps (s_t, s_{t+j}) to a_t and the planner acts toward the planned
    state j decisions ahead (eq. 23 is j = 1; a larger j asks less precision of the plan)"""
    inverse_noise: float = 0.0
    """std of Gaussian noise (normalised units) on the s_{t+j} the inverse dynamics trains on, so it
    weighs a sampled plan against its own egocentric features"""
    sampling: SamplingConfig = field(default_factory=SamplingConfig)
    """how the trained planner samples and acts (learn/planner.py): options an ``@`` row or
    ``--plan-opt`` change at evaluation without retraining, named flat (``--opt sampling_steps=10``)"""
    eval_every: int = 2500
    """steps between success-rate evaluations (0: never): four points of the convergence curve"""
    eval_episodes: int = 10
    """episodes per periodic evaluation"""
    checkpoint_every: int = 1000
    """steps between checkpoints"""
    seed: int = 0
    """seed of sampling, initialisation and evaluation"""

    def __post_init__(self):
        check_choices(self, {"attention": ("off", "self", "adaptive"), "plan_frame": PLAN_FRAMES,
                             "attention_at": ("bottleneck", "bottleneck+skips"),
                             "prediction": ("epsilon", "sample", "v_prediction"),
                             "loss_weighting": ("uniform", "inverse_variance"),
                             "features": ("egocentric", "covert")})
        check_ranges(self, {"diffusion_steps": (2, None), "learning_rate": (0.0, None), "train_steps": (1, None),
                            "batch_size": (1, None), "gamma": (0.0, 1.0), "return_scale": (1e-9, None),
                            "horizon": (8, None), "dim": (8, None), "condition_dropout": (0.0, 1.0),
                            "ema_decay": (0.0, 1.0), "target_return_quantile": (0.0, 1.0),
                            "top_fraction": (1e-3, 1.0), "min_covert_share": (0.0, 1.0),
                            "action_weight": (0.0, None), "inverse_hidden": (1, None), "inverse_pairs": (0, None),
                            "inverse_lookahead": (1, None), "inverse_noise": (0.0, None),
                            "eval_every": (0, None), "eval_episodes": (1, None),
                            "checkpoint_every": (1, None)})
        if self.horizon % 8:
            raise ConfigError(f"AMADP option 'horizon' must be divisible by 8 (three down-sampling stages), "
                              f"got {self.horizon}")
        if self.sampling.sampler == "ddim" and self.sampling.sampling_steps > self.diffusion_steps:
            raise ConfigError(f"AMADP option 'sampling_steps' ({self.sampling.sampling_steps}) must not exceed "
                              f"diffusion_steps ({self.diffusion_steps})")
        if self.inverse_lookahead >= self.horizon:
            raise ConfigError(f"AMADP option 'inverse_lookahead' ({self.inverse_lookahead}) must be below the "
                              f"horizon ({self.horizon})")
        if self.dim % 8:
            raise ConfigError(f"AMADP option 'dim' must be a multiple of 8 (GroupNorm), got {self.dim}")


PRESETS = {
    "paper": {},
    "quick": {"train_steps": 200, "horizon": 16, "dim": 16, "eval_every": 100, "eval_episodes": 4,
              "checkpoint_every": 100, "sampling_steps": 4, "replan_every": 8},
    # `make demo`: about two minutes per planner on one core, long enough to see a capture; five
    # DDIM steps because the demo's evaluations (periodic, final, guarded) are half a planner's time.
    "demo": {"train_steps": 1000, "horizon": 16, "eval_every": 500, "eval_episodes": 4, "checkpoint_every": 500,
             "sampling_steps": 5, "replan_every": 4},
}


def scheduler_config(cfg: AMADPConfig) -> dict:
    """The recorded arguments of the training scheduler (cosine betas, clipped samples: the
    plan frame's positions span the arena's diagonal, 5.7 PLAN_UNIT)."""
    return dict(DDPMScheduler(num_train_timesteps=cfg.diffusion_steps, beta_schedule="squaredcos_cap_v2",
                              clip_sample=True, clip_sample_range=6.0, prediction_type=cfg.prediction).config)


def conditions(cfg: AMADPConfig) -> int:
    return 2 if cfg.covert_condition else 1


def encoder(cfg: AMADPConfig, env_cfg) -> EgoFeatures:
    """The egocentric features the denoiser's condition and the inverse dynamics read."""
    return EgoFeatures(env_cfg, covert=cfg.features == "covert", time=cfg.time_feature)


def build_networks(cfg: AMADPConfig, env_cfg):
    """The denoiser, the inverse dynamics, the egocentric-feature and the plan normalisers."""
    enc = encoder(cfg, env_cfg)
    M = env_cfg.world.num_hunters
    net = TemporalUNet(PLAN_FEATURES, M, cfg.horizon, dim=cfg.dim, attention=cfg.attention,
                       attention_at=cfg.attention_at, state_dim=enc.dim, conditions=conditions(cfg),
                       readout=cfg.readout)
    inv = InverseDynamics(PLAN_FEATURES, M, hidden=cfg.inverse_hidden, context=enc.dim)
    return (net, inv, ObsNorm(np.zeros(enc.dim), np.ones(enc.dim)),
            ObsNorm(np.zeros(PLAN_FEATURES), np.ones(PLAN_FEATURES)))


class WindowBatches:
    """Joint windows as tensors: plan states (B, M, H, 9) in metres, egocentric features
    (B, M, H, F), actions, masks and the conditions; one index per batch, no NumPy maths."""

    def __init__(self, ds: Dataset, cfg: AMADPConfig):
        env = ds.config
        enc = encoder(cfg, env)
        w = TrajectoryWindows(ds, cfg.horizon, cfg.gamma, cfg.return_scale)
        self.windows, self.horizon, self.max_steps = w, cfg.horizon, env.world.max_steps
        self.plan = torch.as_tensor(plan_state(w.obs, enc.layout, env.world.arena_size))
        lengths = np.diff(np.r_[w.episode_starts, len(w.obs)])  # each episode and its padding
        ego = enc(w.obs, target_estimates(w.obs, w.episode_starts, lengths, env))
        self.ego = torch.as_tensor(ego)
        flat = ego.reshape(-1, ego.shape[-1]).astype(np.float64)
        self.ego_mean, self.ego_std = flat.mean(0), flat.std(0)
        self.actions = torch.as_tensor(w.actions)
        self.mask = torch.as_tensor(w.mask)
        # window k starts at the k-th transition in episode order; %BC's filter keeps the best episodes'
        ep = ds.episodes
        start_row = np.concatenate([np.arange(s, s + n) for s, n in zip(ep["starts"], ep["lengths"], strict=True)])
        self.kept = np.flatnonzero(np.isin(start_row, top_episode_rows(ds, cfg.top_fraction, cfg.min_covert_share)))
        self.starts = torch.as_tensor(w.window_starts)
        cond = [w.returns[:, None]] + ([w.covert_fraction[:, None]] if cfg.covert_condition else [])
        self.conditions = torch.as_tensor(np.concatenate(cond, -1))
        self.time = torch.as_tensor(w.timesteps / self.max_steps * float(cfg.time_feature), dtype=torch.float32)
        self.steps = torch.arange(cfg.horizon)
        self.frame = cfg.plan_frame

    def plan_stats(self, rng: np.random.Generator, windows: int = 8192) -> tuple[np.ndarray, np.ndarray]:
        """Per-channel mean and std of plan-frame states over existing steps of sampled windows
        (Decision Diffuser and MADiff normalise every state dimension the same way)."""
        b = self.sample(windows, rng)
        x = to_plan_frame(b["plan"], plan_origin(b["plan"][:, :, 0]), self.frame)   # (B, M, H, 9)
        x = x.transpose(1, 2)[b["mask"] > 0].reshape(-1, x.shape[-1]).double()
        return x.mean(0).numpy(), x.std(0).numpy()

    def step_weights(self, plan_norm, rng: np.random.Generator, windows: int = 8192,
                     floor_m: float = 3.0, floor_unit: float = 0.02) -> torch.Tensor:
        """(H, 9) weights of the diffusion loss: per planned step and feature, the inverse of the
        variance of its change since the plan's first (inpainted) step, over existing steps of
        sampled windows; floored at ``floor_m`` metres for positions and ``floor_unit`` for the
        other features (normalised units); mean 1 over steps 1..H-1. Step t's heading is what
        the inverse dynamics reads as the action: it weighs by how predictable it is from now."""
        b = self.sample(windows, rng)
        x = plan_norm(to_plan_frame(b["plan"], plan_origin(b["plan"][:, :, 0]), self.frame)).double()
        dx = x - x[:, :, :1]
        m = b["mask"][:, None, :, None].double().expand_as(dx)
        var = (dx ** 2 * m).sum((0, 1)) / m.sum((0, 1)).clamp(min=1)
        floor = torch.full((x.shape[-1],), floor_unit ** 2, dtype=torch.float64)
        floor[_POS] = (floor_m / PLAN_UNIT / plan_norm.std[_POS].double()) ** 2
        w = 1.0 / torch.maximum(var, floor)
        return (w / w[1:].mean()).float()

    def sample(self, batch: int, rng: np.random.Generator) -> dict:
        i = torch.as_tensor(self.kept[rng.integers(len(self.kept), size=batch)])
        idx = self.starts[i, None] + self.steps                                    # (B, H)
        return {"plan": self.plan[idx].transpose(1, 2),                              # (B, M, H, 9)
                "ego": self.ego[idx].transpose(1, 2),                                # (B, M, H, F)
                "actions": self.actions[idx].transpose(1, 2),                        # (B, M, H, 2)
                "mask": self.mask[idx],                                              # (B, H)
                "conditions": self.conditions[i], "time": self.time[i],
                "viewer": torch.as_tensor(rng.integers(self.plan.shape[1], size=batch))}


def loss_fn(net, inv, norm, plan_norm, scheduler, batch: dict, cfg: AMADPConfig):
    """Eq. 24: ||eps - eps_theta(tau_k, (1-beta) y + beta 0, k)||^2 + sum_i ||a^i - f_phi^i||^2."""
    plan, mask, viewer = batch["plan"], batch["mask"], batch["viewer"]
    B, M = plan.shape[:2]
    raw = to_plan_frame(plan, plan_origin(plan[:, :, 0]), cfg.plan_frame)
    x0 = plan_norm(raw)
    ego = norm(batch["ego"])
    first = plan_norm(hide_teammates(raw[:, :, 0], viewer))      # what the viewer knows now
    state = norm(hide_teammates(batch["ego"][:, :, 0], viewer))  # hidden before normalising, as executed
    k, keep = batch["k"], batch["keep"]
    noise = torch.randn_like(x0)
    xk = scheduler.add_noise(x0, noise, k)
    xk[:, :, 0] = first
    out = net(xk, k, batch["conditions"], batch["time"], keep, state)
    goal = {"epsilon": noise, "sample": x0}.get(cfg.prediction)
    if goal is None:
        goal = scheduler.get_velocity(x0, noise, k)
    w = mask[:, None, 1:, None]                                    # planned steps that exist
    err = (out[:, :, 1:] - goal[:, :, 1:]) ** 2
    if "weights" in batch:
        err = err * batch["weights"][1:]
    diffusion = (err * w).sum() / (w.sum() * M * x0.shape[-1]).clamp(min=1)
    j = cfg.inverse_lookahead                                      # a_t from (s_t, s_{t+j})
    pair = (mask[:, :-j] * mask[:, j:])[:, :, None, None]          # (B, H-j, 1, 1)
    s, s1 = x0[:, :, :-j].transpose(1, 2), x0[:, :, j:].transpose(1, 2)   # (B, H-j, M, F)
    if cfg.inverse_noise > 0:  # the planned s_{t+j} is a sample, not the truth: do not trust it blindly
        s1 = s1 + cfg.inverse_noise * batch["inverse_noise"][:, :s1.shape[1]]
    parts = s, s1, ego[:, :, :-j].transpose(1, 2), batch["actions"][:, :, :-j].transpose(1, 2), pair
    if "pairs" in batch:  # inverse_pairs: a random subset of each window's pairs, the same loss in expectation
        t = batch["pairs"]
        parts = [x.gather(1, t.view(*t.shape, *[1] * (x.dim() - 2)).expand(-1, -1, *x.shape[2:])) for x in parts]
    inverse = inverse_loss(inv, *parts)
    return diffusion + inverse, {"train/diffusion_loss": diffusion.item(), "train/inverse_loss": inverse.item()}


def inverse_loss(inv, s, s1, ctx, actions, pair):
    """Sum_i ||a^i - f_phi^i(s^i, s'^i, ego^i)||^2 on (cos, sin, a_1), over valid pairs (B, H-1, M, .)."""
    B, T, M, F = s.shape
    pred = inv.circular(s.reshape(-1, M, F), s1.reshape(-1, M, F), ctx.reshape(B * T, M, -1)).reshape(B, T, M, 3)
    err = ((pred - inv.circular_target(actions)) ** 2) * pair
    return err.sum() / (pair.sum() * M * 3).clamp(min=1)


#: options that change how a trained planner acts, not what it learned (``covert-hunt evaluate --plan-opt``)
SAMPLING_OPTIONS = tuple(f.name for f in fields(SamplingConfig))


def make_policy(env_cfg, net, inv, norm, plan_norm, cfg: AMADPConfig, target_return: float, name: str = "amadp",
                **overrides) -> DiffusionPlanner:
    """The planner acting through ``net`` and ``inv``; ``overrides`` set sampling options."""
    sc = cfg.sampling
    opts = dict(sampler=sc.sampler, steps=sc.sampling_steps, guidance=sc.guidance,
                replan_every=sc.replan_every, decentralised=sc.decentralised, seed=cfg.seed,
                lookahead=cfg.inverse_lookahead, frame=cfg.plan_frame, covert_guidance=sc.covert_guidance,
                covert_features=cfg.features == "covert", clock=cfg.time_feature,
                inverse_model=sc.inverse_model, covert_guidance_radius=sc.covert_guidance_radius)
    covert = overrides.pop("target_covert", sc.target_covert)
    opts.update(overrides)
    target = [target_return] + ([covert] if cfg.covert_condition else [])
    return DiffusionPlanner(env_cfg, net, inv, norm, plan_norm, scheduler_config(cfg), target, name=name, **opts)


class AMADPLearner:
    """AMADP (or MADiff, by its config) in the protocol of :mod:`covert_hunt.learn.loop`:
    denoiser + EMA, per-hunter inverse dynamics, the egocentric normaliser, one Adam."""

    def __init__(self, cfg: AMADPConfig, env_cfg, name: str = "amadp"):
        self.cfg, self.name = cfg, name
        self.net, self.inv, self.norm, self.plan_norm = build_networks(cfg, env_cfg)
        swa = torch.optim.swa_utils
        self.ema = swa.AveragedModel(self.net, multi_avg_fn=swa.get_ema_multi_avg_fn(cfg.ema_decay))
        self.opt = adam(list(self.net.parameters()) + list(self.inv.parameters()), cfg.learning_rate)
        self.scheduler = DDPMScheduler.from_config(scheduler_config(cfg))
        self.modules = {"net": self.net, "inv": self.inv, "ema": self.ema, "opt": self.opt, "norm": self.norm,
                        "plan_norm": self.plan_norm}
        self.extra = {}
        self.data = None

    def attach(self, ds: Dataset) -> None:
        self.data = WindowBatches(ds, self.cfg)
        self.norm.load_state_dict(ObsNorm(self.data.ego_mean, self.data.ego_std).state_dict())
        if self.cfg.plan_normaliser:  # else plan_norm stays the identity
            mean, std = self.data.plan_stats(np.random.default_rng(self.cfg.seed))
            self.plan_norm.load_state_dict(ObsNorm(mean, std).state_dict())
        self.weights = None
        if self.cfg.loss_weighting == "inverse_variance" or self.cfg.action_weight != 1.0:
            self.weights = torch.ones(self.cfg.horizon, PLAN_FEATURES)
            if self.cfg.loss_weighting == "inverse_variance":
                self.weights = self.data.step_weights(self.plan_norm, np.random.default_rng(self.cfg.seed + 1))
            self.weights[1, :4] *= self.cfg.action_weight  # velocity and heading after the first action
        self.extra["target_return"] = float(np.quantile(self.data.windows.returns, self.cfg.target_return_quantile))

    def sample(self, batch_size: int, rng: np.random.Generator) -> dict:
        batch = self.data.sample(batch_size, rng)
        # the loss's own draws (diffusion step, dropout), made here so the step stays torch-only
        batch["k"] = torch.as_tensor(rng.integers(self.cfg.diffusion_steps, size=batch_size))
        batch["keep"] = torch.as_tensor(rng.random(batch_size) >= self.cfg.condition_dropout, dtype=torch.float32)
        if self.weights is not None:
            batch["weights"] = self.weights
        if self.cfg.inverse_pairs > 0:
            pairs = self.cfg.horizon - self.cfg.inverse_lookahead
            batch["pairs"] = torch.as_tensor(rng.integers(pairs, size=(batch_size, self.cfg.inverse_pairs)))
        if self.cfg.inverse_noise > 0:
            batch["inverse_noise"] = torch.randn(batch["plan"].shape[0], self.cfg.horizon, batch["plan"].shape[1],
                                                 PLAN_FEATURES)
        return batch

    def update(self, batch: dict, step: int) -> dict:
        loss, scalars = loss_fn(self.net, self.inv, self.norm, self.plan_norm, self.scheduler, batch, self.cfg)
        self.opt.zero_grad()
        loss.backward()
        self.opt.step()
        self.ema.update_parameters(self.net)
        return {"train/loss": loss.item(), **scalars}

    def policy(self, env_cfg, plan_options: dict | None = None, **overrides) -> DiffusionPlanner:
        """The EMA denoiser's planner; ``plan_options``: config-named sampling options
        (``SAMPLING_OPTIONS``); ``overrides``: the planner's own arguments (steps, guidance, ...)."""
        cfg = with_sampling_options(self.cfg, plan_options, SAMPLING_OPTIONS, self.name.upper())
        return make_policy(env_cfg, self.ema.module, self.inv, self.norm, self.plan_norm, cfg,
                           self.extra["target_return"],
                           name=self.name, **overrides)


SPEC = LearnerSpec("amadp", AMADPConfig, PRESETS, lambda cfg, env_cfg: AMADPLearner(cfg, env_cfg, "amadp"),
                   sampling_options=SAMPLING_OPTIONS)
