"""D-guided sampling (beyond the paper): push planned formations toward the covert bound.

At every denoising step the sampler's plans are moved down the gradient of a smooth penalty on
the analytic per-step D (eq. 10-11) of the planned joint positions,

    P(tau) = sum_h softplus(k (ln D_h - ln(margin * 2 eps^2))) / k,

D_h the step's divergence (:func:`~covert_hunt.world.scenario.step_divergence`, the one physics
implementation) of the hunters' planned distances to the planned target at plan step h, where
the target is sensed. P is ~0 for covert steps and ~ln(D / budget) beyond, so its gradient is
scale-free: ∂P/∂d_i ≈ ∂ln D/∂d_i, about -3/d for a transmitter and +3/d for the jammer (D ~ beta^2,
beta ~ (d_j / d_s)^1.5). The gradient with respect to the distances is taken by central
differences of that function (no second, differentiable copy of the channel), and by the chain
rule d = |p_i - p_T| on to the hunters' planned positions; only the hunters' own position
channels move (the target is not theirs to plan).

``weight`` is a step in metres^2 per unit of ln D: each denoising step moves a hunter's planned
position by ``-weight * ∂P/∂p`` metres (weight 20 moves a transmitter 100 m out by ~0.6 m).

``radius`` > 0 plans for the covert guard's worst case rather than the planned target itself:
D is taken with the jammer ``radius`` metres further and every transmitter
that much nearer (:func:`~covert_hunt.world.scenario.offset_distances`, the guard's split bound),
so a planner guided with the guard's own radius proposes formations the guard keeps.
"""

from __future__ import annotations

import numpy as np
import torch

from covert_hunt.learn.features import _POS, PLAN_UNIT, planned_relative_positions
from covert_hunt.physics import covert
from covert_hunt.world import scenario


class CovertGuidance:
    """Callable x -> x moved toward covert formations; plans (B, M, H, F) in the normalised plan
    frame of ``origin`` (B, M, 4) [m] (see :func:`~covert_hunt.learn.features.to_plan_frame`)."""

    def __init__(self, env_cfg, weight: float, plan_norm, origin: torch.Tensor, frame: str = "target",
                 margin: float = 0.5, sharpness: float = 4.0, delta_m: float = 0.05, radius: float = 0.0):
        self.cfg, self.weight, self.frame = env_cfg, float(weight), frame
        self.radius = float(radius)
        self.plan_norm, self.std = plan_norm, plan_norm.std
        self.origin = origin
        self.log_budget = float(np.log(margin * covert.covert_bound(env_cfg.covert.epsilon)))
        self.k, self.delta = sharpness, delta_m

    def relative_positions(self, x: torch.Tensor) -> tuple[torch.Tensor, torch.Tensor]:
        """Each hunter's planned position relative to the planned target [m] (B, M, H, 2), and
        whether the target is sensed at that step (B, H)."""
        return planned_relative_positions(x, self.plan_norm, self.origin, self.frame)

    def penalty_gradient(self, dist: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        """P per step (B, H) and ∂P/∂d (B, H, M) for distances (B, H, M) [m] (at the worst case
        ``radius`` off, whose gradient is the shifted distances' own)."""
        dist = scenario.offset_distances(dist, self.radius)
        lnD = np.log(scenario.step_divergence(dist, self.cfg))
        z = self.k * (lnD - self.log_budget)
        penalty = np.logaddexp(0.0, z) / self.k
        slope = 1.0 / (1.0 + np.exp(-z))                               # dP/dlnD
        grad = np.zeros_like(dist)
        for i in range(dist.shape[-1]):
            up, down = dist.copy(), dist.copy()
            up[..., i] += self.delta
            down[..., i] = np.maximum(down[..., i] - self.delta, 1e-3)
            dlnD = (np.log(scenario.step_divergence(up, self.cfg))
                    - np.log(scenario.step_divergence(down, self.cfg))) / (up[..., i] - down[..., i])
            grad[..., i] = slope * dlnD
        return penalty, grad

    def __call__(self, x: torch.Tensor) -> torch.Tensor:
        if self.weight <= 0:
            return x
        rel, sensed = self.relative_positions(x)                        # (B, M, H, 2), (B, H)
        dist = rel.norm(dim=-1).clamp(min=1e-3)                         # (B, M, H)
        _, grad = self.penalty_gradient(dist.permute(0, 2, 1).double().numpy())
        dPdd = torch.as_tensor(grad, dtype=x.dtype).permute(0, 2, 1) * sensed[:, None].to(x.dtype)
        step_m = -self.weight * dPdd[..., None] * rel / dist[..., None]  # metres, (B, M, H, 2)
        out = x.clone()
        out[..., _POS] = x[..., _POS] + step_m / (PLAN_UNIT * self.std[_POS])
        return out
