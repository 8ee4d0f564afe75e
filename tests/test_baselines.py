"""BC, MACQL, OMAR, IQL and TD3+BC: per-hunter networks, learning a fixed batch, checkpoints, exact resume, acting."""

import numpy as np
import pytest
import torch

from covert_hunt.config import ConfigError, EnvConfig
from covert_hunt.data.collect import collect
from covert_hunt.data.samplers import Transitions
from covert_hunt.data.schema import Dataset
from covert_hunt.learn import bc, iql, macql, omar, td3bc
from covert_hunt.learn.features import EgoFeatures
from covert_hunt.learn.mlp import (
    AgentMLP,
    batch_from_sample,
    clip_grad_per_agent,
    observation_stats,
)
from covert_hunt.learn.runs import load_policy
from covert_hunt.policies import make_target_policy
from covert_hunt.world import HuntWorld

ALGOS = [bc, macql, omar, iql, td3bc]
LEARNERS = {bc: bc.BCLearner, macql: macql.MACQLLearner, omar: omar.OMARLearner, iql: iql.IQLLearner,
            td3bc: td3bc.TD3BCLearner}


@pytest.fixture(scope="module")
def tiny_dataset():
    cfg = EnvConfig().override(["world.max_steps=30"])
    arrays, episodes, attrs = collect(cfg, "mixed", 6, seed=0, target="scripted")
    return Dataset(arrays, episodes, attrs)


def test_agent_mlp_keeps_hunters_independent():
    torch.manual_seed(0)
    net = AgentMLP(3, 5, 2, hidden=8)
    x = torch.randn(4, 7, 3, 5)
    y = net(x)
    assert y.shape == (4, 7, 3, 2)
    x2 = x.clone()
    x2[..., 2, :] += 1.0
    y2 = net(x2)
    assert torch.equal(y2[..., :2, :], y[..., :2, :]) and not torch.allclose(y2[..., 2, :], y[..., 2, :])
    # the same as running hunter 1's network alone
    h = x[..., 1, :]
    for i, (w, b) in enumerate(zip(net.weights, net.biases, strict=True)):
        h = h @ w[1] + b[1, 0]
        h = torch.relu(h) if i < len(net.weights) - 1 else h
    torch.testing.assert_close(y[..., 1, :], h)


def test_gradient_clip_is_per_hunter():
    net = AgentMLP(2, 3, 1, hidden=4)
    for p in net.parameters():
        p.grad = torch.ones_like(p)
        p.grad[1] *= 1e-3        # hunter 1's gradient is tiny: left alone
    clip_grad_per_agent(net, 2, 0.5)
    norm = [sum(p.grad[i].pow(2).sum() for p in net.parameters()).sqrt().item() for i in range(2)]
    assert norm[0] == pytest.approx(0.5, rel=1e-4) and norm[1] < 0.05
    assert net.weights[0].grad[1].max().item() == pytest.approx(1e-3)


@pytest.mark.parametrize("algo", ALGOS, ids=lambda m: m.SPEC.name)
def test_updates_reduce_loss_on_a_fixed_batch(algo, tiny_dataset):
    torch.manual_seed(0)
    ds = tiny_dataset
    mean, std = observation_stats(ds)
    cfg = algo.SPEC.make_config("quick")
    learner = LEARNERS[algo](cfg, 3, ds["observations"].shape[-1], 2, mean, std)
    b = batch_from_sample(Transitions(ds).sample(128, np.random.default_rng(0)))

    def loss():
        torch.manual_seed(1)  # the same sampled actions and noise every time
        with torch.no_grad():
            if algo is bc:
                return learner.loss(b).item()
            return learner.critic_loss(learner.norm(b.obs), b.act, b.rew, learner.norm(b.next_obs), b.done)[0].item()

    before = loss()
    for step in range(100):  # MACQL's CQL term follows the moving actor: slower than a fixed target
        scalars = learner.update(b, step)
    assert all(np.isfinite(v) for v in scalars.values())
    assert loss() < 0.6 * before


def test_omar_differs_from_macql_only_in_the_actor_loss(tiny_dataset):
    assert omar.OMARLearner.critic_loss is macql.MACQLLearner.critic_loss
    assert omar.OMARLearner.actor_loss is not macql.MACQLLearner.actor_loss
    torch.manual_seed(0)
    ds = tiny_dataset
    cfg = omar.SPEC.make_config("quick")
    learner = omar.OMARLearner(cfg, 3, ds["observations"].shape[-1], 2, *observation_stats(ds))
    b = batch_from_sample(Transitions(ds).sample(64, np.random.default_rng(0)))
    o = learner.norm(b.obs)
    with torch.no_grad():
        pi = learner.actor(o)
        q_pi = learner.critic.q1(o, pi)
        target, better = learner.rectified_actions(o, pi, q_pi)
        q_star = learner.critic.q1(o, target)
    assert target.shape == pi.shape and target.abs().max() <= 1
    assert torch.all(q_star >= q_pi - 1e-6)                         # a* is never worse than pi(o)
    assert torch.equal(target[~better], pi[~better]) and better.any()


