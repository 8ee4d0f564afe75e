"""The MLP learners (BC, MACQL, OMAR): their networks, config base, update plumbing and policy.

* :class:`AgentMLP` holds ``n`` independent MLPs as stacked weights ``(n, in, out)`` and runs
  them in one ``baddbmm`` per layer (the critics: one per hunter), or with ``shared`` one MLP
  for all hunters (the actors by default, ``share_actor``; the agent id tells them apart).
* :class:`ObsNorm` standardises observations with the dataset's per-feature mean and std; it
  lives in the checkpoint, so a loaded policy normalises exactly as in training.
* :class:`MLPHunterPolicy` is a deterministic actor as a :class:`~covert_hunt.policies.base.Policy`.
* :class:`MLPLearner` puts an update rule on the hunt (features, data, policy) for the one
  training loop and loader of :mod:`covert_hunt.learn.loop`.

An *update rule* (``BCLearner``, ``MACQLLearner``, ``OMARLearner``) is any object with
``modules`` (name -> module or optimizer, all checkpointed), ``actor`` and ``norm``, and
``update(batch: Batch, step: int) -> dict`` of logged scalars. It takes plain tensors
(:class:`Batch`), so the same classes train on other offline data
(``studies/sanity_offline_rl.py`` trains them on Pendulum with one agent).
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from typing import NamedTuple

import numpy as np
import torch
from torch import nn

from covert_hunt.config import ConfigError
from covert_hunt.learn.configs import check_choices, check_ranges
from covert_hunt.learn.features import EgoFeatures, TargetTracker, target_estimates
from covert_hunt.policies.base import Policy

# ----------------------------------------------------------------------------- configuration


FEATURE_KINDS = ("egocentric", "covert", "observation")

QUICK = {"train_steps": 200, "batch_size": 256, "eval_every": 100, "eval_episodes": 4, "checkpoint_every": 100}
"""The seconds-long smoke preset every MLP learner shares."""

DEMO = {"eval_every": 1000, "eval_episodes": 4, "checkpoint_every": 500}
"""`make demo`'s preset base: a minute or so per learner (each adds its step count)"""

@dataclass
class BaseConfig:
    """Fields every MLP baseline has (the loop's and the networks')."""

    learning_rate: float = 0.01
    """Adam learning rate of every network (OMAR MPE: 0.01)"""
    hidden_dim: int = 64
    """units per hidden layer (OMAR MPE: 64)"""
    hidden_layers: int = 2
    """hidden layers of actor and critics (OMAR's MLPNetwork: 2)"""
    grad_clip: float = 0.5
    """per-hunter gradient-norm clip of each network (OMAR code: 0.5; 0 disables)"""
    train_steps: int = 2000
    """gradient steps (one batch per step, all hunters updated)"""
    batch_size: int = 1024
    """transitions per batch (OMAR MPE: 1024)"""
    eval_every: int = 500
    """steps between success-rate evaluations (0: never)"""
    eval_episodes: int = 10
    """episodes per periodic evaluation (OMAR: 10)"""
    checkpoint_every: int = 500
    """steps between checkpoints"""
    seed: int = 0
    """seed of initialisation, batch sampling, noise and evaluation"""
    heading_features: bool = True
    """networks see the heading theta = pi a_0 (eq. 15) as (cos, sin), so that a_0 = -1 and +1,
    both due west, are one action: the actor outputs (cos, sin, speed) and the critics read
    (cos pi a_0, sin pi a_0, a_1); for the hunt's 2-d actions only"""
    share_actor: bool = True
    """one actor network for all hunters, told apart by the agent id in its input (parameter
    sharing, as MADiff's networks); False: one actor per hunter (OMAR's code)"""
    features: str = "egocentric"
    """what the networks read: egocentric (learn/features.py: positions relative to the hunter),
    covert (the same and the formation's covert margin and each hunter's slack to the covert
    radius, learn/features.py) or observation (eq. 14 as it is, normalised over the arena; the old
    input, for ablations)"""
    time_feature: bool = True
    """the egocentric features carry the episode's clock t / h (False: always 0; the expert's
    actions do not depend on it, learn/features.py)"""

    def __post_init__(self):
        check_choices(self, {"features": FEATURE_KINDS})
        check_ranges(self, {"learning_rate": (0.0, None), "hidden_dim": (1, None), "hidden_layers": (1, None),
                            "grad_clip": (0.0, None), "train_steps": (1, None), "batch_size": (1, None),
                            "eval_every": (0, None), "eval_episodes": (1, None), "checkpoint_every": (1, None)})


