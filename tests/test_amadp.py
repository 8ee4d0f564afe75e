"""AMADP: network shapes and masking, learning a toy set, guidance, checkpoints and exact resume."""

import numpy as np
import pytest
import torch
from diffusers import DDPMScheduler

from covert_hunt.config import ConfigError, EnvConfig
from covert_hunt.data.collect import collect
from covert_hunt.data.schema import Dataset
from covert_hunt.learn import amadp
from covert_hunt.learn.features import PLAN_FEATURES as FEATURES
from covert_hunt.learn.networks import AgentAttention, InverseDynamics, TemporalUNet
from covert_hunt.learn.planner import sample_plans
from covert_hunt.learn.runs import load_policy
from covert_hunt.policies import make_target_policy
from covert_hunt.world import HuntWorld


@pytest.fixture(scope="module")
def tiny_dataset():
    cfg = EnvConfig().override(["world.max_steps=30"])
    arrays, episodes, attrs = collect(cfg, "mixed", 6, seed=0, target="scripted")
    return Dataset(arrays, episodes, attrs)


@pytest.mark.parametrize("attention,where", [("off", "bottleneck"), ("self", "bottleneck"),
                                             ("adaptive", "bottleneck"), ("self", "bottleneck+skips")])
def test_unet_shapes(attention, where):
    net = TemporalUNet(FEATURES, 3, 16, dim=8, attention=attention, attention_at=where)
    x = torch.randn(4, 3, 16, FEATURES)
    out = net(x, torch.randint(0, 200, (4,)), torch.rand(4, 1), torch.rand(4), torch.ones(4))
    assert out.shape == x.shape
    with pytest.raises(ValueError, match="divisible"):
        TemporalUNet(FEATURES, 3, 12, dim=8)


def test_attention_gate_starts_closed_and_mixes_agents():
    att = AgentAttention(16, 3, "adaptive")
    x = torch.randn(2, 3, 16, 5)
    assert torch.equal(att(x), x)  # gate initialised at zero: identity
    with torch.no_grad():
        att.gate.fill_(1.0)
    y = att(x)
    x2 = x.clone()
    x2[:, 2] += 1.0  # change agent 2 only
    assert not torch.allclose(att(x2)[:, 0], y[:, 0])  # agent 0 reads agent 2


def test_no_attention_keeps_agents_independent():
    net = TemporalUNet(FEATURES, 3, 16, dim=8, attention="off")
    x = torch.randn(1, 3, 16, FEATURES)
    k, r, t = torch.tensor([5]), torch.zeros(1, 1), torch.zeros(1)
    base = net(x, k, r, t)
    x2 = x.clone()
    x2[:, 2] += 1.0
    assert torch.allclose(net(x2, k, r, t)[:, 0], base[:, 0])


def test_condition_mask_drops_return():
    torch.manual_seed(0)
    net = TemporalUNet(FEATURES, 2, 8, dim=8)
    x, k, t = torch.randn(2, 2, 8, FEATURES), torch.tensor([3, 3]), torch.zeros(2)
    dropped_lo = net(x, k, torch.zeros(2, 1), t, torch.zeros(2))
    dropped_hi = net(x, k, torch.ones(2, 1) * 5, t, torch.zeros(2))
    assert torch.allclose(dropped_lo, dropped_hi)  # unconditional: the return is ignored
    assert not torch.allclose(net(x, k, torch.zeros(2, 1), t), net(x, k, torch.ones(2, 1) * 5, t))


def test_loss_ignores_padding(tiny_dataset):
    cfg = amadp.SPEC.make_config("quick", horizon=16, dim=8)
    learner = amadp.SPEC.build(cfg, tiny_dataset.config)
    learner.attach(tiny_dataset)
    net, inv, norm, pn, sched = learner.net, learner.inv, learner.norm, learner.plan_norm, learner.scheduler
    batch = learner.sample(8, np.random.default_rng(0))
    assert (batch["mask"] == 0).any()  # 30-step episodes and H = 16: windows run past the ends
    _, full = amadp.loss_fn(net, inv, norm, pn, sched, batch, cfg)
    assert full["train/diffusion_loss"] > 0 and full["train/inverse_loss"] > 0
    # Only the (inpainted, never predicted) first step valid: nothing is left to learn from.
    batch["mask"][:, 1:] = 0.0
    _, none = amadp.loss_fn(net, inv, norm, pn, sched, batch, cfg)
    assert none["train/diffusion_loss"] == 0.0 and none["train/inverse_loss"] == 0.0


