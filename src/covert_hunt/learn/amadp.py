"""AMADP: the adaptive multi-agent diffusion policy (section III-D, eq. 20-24, Table I).

Read top to bottom: the config (Table I is the ``paper`` preset), the network (a temporal U-Net
shared by all hunters with adaptive attention at its bottleneck, eq. 21), the loss (eq. 24:
DDPM noise prediction with classifier-free condition dropout, plus per-hunter inverse dynamics),
the training loop (EMA, checkpoints with exact resume, periodic success-rate evaluation) and the
policy (a :class:`~covert_hunt.learn.planner.DiffusionPlanner`).

MADiff differs in one place: ``attention_at="bottleneck+skips"`` with ``attention="self"``.
"""

from __future__ import annotations

import json
import time
from dataclasses import asdict, dataclass, fields
from pathlib import Path

import numpy as np
import torch
from diffusers import DDPMScheduler

from covert_hunt.config import ConfigError
from covert_hunt.data.samplers import TrajectoryWindows
from covert_hunt.data.schema import Dataset
from covert_hunt.learn.common import RunLogger, coerce_option, load_checkpoint, save_checkpoint, write_json
from covert_hunt.learn.features import FEATURES, mask_to_view, plan_features, to_plan_frame
from covert_hunt.learn.networks import InverseDynamics, TemporalUNet
from covert_hunt.learn.planner import DiffusionPlanner
from covert_hunt.world.scenario import hunter_layout


@dataclass
class AMADPConfig:
    """Hyper-parameters; defaults are the paper preset (Table I) where the paper gives them."""

    diffusion_steps: int = 200
    """K, DDPM steps (Table I)"""
    learning_rate: float = 1e-4
    """Adam learning rate (Table I)"""
    train_steps: int = 20_000
    """gradient steps (Table I)"""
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
    condition_dropout: float = 0.25
    """Bernoulli p of dropping y(tau) (eq. 24; Decision Diffuser default)"""
    guidance: float = 1.2
    """classifier-free guidance weight w at sampling (Decision Diffuser default)"""
    ema_decay: float = 0.995
    """EMA of the denoiser's weights"""
    target_return_quantile: float = 0.9
    """test-time return condition: this quantile of the dataset's normalised returns-to-go"""
    sampler: str = "ddim"
    """evaluation sampler: ddpm (all K steps) or ddim"""
    sampling_steps: int = 20
    """DDIM steps at evaluation (10 loses 20-30 points of success against 20; docs/amadp.md)"""
    replan_every: int = 8
    """decisions between replans (8 x 20 s = 160 s of a 800 s plan)"""
    decentralised: bool = True
    """CTDE: each hunter plans from its own observation"""
    eval_every: int = 4000
    """steps between success-rate evaluations (0: never)"""
    eval_episodes: int = 10
    """episodes per periodic evaluation"""
    checkpoint_every: int = 1000
    """steps between checkpoints"""
    seed: int = 0
    """seed of sampling, initialisation and evaluation"""


PRESETS = {
    "paper": {},
    "quick": {"train_steps": 200, "horizon": 16, "dim": 16, "eval_every": 100, "eval_episodes": 4,
              "checkpoint_every": 100, "sampling_steps": 4, "replan_every": 8},
}


def make_config(preset: str = "paper", **overrides) -> AMADPConfig:
    if preset not in PRESETS:
        raise ConfigError(f"unknown preset '{preset}'; choose one of {', '.join(PRESETS)}")
    known = {f.name: f.default for f in fields(AMADPConfig)}
    bad = sorted(set(overrides) - set(known))
    if bad:
        raise ConfigError(f"unknown AMADP option(s) {bad}; allowed: {', '.join(sorted(known))}")
    typed = {k: coerce_option("AMADP", k, v, known[k]) for k, v in overrides.items()}
    cfg = AMADPConfig(**{**PRESETS[preset], **typed})
    if cfg.horizon % 8:
        raise ConfigError(f"horizon {cfg.horizon} must be divisible by 8 (three down-sampling stages)")
    if cfg.attention not in ("off", "self", "adaptive"):
        raise ConfigError(f"attention '{cfg.attention}' must be off, self or adaptive")
    return cfg


def scheduler_config(cfg: AMADPConfig) -> dict:
    """The recorded arguments of the training scheduler (cosine betas, clipped samples)."""
    return dict(DDPMScheduler(num_train_timesteps=cfg.diffusion_steps, beta_schedule="squaredcos_cap_v2",
                              clip_sample=True, clip_sample_range=1.5, prediction_type="epsilon").config)


def build_networks(cfg: AMADPConfig, num_agents: int):
    net = TemporalUNet(FEATURES, num_agents, cfg.horizon, dim=cfg.dim, attention=cfg.attention,
                       attention_at=cfg.attention_at)
    return net, InverseDynamics(FEATURES, num_agents)