# ----------------------------------------------------------------------------- networks


class AgentMLP(nn.Module):
    """``n`` independent ReLU MLPs ``in -> hidden^layers -> out``, evaluated together.

    Input ``(..., n, in)``, output ``(..., n, out)``; network ``j`` sees only slice ``j``.
    ``shared``: one network for all n slices (parameter sharing; the input must then tell the
    agents apart, as the features' agent id does). Initialised like ``nn.Linear`` (uniform in
    +-1/sqrt(fan_in)); ``final_init`` sets the last layer's weights to uniform in +-final_init
    (OMAR's actor: 3e-3, so tanh starts unsaturated).
    """

    def __init__(self, n: int, inp: int, out: int, hidden: int = 64, layers: int = 2, tanh: bool = False,
                 final_init: float | None = None, shared: bool = False):
        super().__init__()
        dims = [inp] + [hidden] * layers + [out]
        self.shared, self.tanh = shared, tanh
        n = 1 if shared else n
        self.n = n
        self.weights, self.biases = nn.ParameterList(), nn.ParameterList()
        for a, b in zip(dims[:-1], dims[1:], strict=True):
            bound = 1.0 / math.sqrt(a)
            self.weights.append(nn.Parameter(torch.empty(n, a, b).uniform_(-bound, bound)))
            self.biases.append(nn.Parameter(torch.empty(n, 1, b).uniform_(-bound, bound)))
        if final_init is not None:
            with torch.no_grad():
                self.weights[-1].uniform_(-final_init, final_init)

    def forward(self, x: torch.Tensor, nets: slice = slice(None)) -> torch.Tensor:
        """Run the networks ``nets`` (a slice of the n; x's agent axis must match it)."""
        lead, (k, d) = x.shape[:-2], x.shape[-2:]
        h = x.reshape(1, -1, d) if self.shared else x.reshape(-1, k, d).transpose(0, 1)   # (k, N, in)
        nets = slice(None) if self.shared else nets
        last = len(self.weights) - 1
        for i, (w, b) in enumerate(zip(self.weights, self.biases, strict=True)):
            h = torch.baddbmm(b[nets], h, w[nets])
            if i < last:
                h = torch.relu_(h)
        h = h.reshape(*lead, k, -1) if self.shared else h.transpose(0, 1).reshape(*lead, k, -1)
        return torch.tanh(h) if self.tanh else h


def action_features(act: torch.Tensor, heading: bool) -> torch.Tensor:
    """What the networks see of a normalised action (..., 2): itself, or with ``heading`` the
    heading theta = pi a_0 as (cos, sin) and the speed a_1 (..., 3), continuous across +-1."""
    if not heading:
        return act
    theta = math.pi * act[..., :1]
    return torch.cat([torch.cos(theta), torch.sin(theta), act[..., 1:]], -1)


def action_from_features(h: torch.Tensor) -> torch.Tensor:
    """The normalised action (..., 2) of action features (u, v, s) (..., 3), the inverse of
    :func:`action_features` with heading: (atan2(v, u) / pi, s clipped to [-1, 1])."""
    return torch.stack([torch.atan2(h[..., 1], h[..., 0]) / math.pi, h[..., 2].clamp(-1.0, 1.0)], -1)


class HeadingActor(AgentMLP):
    """``n`` actors whose raw output (u, v, s) is the action (atan2(v, u) / pi, tanh(s)): the
    heading lives on the circle, so no bound of a tanh sits at due west."""

    def __init__(self, n: int, inp: int, hidden: int = 64, layers: int = 2, shared: bool = False,
                 linear_speed: bool = False):
        super().__init__(n, inp, 3, hidden, layers, shared=shared)
        self.linear_speed = linear_speed

    def circular(self, x: torch.Tensor, nets: slice = slice(None)) -> torch.Tensor:
        """The raw heading vector (u, v) and the speed s: what behaviour cloning regresses onto
        (cos theta, sin theta, a_1), free to shrink where the data's headings disagree. The
        speed is tanh(s), or with ``linear_speed`` s itself (clipped only when acting), so that
        full speed (a_1 = 1, 37 % of the mixed data's commands) is reached, not approached."""
        h = AgentMLP.forward(self, x, nets)
        return torch.cat([h[..., :2], h[..., 2:] if self.linear_speed else torch.tanh(h[..., 2:])], -1)

    def forward(self, x: torch.Tensor, nets: slice = slice(None)) -> torch.Tensor:
        return action_from_features(self.circular(x, nets))


