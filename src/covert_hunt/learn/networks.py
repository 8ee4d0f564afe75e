"""Networks shared by the diffusion planners: the temporal U-Net, agent attention, inverse dynamics.

Tensors of joint trajectories are laid out (B, M, H, F): batch, agents, planning steps,
per-agent plan features. Convolutions run over time with weights shared by all agents; the
only place agents meet is the attention module, and *where* it sits is the one difference
between AMADP (the bottleneck only) and MADiff (the bottleneck and every skip connection).
"""

from __future__ import annotations

import math

import torch
from torch import nn


class _MishFunction(torch.autograd.Function):
    """mish(x) = x tanh(softplus(x)), written as x n / (n + 2) with n = e^x (e^x + 2): ATen's CPU
    mish evaluates tanh and log1p per element and was a third of a planner's decision; this is
    exp and arithmetic, within 4e-7 of it (relative). e^x is taken at min(x, 20), past which
    tanh(softplus(x)) is 1 in float32."""

    @staticmethod
    def forward(ctx, x):
        e = x.clamp(max=20.0).exp()
        n = e * (e + 2.0)
        t = n / (n + 2.0)                              # tanh(softplus(x))
        ctx.save_for_backward(x, e, t)
        return x * t

    @staticmethod
    def backward(ctx, grad):
        x, e, t = ctx.saved_tensors
        return grad * (t + x * (e / (e + 1.0)) * (1.0 - t * t))   # t + x sigmoid(x) (1 - t^2)


class Mish(nn.Module):
    """Mish (Misra 2019), the U-Net's activation as in Diffuser and MADiff (:class:`_MishFunction`);
    without autograd the same in place, in four passes over the tensor."""

    def forward(self, x):
        if torch.is_grad_enabled() and x.requires_grad:
            return _MishFunction.apply(x)
        e = x.clamp(max=20.0).exp_()
        n = (e + 2.0).mul_(e)
        return n.div_(n + 2.0).mul_(x)


def sinusoidal(x: torch.Tensor, dim: int) -> torch.Tensor:
    """Sinusoidal embedding (B,) -> (B, dim) of a scalar (diffusion step or episode time)."""
    half = dim // 2
    freqs = torch.exp(-math.log(10000.0) * torch.arange(half, device=x.device) / max(half - 1, 1))
    arg = x.float()[:, None] * freqs[None]
    return torch.cat([arg.sin(), arg.cos()], dim=-1)