def test_inverse_pairs_is_the_full_inverse_loss_on_a_subset_of_pairs(tiny_dataset):
    """inverse_pairs draws pairs per window: every pair, in order, gives the full loss exactly; a
    random draw changes the inverse-dynamics term only."""
    cfg = amadp.SPEC.make_config("quick", horizon=16, dim=8, inverse_pairs=3)
    learner = amadp.SPEC.build(cfg, tiny_dataset.config)
    learner.attach(tiny_dataset)
    parts = learner.net, learner.inv, learner.norm, learner.plan_norm, learner.scheduler
    batch = learner.sample(8, np.random.default_rng(0))
    assert batch["pairs"].shape == (8, 3) and int(batch["pairs"].max()) < 15
    torch.manual_seed(0)
    _, sub = amadp.loss_fn(*parts, batch, cfg)
    full_batch = {k: v for k, v in batch.items() if k != "pairs"}
    torch.manual_seed(0)
    _, full = amadp.loss_fn(*parts, full_batch, cfg)
    batch["pairs"] = torch.arange(15).repeat(8, 1)
    torch.manual_seed(0)
    _, every = amadp.loss_fn(*parts, batch, cfg)
    assert every["train/inverse_loss"] == pytest.approx(full["train/inverse_loss"], rel=1e-6)
    assert sub["train/diffusion_loss"] == pytest.approx(full["train/diffusion_loss"], rel=1e-6)
    assert sub["train/inverse_loss"] != pytest.approx(full["train/inverse_loss"], rel=1e-6)


def test_tiny_model_overfits_toy_trajectories():
    """Two fixed joint trajectories: the denoiser's loss falls well below its start."""
    torch.manual_seed(0)
    H, M = 8, 2
    t = torch.linspace(-1, 1, H)
    toy = torch.stack([torch.stack([t, -t], 0), torch.stack([-t, t], 0)])[..., None].repeat(1, 1, 1, FEATURES)
    net = TemporalUNet(FEATURES, M, H, dim=8, attention="adaptive")
    sched = DDPMScheduler(num_train_timesteps=50, beta_schedule="squaredcos_cap_v2")
    opt = torch.optim.Adam(net.parameters(), 3e-3)
    losses = []
    for _ in range(300):
        k = torch.randint(0, 50, (16,))
        x0 = toy[torch.randint(0, 2, (16,))]
        noise = torch.randn_like(x0)
        loss = ((net(sched.add_noise(x0, noise, k), k, torch.zeros(16, 1), torch.zeros(16)) - noise) ** 2).mean()
        opt.zero_grad()
        loss.backward()
        opt.step()
        losses.append(loss.item())
    assert np.mean(losses[-30:]) < 0.5 * np.mean(losses[:30])


def test_guidance_changes_samples_and_inpaints_first_step():
    torch.manual_seed(0)
    net = TemporalUNet(FEATURES, 2, 8, dim=8).eval()
    cfg = amadp.SPEC.make_config("quick", horizon=8, dim=8)
    first = torch.rand(3, 2, FEATURES)
    args = dict(returns=torch.ones(3, 1), episode_time=torch.zeros(3), steps=5, temperature=0.5)
    make = amadp.scheduler_config(cfg)
    from covert_hunt.learn.planner import make_scheduler
    a = sample_plans(net, make_scheduler("ddim", make), first, guidance=0.0,
                     generator=torch.Generator().manual_seed(1), **args)
    b = sample_plans(net, make_scheduler("ddim", make), first, guidance=3.0,
                     generator=torch.Generator().manual_seed(1), **args)
    c = sample_plans(net, make_scheduler("ddim", make), first, guidance=3.0,
                     generator=torch.Generator().manual_seed(1), **args)
    assert torch.equal(b, c)                      # seeded: reproducible
    assert not torch.allclose(a, b)               # the guidance weight matters
    assert torch.equal(a[:, :, 0], first)         # the current state is imposed


def test_inverse_dynamics_per_agent():
    inv = InverseDynamics(FEATURES, 3)
    s = torch.randn(5, 3, FEATURES)
    out = inv(s, s)
    assert out.shape == (5, 3, 2) and out.abs().max() <= 1
    with torch.no_grad():
        inv.nets[1][0].weight.zero_()
    assert not torch.allclose(inv(s, s)[:, 0], inv(s, s)[:, 1])