class TwinCritic(nn.Module):
    """Decentralised twin critics Q1_i(o_i, a_i), Q2_i(o_i, a_i): 2M networks in one AgentMLP
    (0..M-1 are the Q1s, M..2M-1 the Q2s); ``heading``: they read :func:`action_features`."""

    def __init__(self, num_agents: int, obs_dim: int, act_dim: int, hidden: int, layers: int,
                 heading: bool = False):
        super().__init__()
        self.M, self.heading = num_agents, heading
        self.net = AgentMLP(2 * num_agents, obs_dim + act_dim + int(heading), 1, hidden, layers)

    def forward(self, obs: torch.Tensor, act: torch.Tensor) -> tuple[torch.Tensor, torch.Tensor]:
        """(..., M, obs), (..., M, act) -> Q1, Q2 each (..., M)."""
        x = torch.cat([obs, action_features(act, self.heading)], -1)
        q = self.net(torch.cat([x, x], -2))[..., 0]
        return q[..., :self.M], q[..., self.M:]

    def q1(self, obs: torch.Tensor, act: torch.Tensor) -> torch.Tensor:
        return self.q1_of_features(obs, action_features(act, self.heading))

    def q1_of_features(self, obs: torch.Tensor, features: torch.Tensor) -> torch.Tensor:
        """Q1 read at action features as given, e.g. a heading actor's raw (u, v, s) off the unit
        circle (:meth:`HeadingActor.circular`), where :meth:`q1` reads (cos, sin) of its direction."""
        return self.net(torch.cat([obs, features], -1), slice(0, self.M))[..., 0]


class ObsNorm(nn.Module):
    """x -> (x - mean) / std per feature; std floored (near-constant features stay O(1))."""

    def __init__(self, mean, std, floor: float = 1e-2):
        super().__init__()
        self.register_buffer("mean", torch.as_tensor(np.asarray(mean), dtype=torch.float32).clone())
        self.register_buffer("std", torch.as_tensor(np.maximum(np.asarray(std), floor), dtype=torch.float32).clone())

    def forward(self, x: torch.Tensor) -> torch.Tensor:
        return (x - self.mean) / self.std


def observation_stats(ds) -> tuple[np.ndarray, np.ndarray]:
    """Per-feature mean and std of the hunters' observations (over transitions and hunters):
    the dataset's stored normaliser (``collect.fit_normalisers``) when it has one."""
    stats = ds.attrs.get("normalisers", {}).get("observations")
    if stats is not None and "mean" in stats and "std" in stats:
        return np.asarray(stats["mean"], np.float64), np.asarray(stats["std"], np.float64)
    x = ds["observations"].reshape(-1, ds["observations"].shape[-1]).astype(np.float64)
    return x.mean(0), x.std(0)


def make_actor(cfg: BaseConfig, num_agents: int, obs_dim: int, act_dim: int, linear_speed: bool = False) -> AgentMLP:
    """tanh actor pi_i(o_i) in [-1, 1]^act_dim per hunter (OMAR's actor: small last layer), or
    with ``heading_features`` a :class:`HeadingActor`."""
    if cfg.heading_features:
        if act_dim != 2:
            raise ConfigError(f"heading_features needs (heading, speed) actions, got {act_dim}-d actions")
        return HeadingActor(num_agents, obs_dim, cfg.hidden_dim, cfg.hidden_layers, shared=cfg.share_actor,
                            linear_speed=linear_speed)
    return AgentMLP(num_agents, obs_dim, act_dim, cfg.hidden_dim, cfg.hidden_layers, tanh=True, final_init=3e-3,
                    shared=cfg.share_actor)


def per_agent_mean(x: torch.Tensor) -> torch.Tensor:
    """Sum over hunters of each hunter's batch mean, x (..., M): each hunter's networks get the
    gradient of its own mean loss (as if trained alone, which the per-hunter clip relies on)."""
    return x.reshape(-1, x.shape[-1]).mean(0).sum()


