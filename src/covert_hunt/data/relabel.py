"""A stored dataset under another reward: eq. 16-19 (and the capture reward) recomputed from what
every transition stores, without collecting again.

The world pays the reward from the positions after the step, the hunters' contacts, whether the
step was covert and whether it captured (:func:`covert_hunt.world.scenario.hunter_reward`), and
the dataset stores all four (``next_positions``, ``collisions``, ``covert_ok``, ``captured``), so
any ``reward`` section is a relabelling of the same episodes. Only the reward may differ: another
world (other vehicles, channel or target) would have produced other episodes.
"""

from __future__ import annotations

import dataclasses
import json

import numpy as np

from covert_hunt.config import ConfigError, EnvConfig
from covert_hunt.data.schema import Dataset
from covert_hunt.world.scenario import hunter_reward


def recompute_rewards(ds: Dataset, cfg: EnvConfig) -> np.ndarray:
    """The hunters' rewards (N, M) of every stored transition under ``cfg``'s reward section."""
    after = np.asarray(ds["next_positions"], np.float64)
    m = after.shape[1] - 1
    reward, _ = hunter_reward(after[:, :m], after[:, m], np.asarray(ds["collisions"], bool),
                              np.asarray(ds["covert_ok"], bool), cfg, np.asarray(ds["captured"], bool))
    return np.repeat(reward.astype(np.float32)[:, None], m, axis=1)


def with_reward(ds: Dataset, cfg: EnvConfig) -> Dataset:
    """``ds`` with its rewards and episode returns under ``cfg`` (whose sections other than
    ``reward`` must be the dataset's own); ``ds`` itself where the reward is already its own."""
    own = ds.config
    if cfg.reward == own.reward:
        return ds
    other = [f.name for f in dataclasses.fields(EnvConfig)
             if f.name != "reward" and getattr(cfg, f.name) != getattr(own, f.name)]
    if other:
        raise ConfigError(f"only the reward can change without collecting again, but section(s) {other} differ "
                          "from the dataset's; collect a dataset in that world")
    rewards = recompute_rewards(ds, cfg)
    starts = ds.episodes["starts"]
    # as collection sums them (data/collect.py), so the dataset's own reward gives its own returns
    returns = (np.add.reduceat(rewards[:, 0], starts) if len(starts) else np.zeros(0)).astype(np.float32)
    arrays = {**ds.arrays, "rewards": rewards}
    episodes = {**ds.episodes, "returns": returns}
    attrs = {**ds.attrs, "config": cfg.to_json(),
             "relabelled": json.dumps({"from_checksum": ds.attrs.get("checksum", "in-memory"),
                                       "reward": dataclasses.asdict(cfg.reward)})}
    return Dataset(arrays, episodes, attrs, ds.path)


def relabel(ds: Dataset, overrides) -> Dataset:
    """``ds`` under its own config with the ``reward.KEY=VALUE`` items ``overrides`` applied
    (checked by :func:`reward_overrides`); ``ds`` itself when there are none."""
    items = reward_overrides(overrides)
    return with_reward(ds, ds.config.override(items)) if items else ds


def reward_overrides(items) -> list[str]:
    """``--set`` items for a dataset's reward, checked: only ``reward.*`` keys (anything else
    would describe a world the dataset's episodes were not played in)."""
    items = list(items or [])
    bad = [item for item in items if not item.strip().startswith("reward.")]
    if bad:
        raise ConfigError(f"--set {bad[0]}: training can change only the reward of its dataset (reward.KEY=VALUE, "
                          "e.g. reward.capture=14600); collect a dataset for any other world")
    return items