def test_config_errors():
    with pytest.raises(ConfigError, match="unknown preset"):
        amadp.SPEC.make_config("huge")
    with pytest.raises(ConfigError, match="unknown AMADP option"):
        amadp.SPEC.make_config("quick", learning_rat=1.0)
    with pytest.raises(ConfigError, match="divisible by 8"):
        amadp.SPEC.make_config("quick", horizon=12)


@pytest.mark.parametrize("key,value,match", [
    ("attention_at", "bottleneck+skip", "attention_at' must be one of bottleneck, bottleneck"),
    ("sampler", "ddmi", "sampler' must be one of ddpm, ddim"),
    ("attention", "adaptiv", "attention' must be one of off"),
    ("condition_dropout", 1.5, "condition_dropout' must be in"),
    ("guidance", -1.0, "guidance' must be >="),
    ("target_covert", 2.0, "target_covert' must be in"),
    ("sampling_steps", 500, "must not exceed diffusion_steps"),
    ("replan_every", 0, "replan_every' must be >="),
    ("prediction", "eps", "prediction' must be one of epsilon, sample, v_prediction"),
    ("loss_weighting", "inverse", "loss_weighting' must be one of uniform, inverse_variance"),
    ("plan_frame", "relativ", "plan_frame' must be one of target, displacement, relative"),
    ("action_weight", -1.0, "action_weight' must be >="),
    ("features", "covrt", "features' must be one of egocentric, covert"),
])
def test_every_bad_value_is_a_one_line_config_error(key, value, match):
    with pytest.raises(ConfigError, match=match) as err:
        amadp.SPEC.make_config("paper", **{key: value})
    assert "\n" not in str(err.value)


def test_covert_condition_is_a_second_dropped_condition(tiny_dataset):
    cfg = amadp.SPEC.make_config("quick", horizon=16, dim=8)
    data = amadp.WindowBatches(tiny_dataset, cfg)
    frac = data.windows.covert_fraction
    assert data.conditions.shape == (len(data.windows), 2) and 0 <= frac.min() and frac.max() <= 1
    # the first window of every episode: the share of covert steps among its first H steps
    ep = tiny_dataset.episodes
    s, n = ep["starts"][0], ep["lengths"][0]
    want = tiny_dataset["covert_ok"][s:s + min(n, 16)].mean()
    assert frac[0] == pytest.approx(want)
    cfg = amadp.SPEC.make_config("quick", horizon=16, dim=8, covert_condition=False)
    plain = amadp.WindowBatches(tiny_dataset, cfg)
    assert plain.conditions.shape == (len(data.windows), 1)


def test_resume_equals_uninterrupted_and_policy_acts(tiny_dataset, tmp_path):
    cfg = amadp.SPEC.make_config("quick", train_steps=12, horizon=16, dim=8, eval_every=0, checkpoint_every=4)
    amadp.SPEC.train(tiny_dataset, cfg, tmp_path / "a", progress=False)
    amadp.SPEC.train(tiny_dataset, cfg, tmp_path / "b", progress=False, stop_after=6)
    amadp.SPEC.train(tiny_dataset, cfg, tmp_path / "b", progress=False)
    sa = torch.load(tmp_path / "a" / "checkpoint.pt", weights_only=False)
    sb = torch.load(tmp_path / "b" / "checkpoint.pt", weights_only=False)
    assert sa["step"] == sb["step"] == 12
    for name in ("net", "inv", "ema", "norm"):
        for key, value in sa["modules"][name].items():
            assert torch.equal(value, sb["modules"][name][key]), (name, key)
    la = (tmp_path / "a" / "metrics.csv").read_text()
    lb = (tmp_path / "b" / "metrics.csv").read_text()
    assert la == lb

    policy = load_policy(tmp_path / "a", expect="amadp", steps=2, replan_every=3)
    env_cfg = policy.cfg
    world = HuntWorld(env_cfg, 3)
    world.reset(seed=1)
    target = make_target_policy("scripted", env_cfg)
    policy.reset(3)
    target.reset(3)
    for _ in range(4):
        act = policy.act(world.hunter_observations())
        assert act.shape == (3, 3, 2) and np.all(np.abs(act) <= 1)
        world.step(act, target.act(world.target_observation()))
    assert policy.network_calls == 2 * 2  # replanned at steps 0 and 3, one batched call each