@pytest.mark.parametrize("algo", ALGOS, ids=lambda m: m.SPEC.name)
def test_resume_equals_uninterrupted_and_policy_round_trips(algo, tiny_dataset, tmp_path):
    cfg = algo.SPEC.make_config("quick", train_steps=100, batch_size=64, eval_every=50, eval_episodes=2,
                           checkpoint_every=30)
    run = tmp_path / "a"
    algo.SPEC.train(tiny_dataset, cfg, run, target="scripted", progress=False)
    algo.SPEC.train(tiny_dataset, cfg, tmp_path / "b", target="scripted", progress=False, stop_after=70)
    assert torch.load(tmp_path / "b" / "checkpoint.pt", weights_only=False)["step"] == 70
    algo.SPEC.train(tiny_dataset, cfg, tmp_path / "b", target="scripted", progress=False)
    sa = torch.load(run / "checkpoint.pt", weights_only=False)
    sb = torch.load(tmp_path / "b" / "checkpoint.pt", weights_only=False)
    assert sa["step"] == sb["step"] == 100
    for name, state in sa["modules"].items():
        if "opt" in name:
            continue
        for key, value in state.items():
            assert torch.equal(value, sb["modules"][name][key]), (name, key)
    la = (run / "metrics.csv").read_text()
    assert la == (tmp_path / "b" / "metrics.csv").read_text()
    assert "eval/success_rate" in la and ("train/bc_loss" in la or "train/critic_loss" in la)
    assert (run / "config.json").exists() and (run / "train_time.json").exists()

    # round trip: the loaded policy is the checkpoint's actor
    policy = load_policy(run, expect=algo.SPEC.name)
    assert policy.name == algo.SPEC.name
    obs = tiny_dataset["observations"][:16].reshape(8, 2, 3, -1)
    feats = EgoFeatures(tiny_dataset.config)(obs, np.zeros(obs.shape[:-1] + (3,)))  # a first decision: no estimate
    core = algo.SPEC.build(cfg, tiny_dataset.config).core
    actor, norm = core.actor, core.norm
    actor.load_state_dict(sa["modules"]["actor"])
    norm.load_state_dict(sa["modules"]["norm"])
    with torch.no_grad():
        expected = actor(norm(torch.as_tensor(feats))).numpy()
    np.testing.assert_allclose(policy.act(obs), expected, rtol=0, atol=1e-6)
    from_file = load_policy(run / "checkpoint.pt", expect=algo.SPEC.name)
    np.testing.assert_array_equal(from_file.act(obs), expected.clip(-1, 1))

    # it acts on a batch of environments
    world = HuntWorld(policy.cfg, 5)
    world.reset(seed=1)
    tgt = make_target_policy("scripted", policy.cfg)
    policy.reset(5)
    tgt.reset(5)
    for _ in range(3):
        act = policy.act(world.hunter_observations())
        assert act.shape == (5, 3, 2) and np.all(np.isfinite(act)) and np.all(np.abs(act) <= 1)
        world.step(act, tgt.act(world.target_observation()))


def test_load_policy_errors(tmp_path, tiny_dataset):
    with pytest.raises(ConfigError, match="no checkpoint"):
        load_policy(tmp_path / "missing", expect="omar")
    bc.SPEC.train(tiny_dataset, bc.SPEC.make_config("quick", train_steps=2, eval_every=0), tmp_path / "bc",
             progress=False)
    with pytest.raises(ConfigError, match="bc run, not omar"):
        load_policy(tmp_path / "bc", expect="omar")
    with pytest.raises(ConfigError, match="takes no options"):
        load_policy(tmp_path / "bc", expect="bc", steps=3)


@pytest.mark.parametrize("algo", ALGOS, ids=lambda m: m.SPEC.name)
def test_config_errors_and_typing(algo):
    with pytest.raises(ConfigError, match="unknown preset"):
        algo.SPEC.make_config("huge")
    with pytest.raises(ConfigError, match="unknown .* option"):
        algo.SPEC.make_config("quick", learning_rat=1.0)
    with pytest.raises(ConfigError, match="train_steps"):
        algo.SPEC.make_config("paper", train_steps="many")
    with pytest.raises(ConfigError, match="batch_size"):
        algo.SPEC.make_config("paper", batch_size=0)
    with pytest.raises(ConfigError, match="learning_rate"):
        algo.SPEC.make_config("paper", learning_rate=[1])
    cfg = algo.SPEC.make_config("paper", train_steps="5000", learning_rate="1e-4")
    assert (cfg.train_steps, cfg.learning_rate) == (5000, 1e-4)
    assert algo.SPEC.make_config("paper").train_steps == (2000 if algo in (macql, omar) else 20_000)
    assert algo.SPEC.make_config("quick").train_steps == 200


