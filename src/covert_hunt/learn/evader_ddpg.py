"""Train the target's escape policy with stable-baselines3's DDPG (section III-C).

The target env (``CovertHuntTarget-v0``) draws its hunters from a mix of behaviours at each
reset, so the evader learns against covert-aware, greedy and noisy formations and sees its
eavesdropped knowledge (revealed positions, alert flag) in its observation. Checkpoints (model
and replay buffer) every ``checkpoint_every`` steps make the run resumable: rerunning the same
command continues from the last one.
"""

from __future__ import annotations

import json
import sys
import time
from dataclasses import asdict, dataclass, field
from pathlib import Path

import numpy as np

from covert_hunt.config import ConfigError, EnvConfig


@dataclass
class EvaderTrainConfig:
    """DDPG hyper-parameters (SB3 defaults where not stated)."""

    steps: int = 60_000
    """environment steps (decisions) of training"""
    seed: int = 0
    """seed of the env, the policy and the exploration noise"""
    hunters: list = field(default_factory=lambda: ["covert", "greedy", "noisy-covert", "noisy-greedy"])
    """hunter behaviours drawn at each reset"""
    net_arch: list = field(default_factory=lambda: [64, 64])
    """hidden layers of actor and critic (small: the actor ships inside the package)"""
    learning_rate: float = 1e-3
    """Adam learning rate"""
    gamma: float = 0.98
    """discount factor"""
    batch_size: int = 256
    """minibatch size"""
    buffer_size: int = 200_000
    """replay buffer size"""
    learning_starts: int = 2000
    """random steps before learning"""
    action_noise: float = 0.2
    """std of the Gaussian exploration noise on normalised actions"""
    checkpoint_every: int = 10_000
    """steps between checkpoints"""
    residual: str | None = "scripted"
    """learn a residual on this target policy, one of ``ddpg_evader.RESIDUAL_BASES`` (None: learn
    the action from scratch)"""
    residual_scale: float = 1.0
    """the residual's velocity is up to this fraction of the target's top speed (V_2, or an alert-gated
    target's sprint)"""


def train_evader(cfg: EnvConfig, tcfg: EvaderTrainConfig, out: str | Path, progress: bool = True) -> Path:
    """Train (or resume) a DDPG evader in ``out``; export its actor to ``out/ddpg_evader.npz``."""
    import torch
    from stable_baselines3 import DDPG
    from stable_baselines3.common.callbacks import BaseCallback
    from stable_baselines3.common.monitor import Monitor
    from stable_baselines3.common.noise import NormalActionNoise

    from covert_hunt.env.target_env import CovertHuntTargetEnv
    from covert_hunt.policies.ddpg_evader import RESIDUAL_BASES, export_actor
    from covert_hunt.provenance import provenance

    if tcfg.residual is not None and tcfg.residual not in RESIDUAL_BASES:
        raise ConfigError(f"unknown residual base '{tcfg.residual}'; choose from {', '.join(RESIDUAL_BASES)} or none")
    if not 0 < tcfg.residual_scale <= 1:
        raise ConfigError(f"residual_scale must be in (0, 1], got {tcfg.residual_scale}")
    torch.set_num_threads(1)
    out = Path(out)
    check_resumable(out, cfg, tcfg)
    ckpt_dir = out / "checkpoints"
    ckpt_dir.mkdir(parents=True, exist_ok=True)
    (out / "train_config.json").write_text(json.dumps(asdict(tcfg), indent=2))
    (out / "env_config.json").write_text(cfg.to_json())
    env = Monitor(CovertHuntTargetEnv(cfg, hunter_policies=tuple(tcfg.hunters), base_policy=tcfg.residual,
                                      residual_scale=tcfg.residual_scale), str(out / "monitor"))
    env.reset(seed=tcfg.seed)
    noise = NormalActionNoise(np.zeros(2), tcfg.action_noise * np.ones(2))
    last = _latest_checkpoint(ckpt_dir)
    if last is not None:
        model = DDPG.load(last, env=env, action_noise=noise)
        buffer = last.with_name(last.stem + "_buffer.pkl")
        if buffer.exists():
            model.load_replay_buffer(buffer)
    else:
        model = DDPG("MlpPolicy", env, learning_rate=tcfg.learning_rate, gamma=tcfg.gamma,
                     batch_size=tcfg.batch_size, buffer_size=tcfg.buffer_size,
                     learning_starts=tcfg.learning_starts, action_noise=noise, seed=tcfg.seed,
                     policy_kwargs={"net_arch": tcfg.net_arch}, verbose=0, device="cpu")

    def save(model) -> None:
        path = ckpt_dir / f"step_{model.num_timesteps:09d}"
        model.save(path)
        model.save_replay_buffer(path.with_name(path.name + "_buffer.pkl"))
        for old in sorted(ckpt_dir.glob("step_*.zip"))[:-1]:
            old.unlink()
            old.with_name(old.stem + "_buffer.pkl").unlink(missing_ok=True)

    # a progress bar on a terminal; a line every 5 % of the steps when the output is a log file
    bar = progress and sys.stdout.isatty()
    every = max(1, tcfg.steps // 20) if progress and not bar else 0

    class Checkpoint(BaseCallback):
        def _on_step(self) -> bool:
            if self.num_timesteps % tcfg.checkpoint_every == 0:
                save(self.model)
            if every and self.num_timesteps % every == 0:
                print(f"train-evader: {self.num_timesteps}/{tcfg.steps} steps", flush=True)
            return True

    resumed_from = int(model.num_timesteps)
    remaining = tcfg.steps - model.num_timesteps
    start = time.perf_counter()
    if remaining > 0:
        model.learn(remaining, callback=Checkpoint(), progress_bar=bar, reset_num_timesteps=False)
        if model.num_timesteps % tcfg.checkpoint_every:  # the end, so a longer rerun goes on from here
            save(model)
    meta = {"train_config": asdict(tcfg), "env_config": json.loads(cfg.to_json()),
            "timesteps": int(model.num_timesteps), "resumed_from": resumed_from, "residual": tcfg.residual,
            "residual_scale": tcfg.residual_scale, "wall_time_s": time.perf_counter() - start,
            "provenance": provenance()}
    return export_actor(model.actor.mu, out / "ddpg_evader.npz", meta)


def check_resumable(out: Path, cfg: EnvConfig, tcfg: EvaderTrainConfig) -> None:
    """Refuse, in one line, to continue a run in ``out`` trained with another environment or other
    settings (anything but the number of steps): its checkpoints would be silently mixed in."""
    if not _latest_checkpoint(out / "checkpoints"):
        return
    try:
        before = json.loads((out / "train_config.json").read_text())
        env_before = json.loads((out / "env_config.json").read_text())
    except (OSError, ValueError):
        raise ConfigError(f"'{out}' holds checkpoints without a readable train_config.json/env_config.json; "
                          "pass another --out") from None
    now = asdict(tcfg)
    differ = sorted(k for k in now if k != "steps" and before.get(k) != now[k])
    what = [f"other {', '.join(differ)}"] if differ else []
    if env_before != json.loads(cfg.to_json()):
        what.append("another environment config")
    if what:
        raise ConfigError(f"'{out}' holds an evader trained with {' and '.join(what)}; pass another --out "
                          "to train this one, or the same settings to continue that one")


def _latest_checkpoint(folder: Path) -> Path | None:
    found = sorted(folder.glob("step_*.zip"))
    return found[-1] if found else None