def test_covert_features_reach_the_denoiser_and_the_inverse_dynamics(tiny_dataset, tmp_path):
    cfg = amadp.SPEC.make_config("quick", train_steps=2, horizon=16, dim=8, eval_every=0, features="covert")
    plain = amadp.WindowBatches(tiny_dataset, amadp.SPEC.make_config("quick", horizon=16, dim=8))
    data = amadp.WindowBatches(tiny_dataset, cfg)
    assert data.ego.shape[-1] == plain.ego.shape[-1] + 2
    torch.testing.assert_close(data.ego[..., :-2], plain.ego)
    amadp.SPEC.train(tiny_dataset, cfg, tmp_path / "run", progress=False)
    policy = load_policy(tmp_path / "run", expect="amadp", steps=2)
    assert policy.encoder.covert and policy.encoder.dim == data.ego.shape[-1]
    world = HuntWorld(policy.cfg, 2)
    world.reset(seed=1)
    policy.reset(2)
    assert policy.act(world.hunter_observations()).shape == (2, 3, 2)


def test_command_line_options_are_typed_by_the_config():
    cfg = amadp.SPEC.make_config("paper", attention="off", train_steps="5000", learning_rate="1e-4",
                            decentralised="false")
    assert (cfg.attention, cfg.train_steps, cfg.learning_rate, cfg.sampling.decentralised) == ("off", 5000, 1e-4, False)
    with pytest.raises(ConfigError, match="train_steps"):
        amadp.SPEC.make_config("paper", train_steps="many")


def test_loss_weights_favour_the_near_planned_steps(tiny_dataset):
    cfg = amadp.SPEC.make_config("quick", loss_weighting="inverse_variance", action_weight=3.0)
    learner = amadp.SPEC.build(cfg, tiny_dataset.config)
    learner.attach(tiny_dataset)
    w = learner.weights
    assert w.shape == (cfg.horizon, 9) and torch.all(w > 0)
    assert torch.all(w[1, 4:6] >= w[-1, 4:6])             # the next positions weigh most
    batch = learner.sample(4, np.random.default_rng(0))
    assert batch["weights"] is w and np.isfinite(learner.update(batch, 0)["train/loss"])


def test_the_vehicle_inverse_model_takes_hunters_to_their_planned_positions():
    from covert_hunt.learn.planner import vehicle_inverse_dynamics
    from covert_hunt.physics.dynamics import PSI, PSI_REF, U_REF, U, X, Y
    from covert_hunt.policies.base import Policy

    cfg = EnvConfig().override(["world.num_obstacles=0"])
    world = HuntWorld(cfg, batch_size=1)
    world.reset(seed=0)
    world.vehicles[0] = 0.0
    target = np.array([600.0, 600.0])
    world.vehicles[0, 3, X], world.vehicles[0, 3, Y] = target
    start = np.array([[20.0, 0.0], [0.0, 150.0], [-150.0, 0.0]])      # relative to the target [m]
    bearing = np.deg2rad([90.0, 0.0, 200.0])                          # where each is asked to go
    planned = start + 5.0 * np.stack([np.cos(bearing), np.sin(bearing)], -1)
    for i in range(3):  # cruising at 0.25 m/s toward its planned position
        world.vehicles[0, i, X], world.vehicles[0, i, Y] = target + start[i]
        world.vehicles[0, i, PSI] = world.vehicles[0, i, PSI_REF] = bearing[i]
        world.vehicles[0, i, U] = world.vehicles[0, i, U_REF] = 0.25
    obs = world.hunter_observations()
    layout = Policy(cfg).hunter_layout
    fallback = np.full((1, 3, 2), 0.5)
    act = vehicle_inverse_dynamics(cfg, layout, obs, planned[None], np.zeros((1, 3, 2)), fallback)
    world.step(act, np.array([[0.0, -1.0]]))  # the target holds still
    end = world.vehicles[0, :3, :2] - world.vehicles[0, 3, :2]
    assert np.linalg.norm(end - planned, axis=-1).max() < 1.0   # 5 m asked, met to under a metre
    blind = obs.copy()
    blind[..., layout["target"]] = 0.0  # the target unsensed: nothing to be relative to
    np.testing.assert_array_equal(vehicle_inverse_dynamics(cfg, layout, blind, planned[None],
                                                           np.zeros((1, 3, 2)), fallback), fallback)


