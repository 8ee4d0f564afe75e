"""Decode observation vectors back into metres (the inverse of the scenario's encoders)."""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from covert_hunt.world.scenario import ObsLayout, denormalise_position


@dataclass
class HunterView:
    """The hunters' shared picture, from hunter 0's observation (all hunters share it)."""

    hunters: np.ndarray    # (B, M, 2) positions [m] in hunter index order
    velocity: np.ndarray   # (B, M, 2) ground velocity [m/s]
    target: np.ndarray     # (B, 2) target position [m] (meaningless where not sensed)
    sensed: np.ndarray     # (B,) bool
    obstacles: np.ndarray  # (B, K, 3) [m]
    time: np.ndarray       # (B,) t / h


def decode_hunters(obs: np.ndarray, layout: ObsLayout, arena_size: float, vmax: float) -> HunterView:
    o = np.asarray(obs, dtype=float)
    B, M = o.shape[:2]
    own = denormalise_position(layout.take(o, "position"), arena_size)       # (B, M, 2)
    tgt = layout.take(o[:, 0], "target")
    rocks = layout.take(o[:, 0], "obstacles").reshape(B, -1, 3).copy()
    rocks[..., :2] = denormalise_position(rocks[..., :2], arena_size)
    rocks[..., 2] *= arena_size
    return HunterView(hunters=own, velocity=layout.take(o, "velocity") * vmax,
                      target=denormalise_position(tgt[:, :2], arena_size), sensed=tgt[:, 2] > 0.5,
                      obstacles=rocks, time=layout.take(o[:, 0], "time")[:, 0])


@dataclass
class TargetView:
    position: np.ndarray   # (B, 2) [m]
    heading: np.ndarray    # (B, 2) unit vector
    hunters: np.ndarray    # (B, M, 2) last known positions [m]
    known: np.ndarray      # (B, M) bool
    alert: np.ndarray      # (B,) bool
    obstacles: np.ndarray  # (B, K, 3) [m]


def decode_target(obs: np.ndarray, layout: ObsLayout, arena_size: float) -> TargetView:
    o = np.asarray(obs, dtype=float)
    B = o.shape[0]
    hunters = layout.take(o, "hunters").reshape(B, -1, 3)
    rocks = layout.take(o, "obstacles").reshape(B, -1, 3).copy()
    rocks[..., :2] = denormalise_position(rocks[..., :2], arena_size)
    rocks[..., 2] *= arena_size
    return TargetView(position=denormalise_position(layout.take(o, "position"), arena_size),
                      heading=layout.take(o, "heading"),
                      hunters=denormalise_position(hunters[..., :2], arena_size),
                      known=hunters[..., 2] > 0.5, alert=layout.take(o, "alert")[:, 0] > 0.5,
                      obstacles=rocks)