class WindowBatches:
    """Joint plan-feature windows (B, M, H, F) with actions, masks and conditions."""

    def __init__(self, ds: Dataset, cfg: AMADPConfig):
        env = ds.config
        self.layout = hunter_layout(env.world.num_hunters, env.world.num_obstacles)
        self.windows = TrajectoryWindows(ds, cfg.horizon, cfg.gamma, cfg.return_scale)
        self.max_steps = env.world.max_steps
        self.feats = plan_features(self.windows.obs, self.layout).astype(np.float32)

    def sample(self, batch: int, rng: np.random.Generator) -> dict:
        w = self.windows
        i = rng.integers(len(w.window_starts), size=batch)
        idx = w.window_starts[i, None] + np.arange(w.horizon)
        return {"x0": torch.as_tensor(self.feats[idx].transpose(0, 2, 1, 3)),      # (B, M, H, F)
                "actions": torch.as_tensor(w.actions[idx].transpose(0, 2, 1, 3)),  # (B, M, H, 2)
                "mask": torch.as_tensor(w.mask[idx]),                               # (B, H)
                "returns": torch.as_tensor(w.returns[i, None]),
                "time": torch.as_tensor(w.timesteps[i] / self.max_steps, dtype=torch.float32)}


def loss_fn(net, inv, scheduler, batch: dict, cfg: AMADPConfig, rng: np.random.Generator):
    """Eq. 24: ||eps - eps_theta(tau_k, (1-beta) y + beta 0, k)||^2 + sum_i ||a^i - f_phi^i||^2."""
    absolute, mask, B = batch["x0"], batch["mask"], batch["x0"].shape[0]
    M = absolute.shape[1]
    origin = absolute[:, :, 0, 4:6].numpy()
    x0 = torch.as_tensor(to_plan_frame(absolute.numpy(), origin))
    viewer = rng.integers(M, size=B)
    state = mask_to_view(absolute[:, :, 0].numpy(), viewer)          # what the viewer knows now
    first = torch.as_tensor(to_plan_frame(state, origin))
    k = torch.as_tensor(rng.integers(cfg.diffusion_steps, size=B))
    noise = torch.randn_like(x0)
    xk = scheduler.add_noise(x0, noise, k)
    xk[:, :, 0] = first
    keep = torch.as_tensor(rng.random(B) >= cfg.condition_dropout, dtype=torch.float32)
    eps = net(xk, k, batch["returns"], batch["time"], keep, torch.as_tensor(state))
    w = mask[:, None, 1:, None]                                    # planned steps that exist
    diffusion = ((eps[:, :, 1:] - noise[:, :, 1:]) ** 2 * w).sum() / (w.sum() * M * x0.shape[-1]).clamp(min=1)
    pair = (mask[:, :-1] * mask[:, 1:])[:, :, None, None]          # (B, H-1, 1, 1)
    s, s1 = x0[:, :, :-1].transpose(1, 2), x0[:, :, 1:].transpose(1, 2)   # (B, H-1, M, F)
    inverse = inverse_loss(inv, s, s1, batch["actions"][:, :, :-1].transpose(1, 2), pair)
    return diffusion + inverse, {"train/diffusion_loss": diffusion.item(), "train/inverse_loss": inverse.item()}


def inverse_loss(inv, s, s1, actions, pair):
    """Sum_i ||a^i - f_phi^i(s^i, s'^i)||^2 on (cos, sin, a_1), over valid pairs (B, H-1, M, .)."""
    B, T, M, F = s.shape
    pred = inv.circular(s.reshape(-1, M, F), s1.reshape(-1, M, F)).reshape(B, T, M, 3)
    err = ((pred - inv.circular_target(actions)) ** 2) * pair
    return err.sum() / (pair.sum() * M * 3).clamp(min=1)


def refit_inverse_dynamics(run: str | Path, ds: Dataset, steps: int = 3000, seed: int = 0) -> None:
    """Train a run's inverse dynamics afresh on its dataset, leaving the denoiser untouched
    (eq. 24's two terms share no parameters); for runs made before the circular heading."""
    run = Path(run)
    state = torch.load(run / "checkpoint.pt", map_location="cpu", weights_only=False)
    cfg = AMADPConfig(**json.loads((run / "config.json").read_text())["amadp"])
    data = WindowBatches(ds, cfg)
    M = ds.config.world.num_hunters
    torch.manual_seed(seed)
    inv = InverseDynamics(FEATURES, M)
    opt = torch.optim.Adam(inv.parameters(), lr=1e-3)
    rng = np.random.default_rng(seed)
    for _ in range(steps):
        b = data.sample(256, rng)
        mask = b["mask"]
        x0 = torch.as_tensor(to_plan_frame(b["x0"].numpy(), b["x0"][:, :, 0, 4:6].numpy()))
        pair = (mask[:, :-1] * mask[:, 1:])[:, :, None, None]
        loss = inverse_loss(inv, x0[:, :, :-1].transpose(1, 2), x0[:, :, 1:].transpose(1, 2),
                            b["actions"][:, :, :-1].transpose(1, 2), pair)
        opt.zero_grad()
        loss.backward()
        opt.step()
    state["modules"]["inv"] = inv.state_dict()
    state["extra"]["inverse_dynamics_refit"] = {"steps": steps, "final_loss": loss.item()}
    torch.save(state, run / "checkpoint.pt")