def test_sampling_options_change_a_trained_planner_and_nothing_else(tiny_dataset, tmp_path):
    cfg = amadp.SPEC.make_config("quick", train_steps=2, horizon=16, dim=8, eval_every=0)
    amadp.SPEC.train(tiny_dataset, cfg, tmp_path / "run", progress=False)
    policy = load_policy(tmp_path / "run", expect="amadp", steps=2,
                               plan_options={"inverse_model": "vehicle", "covert_guidance": "100",
                                             "covert_guidance_radius": "9.6"})
    assert policy.inverse_model == "vehicle" and policy.covert_guidance == 100.0
    assert policy.covert_guidance_radius == 9.6
    world = HuntWorld(policy.cfg, 2)
    world.reset(seed=1)
    policy.reset(2)
    for _ in range(3):
        act = policy.act(world.hunter_observations())
        assert act.shape == (2, 3, 2) and np.all(np.abs(act) <= 1)
        world.step(act, np.zeros((2, 2)))
    with pytest.raises(ConfigError, match="not sampling option.*retrain"):
        load_policy(tmp_path / "run", expect="amadp", plan_options={"horizon": "32"})
    with pytest.raises(ConfigError, match="inverse_model"):
        load_policy(tmp_path / "run", expect="amadp", plan_options={"inverse_model": "model"})


def test_guidance_at_the_guards_worst_case_is_the_shifted_formations_own():
    """``covert_guidance_radius`` r: the penalty and its gradient are those of the formation with the
    jammer r further and each transmitter r nearer (the guard's split worst case), so a formation
    covert at the target itself but not r off it is still pushed: transmitters out, jammer in."""
    from covert_hunt.learn.guidance import CovertGuidance
    from covert_hunt.policies.guard import _divergence_off

    cfg = EnvConfig()
    from types import SimpleNamespace

    args = (cfg, 20.0, SimpleNamespace(std=None), None)  # no plans: the penalty on distances alone
    plain, robust = CovertGuidance(*args), CovertGuidance(*args, radius=9.6)
    radii = np.linspace(60.0, 400.0, 4000)
    d = _divergence_off(np.stack([np.full_like(radii, 20.0), radii, radii], -1), 0.0, cfg)
    r = radii[np.argmin(np.abs(d - 0.3 * 0.5 * 2 * cfg.covert.epsilon ** 2))]  # covert with room at the target
    dist = np.array([[[20.0, r, r]]])
    p0, g0 = plain.penalty_gradient(dist)
    p1, g1 = robust.penalty_gradient(dist)
    shifted = np.array([[[29.6, r - 9.6, r - 9.6]]])
    for got, want in zip((p1, g1), plain.penalty_gradient(shifted), strict=True):
        np.testing.assert_allclose(got, want)
    assert p1[0, 0] > p0[0, 0] and g1[0, 0, 0] > g0[0, 0, 0] > 0 and g1[0, 0, 1] < g0[0, 0, 1] < 0


def test_a_guided_planner_evaluated_inside_the_guard_records_the_radius_it_planned_at(tiny_dataset, tmp_path):
    """``--guard-opt guide_planner=true``: the evaluation's metrics say at which radius the planner's
    D-guided sampling ran (the guard's own worst case) and the guard's worst case itself."""
    from covert_hunt.learn.runs import evaluate_run

    cfg = amadp.SPEC.make_config("quick", train_steps=2, horizon=16, dim=8, eval_every=0)
    amadp.SPEC.train(tiny_dataset, cfg, tmp_path / "run", progress=False)
    metrics, _ = evaluate_run(tmp_path / "run", episodes=2, target="scripted", out=tmp_path / "eval", figures=False,
                              guard="covert", guard_options={"guide_planner": True},
                              env_overrides=["world.max_steps=4", "sensing.target_noise=10"], steps=2)
    assert metrics["covert_guidance"] > 0
    assert metrics["covert_guidance_radius"] == metrics["guard"]["target_uncertainty"] > 6.0
    assert metrics["guard"]["target_sigmas"] == 1.0 and metrics["guard"]["guide_planner"] is True


