"""The pre-trained DDPG escape policy of the target (section III-C), as a NumPy MLP.

The actor trained by ``covert-hunt train-evader`` (stable-baselines3 DDPG) is exported to a
small ``.npz`` of weights; inference here needs neither torch nor stable-baselines3. The
shipped weights live in ``covert_hunt/assets/ddpg_evader.npz`` with ``ddpg_evader.json`` (the
config, seed, steps and measured quality that made them).
"""

from __future__ import annotations

import json
import zipfile
import zlib
from importlib import resources
from pathlib import Path

import numpy as np

from covert_hunt.config import ConfigError
from covert_hunt.files import atomic_path
from covert_hunt.policies.base import Policy, velocity_to_action
from covert_hunt.policies.scripted_evader import GapSeekingEvader, ScriptedEvader, StationaryTarget
from covert_hunt.world.scenario import actions_to_commands

#: The scripted target policies a DDPG evader can be a residual on (its weights' ``residual``).
RESIDUAL_BASES = {"scripted": ScriptedEvader, "gap-seeker": GapSeekingEvader, "stationary": StationaryTarget}

ASSET = "ddpg_evader.npz"


def shipped_weights() -> Path:
    return Path(str(resources.files("covert_hunt") / "assets" / ASSET))


def apply_residual(base_action, residual, scale: float, vmax: float) -> np.ndarray:
    """Bend a base policy's action by a learned residual, in velocity space.

    The base action's velocity v_b (heading, speed) plus ``scale`` * V_max * residual, capped at
    V_max, back to a normalised action. Adding in velocity space avoids the heading wrap at +-1.
    """
    cmd = actions_to_commands(np.asarray(base_action, dtype=float), vmax)
    vel = cmd[..., 1:2] * np.stack([np.cos(cmd[..., 0]), np.sin(cmd[..., 0])], -1)
    vel = vel + scale * vmax * np.clip(residual, -1.0, 1.0)
    return velocity_to_action(vel, vmax)


class DDPGEvader(Policy):
    """tanh(MLP(obs)) with ReLU hidden layers: the deterministic DDPG actor (as a residual on
    one of :data:`RESIDUAL_BASES` when it was trained as one; ``meta['residual']`` says which)."""

    name = "ddpg"

    def __init__(self, cfg, weights: str | Path | None = None):
        super().__init__(cfg)
        path = Path(weights) if weights else shipped_weights()
        if not path.is_file():
            raise ConfigError(f"DDPG evader weights '{path}' not found; train them with "
                              "`covert-hunt train-evader` or use --target scripted")
        try:
            data = np.load(path)
            self.layers = [(data[f"w{i}"], data[f"b{i}"]) for i in range(int(data["num_layers"]))]
            meta = json.loads(str(data["meta"]))
        except (KeyError, ValueError, OSError, EOFError, zipfile.BadZipFile, zlib.error) as exc:
            raise ConfigError(f"DDPG evader weights '{path}' are unreadable ({exc}); retrain them") from None
        if self.layers[0][0].shape[0] != self.target_layout.dim:
            raise ConfigError(f"DDPG evader '{path}' expects {self.layers[0][0].shape[0]} observation "
                              f"features, this world gives {self.target_layout.dim} (M, obstacles "
                              "differ); retrain with `covert-hunt train-evader` for this config")
        self.meta = meta
        base = meta.get("residual")
        self.base = None
        if base:
            if base not in RESIDUAL_BASES:
                raise ConfigError(f"DDPG evader '{path}' is a residual on '{base}', not one of "
                                  f"{', '.join(RESIDUAL_BASES)}; retrain it")
            self.base = RESIDUAL_BASES[base](cfg)
        self.residual_scale = float(meta.get("residual_scale", 1.0))

    def reset(self, batch_size, mask=None):
        if self.base is not None:
            self.base.reset(batch_size, mask)

    def act(self, obs):
        x = np.asarray(obs, dtype=np.float32)[:, None, :]
        for i, (w, b) in enumerate(self.layers):
            # one (1, n) @ (n, m) product per episode: BLAS sums a batch matrix product in another
            # order than a single row's (2e-7 apart in float32), and batches must equal single runs
            x = x @ w + b
            x = np.maximum(x, 0.0) if i < len(self.layers) - 1 else np.tanh(x)
        x = x[:, 0].astype(np.float64)
        if self.base is not None:
            x = apply_residual(self.base.act(obs), x, self.residual_scale, self.cfg.world.target_max_speed)
        return x


def export_actor(mu, path: str | Path, meta: dict) -> Path:
    """Write the Linear layers of an SB3 actor network ``mu`` (torch Sequential) to ``path``."""
    import torch

    linear = [m for m in mu if isinstance(m, torch.nn.Linear)]
    arrays = {}
    for i, layer in enumerate(linear):
        arrays[f"w{i}"] = layer.weight.detach().cpu().numpy().T.astype(np.float32)
        arrays[f"b{i}"] = layer.bias.detach().cpu().numpy().astype(np.float32)
    path = Path(path)
    path.parent.mkdir(parents=True, exist_ok=True)
    with atomic_path(path, suffix=".partial.npz") as tmp:  # a killed export leaves no half file
        np.savez_compressed(tmp, num_layers=len(linear), meta=json.dumps(meta), **arrays)
    return path