def test_algorithm_specific_options():
    assert omar.SPEC.make_config("paper", normalise_q="true").normalise_q is True
    with pytest.raises(ConfigError, match="normalise_q"):
        omar.SPEC.make_config("paper", normalise_q="yes")
    with pytest.raises(ConfigError, match="omar_coe"):
        omar.SPEC.make_config("paper", omar_coe=1.5)
    with pytest.raises(ConfigError, match="gamma"):
        macql.SPEC.make_config("paper", gamma="2")
    cfg = omar.SPEC.make_config("paper")
    assert (cfg.omar_coe, cfg.cql_alpha, cfg.hidden_dim, cfg.learning_rate, cfg.batch_size, cfg.gamma, cfg.tau) \
        == (0.9, 0.5, 64, 0.01, 1024, 0.95, 0.01)


def test_heading_features_make_due_west_one_action(tiny_dataset, tmp_path):
    from covert_hunt.learn.mlp import HeadingActor, TwinCritic

    torch.manual_seed(0)
    critic = TwinCritic(3, 5, 2, 16, 2, heading=True)
    obs = torch.randn(4, 3, 5)
    west_a, west_b = torch.tensor([1.0, 0.3]).expand(4, 3, 2), torch.tensor([-1.0, 0.3]).expand(4, 3, 2)
    assert torch.allclose(critic.q1(obs, west_a), critic.q1(obs, west_b), atol=1e-5)
    actor = HeadingActor(3, 5, 16, 2)
    a = actor(obs)
    assert a.shape == (4, 3, 2) and a.abs().max() <= 1.0
    cfg = macql.SPEC.make_config("quick", heading_features=True, train_steps=4, eval_every=0, checkpoint_every=2)
    macql.SPEC.train(tiny_dataset, cfg, tmp_path / "run", target="scripted", progress=False)
    policy = load_policy(tmp_path / "run", expect="macql")
    assert policy.act(np.asarray(tiny_dataset["observations"][:5])).shape == (5, 3, 2)


def test_bc_mixture_head_acts_at_the_commonest_behaviour_not_the_average():
    """Two behaviours in one state, due east (70 %) and due north (30 %): the MSE regression acts
    between them, the gmm head at the commonest one; its config refuses a heading on a line."""
    torch.manual_seed(0)
    obs = torch.zeros(512, 1, 4)
    north = torch.rand(512, 1) < 0.3
    act = torch.stack([torch.where(north, 0.5, 0.0), torch.ones(512, 1)], -1)   # theta = pi a_0
    batch = bc.Batch(obs, act, torch.zeros(512, 1), obs, torch.zeros(512))
    headings = {}
    for head in ("mse", "gmm"):
        cfg = bc.SPEC.make_config("paper", head=head, hidden_dim=16, learning_rate=1e-2)
        learner = bc.BCLearner(cfg, 1, 4, 2, np.zeros(4), np.ones(4))
        for step in range(400):
            learner.update(batch, step)
        with torch.no_grad():
            headings[head] = learner.actor(obs[:1]).numpy()[0, 0]
    assert 0.05 < headings["mse"][0] < 0.3                   # between east (0) and north (0.5)
    assert abs(headings["gmm"][0]) < 0.03 and headings["gmm"][1] == pytest.approx(1.0, abs=0.03)
    with pytest.raises(ConfigError, match="heading_features"):
        bc.SPEC.make_config("paper", head="gmm", heading_features=False)
    with pytest.raises(ConfigError, match="head"):
        bc.SPEC.make_config("paper", head="mdn")