def test_mish_is_atens_within_rounding():
    """networks.Mish: the same function and gradient as torch's, with and without autograd."""
    import torch.nn.functional as F

    from covert_hunt.learn.networks import Mish

    x = torch.cat([torch.linspace(-60.0, 60.0, 2001), torch.randn(1000) * 4.0])
    ref = F.mish(x)
    with torch.no_grad():
        torch.testing.assert_close(Mish()(x.clone()), ref, rtol=1e-6, atol=1e-6)
    xg = x.clone().requires_grad_()
    Mish()(xg).sum().backward()
    xr = x.clone().requires_grad_()
    F.mish(xr).sum().backward()
    torch.testing.assert_close(xg.grad, xr.grad, rtol=1e-5, atol=1e-5)


def test_a_planner_evaluation_cut_mid_way_resumes_to_the_same_end(tiny_dataset, tmp_path):
    """The rollout snapshot carries the planner's plans and torch generator: a guarded planner's
    evaluation resumed after a cut ends exactly as the uninterrupted one."""
    from covert_hunt.evaluation.rollout import rollout_many
    from covert_hunt.learn.runs import load_policy
    from covert_hunt.policies import make_target_policy
    from covert_hunt.policies.guard import guarded

    cfg = amadp.SPEC.make_config("quick", train_steps=2, horizon=16, dim=8, eval_every=0)
    amadp.SPEC.train(tiny_dataset, cfg, tmp_path / "run", progress=False)

    def play(**kw):
        policy = guarded(load_policy(tmp_path / "run", steps=2), "covert")
        return rollout_many(policy.cfg, [policy], make_target_policy("scripted", policy.cfg), 2, seed=0,
                            split="validation", **kw)[0]

    whole = play()

    def cut(_done, calls=[]):  # noqa: B006 - the counter of this one rollout
        calls.append(1)
        if len(calls) == 7:
            raise KeyboardInterrupt
    path = tmp_path / "rollout.snapshot"
    with pytest.raises(KeyboardInterrupt):
        play(progress=cut, snapshot=path, snapshot_every_s=0)
    resumed = play(snapshot=path, snapshot_every_s=0)
    assert resumed.resumed_at == 6
    for key in ("positions", "kl", "active", "captured", "lengths", "guard_tier"):
        np.testing.assert_array_equal(getattr(resumed, key), getattr(whole, key), err_msg=key)


def test_a_planner_skips_ended_episodes_and_plans_the_rest_as_before(tiny_dataset, tmp_path):
    """An evaluation's batch runs until its longest episode ends; a planner told which episodes are
    over (``Policy.finish``) stops planning for them, and every running episode's actions are
    the ones it would have had (the same noise, drawn for every due plan)."""
    from covert_hunt.learn.runs import load_policy
    from covert_hunt.policies import make_target_policy
    from covert_hunt.policies.guard import guarded

    cfg = amadp.SPEC.make_config("quick", train_steps=2, horizon=16, dim=8, eval_every=0)
    amadp.SPEC.train(tiny_dataset, cfg, tmp_path / "run", progress=False)
    for wrap, decentralised in ((lambda p: p, True), (lambda p: p, False), (lambda p: guarded(p, "covert"), True)):
        options = {"replan_every": 1, "decentralised": decentralised}
        told, untold = (wrap(load_policy(tmp_path / "run", steps=2, plan_options=options)) for _ in range(2))
        planner, rows = getattr(told, "policy", told), []
        forward = planner.net.forward
        planner.net.forward = lambda x, *rest, rows=rows, forward=forward: rows.append(len(x)) or forward(x, *rest)
        world = HuntWorld(told.cfg, batch_size=6)
        world.reset(seed=0, stream="validation")
        target = make_target_policy("scripted", told.cfg)
        for p in (told, untold, target):
            p.reset(6)
        ended = np.zeros(6, bool)
        for t in range(8):
            if t == 3:
                ended[[0, 4]] = True
            told.finish(ended)
            obs = world.hunter_observations()
            a, b = told.act(obs), untold.act(obs)
            np.testing.assert_array_equal(a[~ended], b[~ended], err_msg=f"decision {t}")
            world.step(b, target.act(world.target_observation()))
        views = 2 * (3 if decentralised else 1)  # both guidance passes, each hunter's own view
        assert rows == [6 * views] * 2 * 3 + [4 * views] * 2 * 5  # two denoising steps a decision
    assert told.stats["decisions"] == 3 * 6 + 5 * 4 < untold.stats["decisions"] == 8 * 6