class ResidualTemporalBlock(nn.Module):
    """Two Conv1d(k=5) + GroupNorm + Mish layers with the condition added in between."""

    def __init__(self, c_in: int, c_out: int, cond_dim: int, kernel: int = 5):
        super().__init__()
        groups = 8 if c_out % 8 == 0 else 1
        self.conv1 = nn.Sequential(nn.Conv1d(c_in, c_out, kernel, padding=kernel // 2),
                                   nn.GroupNorm(groups, c_out), Mish())
        self.conv2 = nn.Sequential(nn.Conv1d(c_out, c_out, kernel, padding=kernel // 2),
                                   nn.GroupNorm(groups, c_out), Mish())
        self.cond = nn.Sequential(Mish(), nn.Linear(cond_dim, c_out))
        self.skip = nn.Conv1d(c_in, c_out, 1) if c_in != c_out else nn.Identity()

    def forward(self, x, cond):
        h = self.conv1(x) + self.cond(cond)[..., None]
        return self.conv2(h) + self.skip(x)


class AgentAttention(nn.Module):
    """Attention across agents on features (B, M, C, T), residual with a zero-initialised gate.

    * ``self``: standard self-attention with shared projections; every agent's query attends to
      all agents' keys and values, position by position in time (MADiff's module).
    * ``adaptive`` (AMADP, eq. 21): agent-specific queries Q_i (one projection per agent) attend
      to global keys and values K_t, V_t formed from every agent *and* a pooled formation token
      (the mean over agents), so each hunter weighs the whole formation by its own role;
      att = concat(att_1 .. att_M) along the agent axis.
    """

    def __init__(self, channels: int, num_agents: int, mode: str = "adaptive", heads: int = 4):
        super().__init__()
        if mode not in ("self", "adaptive"):
            raise ValueError(f"attention mode must be 'self' or 'adaptive', got '{mode}'")
        self.mode, self.heads = mode, heads
        self.d_k = max(channels // 4, heads)
        self.d_k -= self.d_k % heads
        n_q = num_agents if mode == "adaptive" else 1
        self.q = nn.ModuleList([nn.Conv1d(channels, self.d_k, 1) for _ in range(n_q)])
        self.k = nn.Conv1d(channels, self.d_k, 1)
        self.v = nn.Conv1d(channels, self.d_k, 1)
        self.out = nn.Conv1d(self.d_k, channels, 1)
        self.gate = nn.Parameter(torch.zeros(1))

    def forward(self, x):
        B, M, C, T = x.shape
        flat = x.reshape(B * M, C, T)
        if self.mode == "adaptive":
            q = torch.stack([self.q[i](x[:, i]) for i in range(M)], 1)               # (B, M, d, T)
            tokens = torch.cat([x, x.mean(1, keepdim=True)], 1)                       # (B, M+1, C, T)
        else:
            q = self.q[0](flat).reshape(B, M, self.d_k, T)
            tokens = x
        n = tokens.shape[1]
        kv = tokens.reshape(B * n, C, T)
        k = self.k(kv).reshape(B, n, self.d_k, T)
        v = self.v(kv).reshape(B, n, self.d_k, T)
        h, dh = self.heads, self.d_k // self.heads
        # (B, T, heads, agents, dh): attention over the agent axis at every time position.
        q = q.reshape(B, M, h, dh, T).permute(0, 4, 2, 1, 3)
        k = k.reshape(B, n, h, dh, T).permute(0, 4, 2, 1, 3)
        v = v.reshape(B, n, h, dh, T).permute(0, 4, 2, 1, 3)
        att = nn.functional.scaled_dot_product_attention(q, k, v)                    # (B,T,h,M,dh)
        att = att.permute(0, 3, 2, 4, 1).reshape(B * M, self.d_k, T)
        return x + self.gate * self.out(att).reshape(B, M, C, T)


class TemporalUNet(nn.Module):
    """eps_theta(tau_k, y, k): three down stages, a bottleneck, three up stages with skips.

    ``attention_at`` chooses where agents exchange information: ``"bottleneck"`` (AMADP: one
    module between the down and the up path) or ``"bottleneck+skips"`` (MADiff: also on each
    encoder feature before it is concatenated in the decoder); ``attention`` is ``off``,
    ``self`` or ``adaptive``. The condition y = (current state, conditions, episode time) is
    embedded and added in every residual block of the down path, the bottleneck and the up
    path; the current state also enters by inpainting the first planned step (see the planner).
    The state condition is each hunter's egocentric features (``state_dim`` wide, the plan's
    ``features`` by default); the conditions are ``conditions`` scalars per plan: the
    return-to-go, and with covert conditioning the fraction of covert steps (Decision
    Diffuser's constraint conditioning), dropped out together for classifier-free guidance.
    """

    def __init__(self, features: int, num_agents: int, horizon: int, dim: int = 32,
                 mults=(1, 2, 4), attention: str = "adaptive", attention_at: str = "bottleneck",
                 state_dim: int | None = None, conditions: int = 1, state_hidden: int = 256,
                 readout: bool = False):
        super().__init__()
        if horizon % (2 ** len(mults)) != 0:
            raise ValueError(f"horizon {horizon} must be divisible by {2 ** len(mults)} "
                             f"({len(mults)} down-sampling stages)")
        self.num_agents, self.dim, self.horizon = num_agents, dim, horizon
        self.attention, self.attention_at = attention, attention_at
        # The state condition carries the whole egocentric picture (target, teammates, obstacles,
        # walls): an MLP as wide as the inverse dynamics', embedded to 4 dim, not squeezed to dim.
        self.state_dim = features if state_dim is None else state_dim
        self.state_mlp = nn.Sequential(nn.Linear(self.state_dim, state_hidden), Mish(),
                                       nn.Linear(state_hidden, state_hidden), Mish(),
                                       nn.Linear(state_hidden, 4 * dim))
        cond_dim = dim * 7  # diffusion step, conditions, episode time (dim each) + the state (4 dim)
        self.step_mlp = nn.Sequential(nn.Linear(dim, dim * 2), Mish(), nn.Linear(dim * 2, dim))
        self.return_mlp = nn.Sequential(nn.Linear(conditions, dim), Mish(), nn.Linear(dim, dim))
        self.time_mlp = nn.Sequential(nn.Linear(dim, dim), Mish(), nn.Linear(dim, dim))
        chans = [features] + [dim * m for m in mults]
        self.down = nn.ModuleList()
        for c_in, c_out in zip(chans[:-1], chans[1:], strict=True):
            self.down.append(nn.ModuleList([ResidualTemporalBlock(c_in, c_out, cond_dim),
                                            nn.Conv1d(c_out, c_out, 3, stride=2, padding=1)]))
        mid = chans[-1]
        self.mid1 = ResidualTemporalBlock(mid, mid, cond_dim)
        self.mid2 = ResidualTemporalBlock(mid, mid, cond_dim)
        self.up = nn.ModuleList()
        for c_skip, c_out in zip(reversed(chans[1:]), reversed(chans[:-1]), strict=True):
            c_out = max(c_out, dim)
            self.up.append(nn.ModuleList([nn.ConvTranspose1d(mid, mid, 4, stride=2, padding=1),
                                          ResidualTemporalBlock(mid + c_skip, c_out, cond_dim)]))
            mid = c_out
        self.final = nn.Conv1d(mid, features, 1)
        # A direct path from the condition (state, diffusion step, returns) to every planned
        # step: the near steps are a regression on the state, which an MLP resolves to a few
        # degrees of heading where the convolutional path alone does not (docs/log/amadp.md).
        self.readout = nn.Sequential(nn.Linear(cond_dim, state_hidden), Mish(),
                                     nn.Linear(state_hidden, horizon * features)) if readout else None
        if readout:
            nn.init.zeros_(self.readout[-1].weight)
            nn.init.zeros_(self.readout[-1].bias)
        make = (lambda c: AgentAttention(c, num_agents, attention)) if attention != "off" else None
        self.mid_attn = make(chans[-1]) if make else None
        self.skip_attn = nn.ModuleList([make(c) for c in chans[1:]]) \
            if make and attention_at == "bottleneck+skips" else None

    def _mix(self, module, h, B):
        if module is None:
            return h
        BM, C, T = h.shape
        return module(h.reshape(B, self.num_agents, C, T)).reshape(BM, C, T)

    def forward(self, x, k, returns, episode_time, cond_mask=None, state=None):
        """x (B, M, H, F), k (B,), returns (B, conditions), episode_time (B,), cond_mask (B,)
        1 = keep the conditions and time; state (B, M, state_dim) the current state (the first
        planned step when None), embedded per hunter and never dropped."""
        B, M, H, F = x.shape
        state = x[:, :, 0] if state is None else state
        y_ret = self.return_mlp(returns)
        y_time = self.time_mlp(sinusoidal(episode_time * 1000.0, self.dim))
        if cond_mask is not None:
            y_ret, y_time = y_ret * cond_mask[:, None], y_time * cond_mask[:, None]
        cond = torch.cat([self.step_mlp(sinusoidal(k, self.dim)), y_ret, y_time], -1)
        cond = torch.cat([cond.repeat_interleave(M, dim=0), self.state_mlp(state.reshape(B * M, -1))], -1)
        h = x.reshape(B * M, H, F).transpose(1, 2)
        skips = []
        for i, (block, down) in enumerate(self.down):
            h = block(h, cond)
            skips.append(self._mix(self.skip_attn[i], h, B) if self.skip_attn is not None else h)
            h = down(h)
        h = self.mid1(h, cond)
        h = self._mix(self.mid_attn, h, B)
        h = self.mid2(h, cond)
        for upsample, block in self.up:
            h = block(torch.cat([upsample(h), skips.pop()], 1), cond)
        out = self.final(h).transpose(1, 2).reshape(B, M, H, F)
        if self.readout is not None:
            out = out + self.readout(cond).reshape(B, M, H, F)
        return out


class InverseDynamics(nn.Module):
    """a_t^i = f_phi^i(s_t^i, s_{t+1}^i) (eq. 23): one MLP per hunter.

    The commanded heading theta = pi a_0 wraps at a_0 = +-1 (due west), so regressing a_0
    directly would average west-bound commands to a_0 ~ 0, due east. The MLP therefore predicts
    (cos theta, sin theta, a_1) (:meth:`circular`) and the action is recovered with atan2.
    With ``context`` > 0 it also reads the hunter's own egocentric features (obstacles, walls,
    teammates: what the plan state leaves out), passed as ``ctx``.
    """

    def __init__(self, features: int, num_agents: int, hidden: int = 128, context: int = 0):
        super().__init__()
        self.context = context
        self.nets = nn.ModuleList([
            nn.Sequential(nn.Linear(2 * features + context, hidden), nn.ReLU(), nn.Linear(hidden, hidden),
                          nn.ReLU(), nn.Linear(hidden, 3))
            for _ in range(num_agents)])

    def circular(self, s, s_next, ctx=None):
        """s, s_next (B, M, F), ctx (B, M, context) -> (cos theta, sin theta, a_1) (B, M, 3)."""
        x = torch.cat([s, s_next] + ([ctx] if self.context else []), -1)
        out = torch.stack([net(x[:, i]) for i, net in enumerate(self.nets)], 1)
        return torch.cat([out[..., :2], torch.tanh(out[..., 2:])], -1)

    @staticmethod
    def circular_target(actions):
        """Normalised actions (..., 2) -> the (cos theta, sin theta, a_1) regression target."""
        theta = torch.pi * actions[..., 0]
        return torch.stack([torch.cos(theta), torch.sin(theta), actions[..., 1]], -1)

    def forward(self, s, s_next, ctx=None):
        """s, s_next (B, M, F) -> normalised actions (B, M, 2) in [-1, 1]."""
        c = self.circular(s, s_next, ctx)
        return torch.stack([torch.atan2(c[..., 1], c[..., 0]) / torch.pi, c[..., 2]], -1)