@pytest.mark.parametrize("algo", [iql, td3bc, bc], ids=lambda m: m.SPEC.name)
def test_reward_reading_learners_pick_the_better_of_two_behaviours(algo):
    """One state, two behaviours as often: due east ends the episode with reward 1, due north with
    0. IQL acts east; TD3+BC turns from north past east (its Q, fitted on two actions, keeps rising
    beyond the better one, and only the imitation term holds it near the data); BC, which reads no
    reward, acts between the two."""
    torch.manual_seed(0)
    n = 512
    obs = torch.zeros(n, 1, 4)
    north = torch.arange(n)[:, None] % 2 == 1
    act = torch.stack([torch.where(north, 0.5, 0.0), torch.ones(n, 1)], -1)   # theta = pi a_0
    batch = bc.Batch(obs, act, (~north).float(), obs, torch.ones(n))
    cfg = algo.SPEC.make_config("paper", hidden_dim=32, learning_rate=3e-3, **(
        {} if algo is bc else {"reward_scale": 1.0, "tau": 0.05}), **({"expectile": 0.9} if algo is iql else {}))
    learner = LEARNERS[algo](cfg, 1, 4, 2, np.zeros(4), np.ones(4))
    for step in range(600):
        learner.update(batch, step)
    with torch.no_grad():
        heading = learner.actor(obs[:1]).numpy()[0, 0, 0]
    if algo is bc:
        assert 0.15 < heading < 0.35
    elif algo is iql:
        assert abs(heading) < 0.08, heading
    else:
        assert -0.4 < heading < 0.05, heading


def test_iql_and_td3bc_options():
    assert iql.expectile_loss(torch.tensor([-1.0, 1.0]), 0.9).tolist() == pytest.approx([0.1, 0.9])
    with pytest.raises(ConfigError, match="expectile"):
        iql.SPEC.make_config("paper", expectile=1.0)
    with pytest.raises(ConfigError, match="expectile"):
        iql.SPEC.make_config("paper", expectile=0.3)
    with pytest.raises(ConfigError, match="bc_alpha"):
        td3bc.SPEC.make_config("paper", bc_alpha=-1)
    for algo in (iql, td3bc):  # the published widths, with the other Q-learners' discount and scale
        cfg = algo.SPEC.make_config("paper")
        assert (cfg.hidden_dim, cfg.batch_size, cfg.tau, cfg.gamma, cfg.reward_scale) == (256, 256, 0.005, 0.95, 0.01)
    # the learning rates and alpha chosen on validation episodes (docs/baselines.md)
    assert iql.SPEC.make_config("paper").learning_rate == 3e-3
    paper = td3bc.SPEC.make_config("paper")
    assert (paper.learning_rate, paper.bc_alpha, paper.q_reads) == (1e-3, 1.0, "raw")



def test_td3bc_q_term_reads_the_heading_direction_or_the_raw_vector():
    """``q_reads``: the actor's Q term at (cos, sin) of atan2(v, u), the action taken, or at the raw
    (u, v) itself; through the direction the critic's pull on the heading grows as 1/|(u, v)|."""
    from covert_hunt.learn.mlp import action_features, action_from_features

    with pytest.raises(ConfigError, match="q_reads must be 'direction' or 'raw'"):
        td3bc.SPEC.make_config("paper", q_reads="both")
    from covert_hunt.learn.configs import flat_config, stored_config

    # a run written before the option existed read the direction: it reads back so
    old = {k: v for k, v in flat_config(td3bc.SPEC.make_config("paper")).items() if k != "q_reads"}
    assert stored_config(td3bc.TD3BCConfig, old, "td3bc").q_reads == "direction"
    M, obs_dim = 3, 6
    o = torch.randn(5, M, obs_dim, generator=torch.Generator().manual_seed(1))
    for reads in ("direction", "raw"):
        torch.manual_seed(0)
        core = td3bc.TD3BCLearner(td3bc.SPEC.make_config("quick", q_reads=reads), M, obs_dim, 2,
                                  np.zeros(obs_dim), np.ones(obs_dim))
        seen = {}

        def capture(o, act, pi, q_pi, raw, seen=seen):
            seen.update(q=q_pi.detach(), raw=raw.detach())
            return q_pi.sum(), {}

        core.actor_loss = capture
        core.actor_update(o, torch.zeros(5, M, 2))
        raw = seen["raw"]
        want = core.critic.q1_of_features(o, raw) if reads == "raw" else core.critic.q1(o, action_from_features(raw))
        torch.testing.assert_close(seen["q"], want)
    a = torch.rand(5, M, 2) * 2 - 1  # at an action's own features both read the same Q
    torch.testing.assert_close(core.critic.q1(o, a), core.critic.q1_of_features(o, action_features(a, True)))

    def heading_grad(raw):  # dQ/d(u, v) through the direction
        raw = raw.clone().requires_grad_(True)
        core.critic.q1(o, action_from_features(raw)).sum().backward()
        return raw.grad[..., :2]

    unit = action_features(a, True)
    short = torch.cat([0.1 * unit[..., :2], unit[..., 2:]], -1)  # the same heading at a tenth of the length
    torch.testing.assert_close(heading_grad(short), 10 * heading_grad(unit), rtol=1e-3, atol=1e-5)