def clip_grad_per_agent(module: nn.Module, num_agents: int, max_norm: float) -> None:
    """Clip each hunter's gradient norm (over all its networks in ``module``) to ``max_norm``.

    Every parameter has a leading network axis n = k M; network j belongs to hunter j mod M.
    A shared network (n = 1) serves every hunter: its whole gradient is clipped.
    """
    if max_norm <= 0:
        return
    grads = [p.grad for p in module.parameters() if p.grad is not None]
    if not grads:
        return
    if grads[0].shape[0] % num_agents:
        torch.nn.utils.clip_grad_norm_([p for p in module.parameters() if p.grad is not None], max_norm)
        return
    sq = sum(g.reshape(g.shape[0], -1).pow(2).sum(1) for g in grads)          # (n,)
    per_agent = sq.reshape(-1, num_agents).sum(0).sqrt()                       # (M,)
    scale = (max_norm / (per_agent + 1e-6)).clamp(max=1.0).repeat(sq.shape[0] // num_agents)
    for g in grads:
        g.mul_(scale.reshape(-1, *([1] * (g.dim() - 1))))


def soft_update(target: nn.Module, source: nn.Module, tau: float) -> None:
    with torch.no_grad():
        for t, s in zip(target.parameters(), source.parameters(), strict=True):
            t.lerp_(s, tau)


def optimise(opt: torch.optim.Optimizer, loss: torch.Tensor, module: nn.Module, num_agents: int,
             clip: float) -> None:
    opt.zero_grad(set_to_none=True)
    loss.backward()
    clip_grad_per_agent(module, num_agents, clip)
    opt.step()


# ----------------------------------------------------------------------------- data


class Batch(NamedTuple):
    """Plain tensors of one batch: obs (B, M, d), act (B, M, a), rew (B, M), next_obs, done (B,)
    (1 where the episode terminated; a truncation bootstraps)."""

    obs: torch.Tensor
    act: torch.Tensor
    rew: torch.Tensor
    next_obs: torch.Tensor
    done: torch.Tensor


def batch_from_sample(s: dict) -> Batch:
    """A :class:`~covert_hunt.data.samplers.Transitions` sample as tensors."""
    return Batch(*(torch.as_tensor(np.asarray(s[k], np.float32)) for k in
                   ("observations", "actions", "rewards", "next_observations", "dones")))


# ----------------------------------------------------------------------------- policy


def feature_encoder(cfg, env_cfg) -> EgoFeatures | None:
    """The encoder of a learner's ``features`` and ``time_feature`` options (None: the
    observation as it is)."""
    if cfg.features == "observation":
        return None
    return EgoFeatures(env_cfg, covert=cfg.features == "covert", time=cfg.time_feature)


class FeaturePolicy(Policy):
    """Per-hunter decisions on the learner's features: obs (B, M, obs_dim) -> actions (B, M, 2) in
    [-1, 1]. The encoder reads each episode's target-velocity estimate from the tracker;
    :meth:`decide` maps the features (B, M, d) to actions (a subclass: a torch actor, or another
    library's policy)."""

    def __init__(self, cfg, name: str, encoder: EgoFeatures | None = None):
        super().__init__(cfg)
        self.name, self.encoder = name, encoder
        self.tracker = TargetTracker(cfg)

    def reset(self, batch_size, mask=None):
        self.tracker.reset(batch_size, mask)

    def act(self, obs: np.ndarray) -> np.ndarray:
        obs = np.asarray(obs, dtype=np.float32)
        x = obs if self.encoder is None else self.encoder(obs, self.tracker.update(obs))
        return np.clip(self.decide(x), -1.0, 1.0)

    def decide(self, x: np.ndarray) -> np.ndarray:
        raise NotImplementedError


class MLPHunterPolicy(FeaturePolicy):
    """A deterministic per-hunter torch actor on the normalised features."""

    def __init__(self, cfg, actor: AgentMLP, norm: ObsNorm, name: str, encoder: EgoFeatures | None = None):
        super().__init__(cfg, name, encoder)
        self.actor, self.norm = actor.eval(), norm.eval()

    def decide(self, x: np.ndarray) -> np.ndarray:
        with torch.no_grad():
            return self.actor(self.norm(torch.as_tensor(x))).numpy()


# ----------------------------------------------------------------------------- learner


def covert_shares(ds) -> np.ndarray:
    """Each episode's share of covert steps (D <= 2 eps^2, eq. 11) from its first covert step to
    its end; 0 for an episode that is never covert."""
    ok, ep = np.asarray(ds["covert_ok"], bool), ds.episodes
    shares = np.zeros(len(ep["starts"]))
    for i, (s, n) in enumerate(zip(ep["starts"], ep["lengths"], strict=True)):
        steps = ok[s:s + n]
        if steps.any():
            shares[i] = steps[steps.argmax():].mean()
    return shares


def top_episode_rows(ds, fraction: float, min_covert_share: float = 0.0) -> np.ndarray:
    """Transitions of the episodes kept by the two episode filters: first those whose covert share
    (:func:`covert_shares`) is at least ``min_covert_share`` (0: all), then, of these, those whose
    return is in the top ``fraction`` (1: all; ties kept)."""
    ep = ds.episodes
    keep = np.ones(len(ep["starts"]), bool)
    if min_covert_share > 0.0:
        shares = covert_shares(ds)
        keep &= shares >= min_covert_share
        if not keep.any():
            raise ConfigError(f"min_covert_share={min_covert_share} keeps no episode of this dataset (its best "
                              f"covert share is {shares.max():.3f}); lower it")
    if fraction < 1.0:
        keep &= ep["returns"] >= np.quantile(ep["returns"][keep], 1.0 - fraction)
    if keep.all():
        return np.arange(ds.num_transitions)
    return np.concatenate([np.arange(s, s + n) for s, n in zip(ep["starts"][keep], ep["lengths"][keep], strict=True)])


def transition_features(ds, encoder: EgoFeatures | None) -> tuple[np.ndarray, np.ndarray]:
    """What a learner reads of every transition's observation and next observation (N, M, d): the
    encoder's features, with the target-velocity estimate tracked along each episode as the
    policy tracks it when acting, or the observations as they are (encoder None)."""
    obs, nxt = ds["observations"], ds["next_observations"]
    if encoder is None:
        return obs, nxt
    est, est_next = target_estimates(obs, ds.episodes["starts"], ds.episodes["lengths"], ds.config, nxt)
    return encoder(obs, est), encoder(nxt, est_next)


class MLPLearner:
    """An MLP learner's update rule (``core``: BC, MACQL or OMAR) on the hunt: its feature
    encoder, its data as tensors and its policy; the protocol of :mod:`covert_hunt.learn.loop`."""

    def __init__(self, name: str, core_cls, cfg, env_cfg):
        from covert_hunt.world.scenario import hunter_layout

        self.name, self.cfg = name, cfg
        self.encoder = feature_encoder(cfg, env_cfg)
        w = env_cfg.world
        dim = self.encoder.dim if self.encoder is not None else hunter_layout(w.num_hunters, w.num_obstacles).dim
        self.core = core_cls(cfg, w.num_hunters, dim, 2, np.zeros(dim), np.ones(dim))
        self.modules, self.extra = self.core.modules, {}
        self.data = None

    def attach(self, ds) -> None:
        """Features of every transition (with the target-velocity estimate along its episode)
        and their normaliser; the whole dataset as tensors, indexed once per batch."""
        obs, nxt = transition_features(ds, self.encoder)
        if self.encoder is None:
            mean, std = observation_stats(ds)
        else:
            flat = obs.reshape(-1, obs.shape[-1]).astype(np.float64)
            mean, std = flat.mean(0), flat.std(0)
        self.core.norm.load_state_dict(ObsNorm(mean, std).state_dict())
        rows = top_episode_rows(ds, getattr(self.cfg, "top_fraction", 1.0), getattr(self.cfg, "min_covert_share", 0.0))
        as_t = lambda a: torch.as_tensor(np.asarray(a[rows], np.float32))  # noqa: E731
        rewards = ds["rewards"] + getattr(self.cfg, "covert_weight", 0.0) * \
            np.where(ds["covert_ok"], 1.0, -1.0)[:, None]
        self.data = Batch(as_t(obs), as_t(ds["actions"]), as_t(rewards), as_t(nxt), as_t(ds["terminations"]))

    def sample(self, batch_size: int, rng: np.random.Generator) -> Batch:
        i = torch.as_tensor(rng.integers(len(self.data.act), size=batch_size))
        return Batch(*(x[i] for x in self.data))

    def update(self, batch: Batch, step: int) -> dict:
        return self.core.update(batch, step)

    def policy(self, env_cfg, **overrides) -> MLPHunterPolicy:
        if overrides:
            raise ConfigError(f"the {self.name} policy takes no options, got {sorted(overrides)}")
        actor = getattr(self.core, "policy_actor", self.core.actor)  # BC's EMA when it keeps one
        return MLPHunterPolicy(env_cfg, actor, self.core.norm, self.name,
                               feature_encoder(self.cfg, env_cfg))