def make_policy(env_cfg, net, inv, cfg: AMADPConfig, target_return: float, name: str = "amadp",
                **overrides) -> DiffusionPlanner:
    opts = dict(sampler=cfg.sampler, steps=cfg.sampling_steps, guidance=cfg.guidance,
                replan_every=cfg.replan_every, decentralised=cfg.decentralised, seed=cfg.seed)
    opts.update(overrides)
    return DiffusionPlanner(env_cfg, net, inv, scheduler_config(cfg), target_return, name=name, **opts)


def train(ds: Dataset, cfg: AMADPConfig, out: str | Path, target: str = "ddpg", progress: bool = True,
          stop_after: int | None = None, algorithm: str = "amadp") -> Path:
    """Train (or resume) in ``out``; returns the final checkpoint. ``stop_after`` ends early
    at that step, as an interruption would (used to test exact resume). ``algorithm`` names the
    run (``madiff`` trains through here with its own config)."""
    from tqdm import tqdm

    from covert_hunt.evaluation.rollout import rollout, summarise
    from covert_hunt.policies import make_target_policy
    from covert_hunt.provenance import provenance

    out = Path(out)
    out.mkdir(parents=True, exist_ok=True)
    torch.manual_seed(cfg.seed)
    env_cfg = ds.config
    M = env_cfg.world.num_hunters
    net, inv = build_networks(cfg, M)
    swa = torch.optim.swa_utils
    ema = swa.AveragedModel(net, multi_avg_fn=swa.get_ema_multi_avg_fn(cfg.ema_decay))
    opt = torch.optim.Adam(list(net.parameters()) + list(inv.parameters()), lr=cfg.learning_rate)
    scheduler = DDPMScheduler.from_config(scheduler_config(cfg))
    data = WindowBatches(ds, cfg)
    target_return = float(np.quantile(data.windows.returns, cfg.target_return_quantile))
    rng = np.random.default_rng(cfg.seed)
    modules = {"net": net, "inv": inv, "ema": ema, "opt": opt}
    ckpt, step = out / "checkpoint.pt", 0
    logger = RunLogger(out)
    if ckpt.exists():
        step = load_checkpoint(ckpt, modules, rng)["step"]
        logger.truncate_after(step)
    else:
        write_json(out / "config.json", {"algorithm": algorithm, "amadp": asdict(cfg), "env": env_cfg.to_dict(),
                                         "dataset": str(ds.path), "target_return": target_return,
                                         "provenance": provenance()})
    start = time.perf_counter()
    end = cfg.train_steps if stop_after is None else min(stop_after, cfg.train_steps)
    bar = tqdm(total=cfg.train_steps, initial=step, desc=f"train {algorithm}", disable=not progress)
    while step < end:
        loss, scalars = loss_fn(net, inv, scheduler, data.sample(cfg.batch_size, rng), cfg, rng)
        opt.zero_grad()
        loss.backward()
        opt.step()
        ema.update_parameters(net)
        step += 1
        bar.update(1)
        if step % 50 == 0 or step == cfg.train_steps:
            logger.log(step, {"train/loss": loss.item(), **scalars})
        if cfg.eval_every and step % cfg.eval_every == 0:
            policy = make_policy(env_cfg, ema.module, inv, cfg, target_return, name=algorithm)
            m = summarise(rollout(env_cfg, policy, make_target_policy(target, env_cfg), cfg.eval_episodes,
                                  seed=10_000 + step))
            logger.log(step, {"eval/success_rate": m["success_rate"], "eval/violation_rate": m["violation_rate"]})
        if step % cfg.checkpoint_every == 0 or step == end:
            save_checkpoint(ckpt, step, modules, rng, {"target_return": target_return, "amadp": asdict(cfg)})
    bar.close()
    write_json(out / "train_time.json", {"steps": step, "wall_time_s_this_session": time.perf_counter() - start})
    return ckpt


def load_policy(run: str | Path, env_cfg=None, **overrides) -> DiffusionPlanner:
    """The EMA planner of a run folder (or checkpoint file) as a policy."""
    from covert_hunt.config import EnvConfig

    run = Path(run)
    folder = run if run.is_dir() else run.parent
    ckpt = run / "checkpoint.pt" if run.is_dir() else run
    if not ckpt.exists():
        raise ConfigError(f"no checkpoint at '{ckpt}'; train with `covert-hunt train amadp` first")
    meta = json.loads((folder / "config.json").read_text())
    cfg = AMADPConfig(**meta["amadp"])
    env_cfg = env_cfg or EnvConfig.from_dict(meta["env"])
    net, inv = build_networks(cfg, env_cfg.world.num_hunters)
    ema = torch.optim.swa_utils.AveragedModel(net)
    state = torch.load(ckpt, map_location="cpu", weights_only=False)
    ema.load_state_dict(state["modules"]["ema"])
    inv.load_state_dict(state["modules"]["inv"])
    return make_policy(env_cfg, ema.module, inv, cfg, state["extra"]["target_return"],
                       name=meta.get("algorithm", "amadp"), **overrides)
