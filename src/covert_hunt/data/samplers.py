"""Samplers for learners: joint trajectory windows (diffusion) and transitions (Q-learning).

Both hold the dataset in memory as plain NumPy arrays and sample with one fancy index per
field, so drawing a batch costs microseconds next to a network's update.
"""

from __future__ import annotations

import numpy as np

from covert_hunt.data.schema import Dataset


def returns_to_go(rewards: np.ndarray, starts: np.ndarray, lengths: np.ndarray, gamma: float) -> np.ndarray:
    """Discounted return-to-go R_t = sum_{k >= t} gamma^(k-t) r_k within each episode."""
    out = np.zeros_like(rewards, dtype=np.float64)
    for s, n in zip(starts, lengths, strict=True):
        acc = 0.0
        for k in range(s + n - 1, s - 1, -1):
            acc = rewards[k] + gamma * acc
            out[k] = acc
    return out


class TrajectoryWindows:
    """Joint windows of H decisions over all hunters, for diffusion planners.

    A window starts at any transition t of an episode and covers t .. t+H-1. Where it runs past
    the episode's end it is padded with the episode's final observation (the state the episode
    ended in) and zero actions, and ``mask`` is 0 there; the return condition is the discounted
    return-to-go from t (episode rewards only) divided by ``return_scale`` (Table I: gamma 0.9,
    scale 3000). ``covert_fraction`` is the share of the window's existing steps whose D met the
    bound (Decision Diffuser's constraint condition); ``episode_starts`` the padded index of
    every episode's first transition.
    """

    def __init__(self, ds: Dataset, horizon: int = 40, gamma: float = 0.9, return_scale: float = 3000.0):
        self.horizon, self.gamma, self.return_scale = horizon, gamma, return_scale
        ep = ds.episodes
        obs, acts = ds["observations"], ds["actions"]
        covert = ds.arrays.get("covert_ok", np.zeros(len(acts), bool))  # hand-built datasets may lack it
        pieces_o, pieces_a, pieces_m, pieces_c, offsets = [], [], [], [], []
        pos = 0
        for s, n in zip(ep["starts"], ep["lengths"], strict=True):
            last = ds["next_observations"][s + n - 1]
            pieces_o += [obs[s:s + n], np.repeat(last[None], horizon, 0)]
            pieces_a += [acts[s:s + n], np.zeros((horizon,) + acts.shape[1:], acts.dtype)]
            pieces_m += [np.ones(n, np.float32), np.zeros(horizon, np.float32)]
            pieces_c += [covert[s:s + n].astype(np.float32), np.zeros(horizon, np.float32)]
            offsets.append(pos + np.arange(n))
            pos += n + horizon
        self.obs = np.concatenate(pieces_o)
        self.actions = np.concatenate(pieces_a)
        self.mask = np.concatenate(pieces_m)
        self.window_starts = np.concatenate(offsets)  # padded index of every transition
        self.episode_starts = np.array([o[0] for o in offsets], dtype=np.int64)
        c = np.concatenate([[0.0], np.cumsum(np.concatenate(pieces_c))])
        m = np.concatenate([[0.0], np.cumsum(self.mask)])
        w = self.window_starts
        self.covert_fraction = ((c[w + horizon] - c[w]) / (m[w + horizon] - m[w])).astype(np.float32)
        self.returns = (returns_to_go(ds["rewards"][:, 0], ep["starts"], ep["lengths"], gamma)
                        / return_scale).astype(np.float32)
        self.timesteps = ds["timesteps"]
        self._steps = np.arange(horizon)

    def __len__(self) -> int:
        return len(self.window_starts)

    def sample(self, batch_size: int, rng: np.random.Generator) -> dict:
        i = rng.integers(len(self.window_starts), size=batch_size)
        idx = self.window_starts[i, None] + self._steps
        return {"observations": self.obs[idx], "actions": self.actions[idx], "mask": self.mask[idx],
                "returns": self.returns[i, None], "timesteps": self.timesteps[i]}


class Transitions:
    """(o, a, r, o', done) per hunter for Q-learning; done is termination only (a truncation
    at the horizon bootstraps)."""

    def __init__(self, ds: Dataset):
        self.obs, self.actions = ds["observations"], ds["actions"]
        self.rewards, self.next_obs = ds["rewards"], ds["next_observations"]
        self.dones = ds["terminations"].astype(np.float32)
        self.states, self.next_states = ds["states"], ds["next_states"]

    def __len__(self) -> int:
        return len(self.actions)

    def sample(self, batch_size: int, rng: np.random.Generator) -> dict:
        i = rng.integers(len(self.actions), size=batch_size)
        return {"observations": self.obs[i], "actions": self.actions[i], "rewards": self.rewards[i],
                "next_observations": self.next_obs[i], "dones": self.dones[i], "states": self.states[i],
                "next_states": self.next_states[i]}


class Normaliser:
    """Affine map of features to [-1, 1] from the dataset's min/max (saved with the dataset)."""

    def __init__(self, stats: dict):
        self.low = np.asarray(stats["min"], dtype=np.float32)
        span = np.asarray(stats["max"], dtype=np.float32) - self.low
        self.span = np.where(span > 1e-8, span, 1.0).astype(np.float32)

    def normalise(self, x):
        return 2.0 * (x - self.low) / self.span - 1.0

    def unnormalise(self, y):
        return (y + 1.0) * 0.5 * self.span + self.low
