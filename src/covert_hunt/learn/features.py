"""What the diffusion planners plan: per-hunter features taken from the observation (eq. 22).

Each hunter's plan state s_t^i is [velocity (2), heading cos/sin (2), position (2), target x, y,
sensed (3)] from its own observation: the parts of eq. 14 that change along a trajectory.
Obstacles and the agent id are static within an episode and are left out of the plan.

Decentralised execution (CTDE): hunter i knows its own features fully, but of a teammate only
the position (eq. 14 gives positions of other agents, not their velocities). :func:`joint_view`
builds the joint first step the planner is conditioned on from one hunter's observation, with
teammates' unknown velocity and heading set to zero; training conditions on the same views.
"""

from __future__ import annotations

import numpy as np

from covert_hunt.world.scenario import ObsLayout

FEATURES = 9
_OWN = ("velocity", "heading", "position")


def plan_features(obs: np.ndarray, layout: ObsLayout) -> np.ndarray:
    """(..., M, obs_dim) observations -> (..., M, 9) plan features of every hunter."""
    return np.concatenate([layout.take(obs, k) for k in _OWN] + [layout.take(obs, "target")], -1)


def joint_view(obs_i: np.ndarray, layout: ObsLayout, viewer: int, num_agents: int) -> np.ndarray:
    """The joint first step (..., M, 9) as hunter ``viewer`` sees it from its own observation."""
    lead = obs_i.shape[:-1]
    view = np.zeros(lead + (num_agents, FEATURES), dtype=np.float32)
    own = plan_features(obs_i[..., None, :], layout)[..., 0, :]
    others = layout.take(obs_i, "others").reshape(lead + (num_agents - 1, 2))
    target = layout.take(obs_i, "target")
    mates = [j for j in range(num_agents) if j != viewer]
    view[..., viewer, :] = own
    view[..., mates, 4:6] = others
    view[..., :, 6:9] = target[..., None, :]
    return view


#: Positions in a plan are displacements from the planning hunter's own position when the plan
#: starts, scaled so that 40 decisions at full speed (240 m) span about +-1: the denoiser learns
#: motion, not where in the arena it happens (the absolute state is its condition).
REL_SCALE = 2.5
_POS, _TGT, _SENSED = slice(4, 6), slice(6, 8), 8


def to_plan_frame(x, origin):
    """Features (..., M, [H,] F) in the absolute frame -> the plan frame around ``origin``.

    ``origin`` (..., M, 2): each hunter's own normalised position at the plan's start; a plan of
    shape (..., M, H, F) takes it broadcast over H. The target's entry stays zero when unsensed.
    """
    out = np.array(x, dtype=np.float32, copy=True)
    o = origin if out.ndim == np.ndim(origin) else np.expand_dims(origin, -2)
    out[..., _POS] = (out[..., _POS] - o) * REL_SCALE
    sensed = out[..., _SENSED:_SENSED + 1] > 0.5
    out[..., _TGT] = np.where(sensed, (out[..., _TGT] - o) * REL_SCALE, 0.0)
    return out


def mask_to_view(first: np.ndarray, viewer: np.ndarray) -> np.ndarray:
    """Zero teammates' velocity and heading in true joint first steps (B, M, 9), per viewer (B,)."""
    out = first.copy()
    hide = np.ones(first.shape[:2], dtype=bool)
    hide[np.arange(len(viewer)), viewer] = False
    out[..., :4][hide] = 0.0
    return out
