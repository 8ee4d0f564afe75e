"""Behaviour policies of the dataset tiers, the DDPG evader's weights, the target env."""

import json

import gymnasium
import numpy as np
import pytest

import covert_hunt.env  # noqa: F401  (registers CovertHuntTarget-v0)
from covert_hunt.config import ConfigError, EnvConfig
from covert_hunt.policies import make_hunter_policy, make_target_policy
from covert_hunt.policies.behaviour import LateFormation, NoisyActions, noisy_covert, wrong_roles
from covert_hunt.policies.ddpg_evader import DDPGEvader, export_actor, shipped_weights
from covert_hunt.policies.scripted_evader import ScriptedEvader
from covert_hunt.policies.scripted_hunters import CovertEncirclement, GreedyPursuit
from covert_hunt.world import HuntWorld, scenario

BEHAVIOURS = ["noisy-covert", "noisy-greedy", "late-covert", "wrong-roles"]


@pytest.fixture(scope="module")
def short_cfg():
    return EnvConfig().override(["world.max_steps=40"])


@pytest.fixture(scope="module")
def obs_sequence(short_cfg):
    """Hunter and target observations of 12 decisions of covert hunters vs the scripted evader."""
    world = HuntWorld(short_cfg, batch_size=4)
    world.reset(seed=5)
    hunters, target = CovertEncirclement(short_cfg), ScriptedEvader(short_cfg)
    hunters.reset(4)
    hobs, tobs = [], []
    for _ in range(12):
        hobs.append(world.hunter_observations())
        tobs.append(world.target_observation())
        world.step(hunters.act(hobs[-1]), target.act(tobs[-1]))
    return hobs, tobs


def _play(policy, hobs):
    policy.reset(hobs[0].shape[0])
    return [policy.act(o) for o in hobs]


# ------------------------------------------------------------------ behaviour policies
@pytest.mark.parametrize("name", BEHAVIOURS)
def test_behaviours_act_in_range(name, short_cfg, obs_sequence):
    hobs, _ = obs_sequence
    policy = make_hunter_policy(name, short_cfg)
    assert policy.name == name
    B, M = hobs[0].shape[:2]
    for a in _play(policy, hobs):
        assert a.shape == (B, M, 2)
        assert np.all(np.isfinite(a)) and np.all(np.abs(a) <= 1.0)


def test_behaviours_drive_the_world(short_cfg):
    """Closed loop from the same start: every behaviour moves the hunters (each of them tens of
    metres in 30 decisions), each its own way (no two end in the same place), and the wrong-roles
    formation sends hunter 1, not the jammer, in first."""
    ends = {}
    for name in BEHAVIOURS:
        world = HuntWorld(short_cfg, batch_size=2)
        world.reset(seed=1)
        start = world.hunter_positions().copy()
        policy, target = make_hunter_policy(name, short_cfg), ScriptedEvader(short_cfg)
        policy.reset(2)
        for _ in range(30):
            world.step(policy.act(world.hunter_observations()), target.act(world.target_observation()))
        ends[name] = world.hunter_positions().copy()
        travelled = np.linalg.norm(ends[name] - start, axis=-1)
        assert np.all(travelled > 20.0), (name, travelled)
        if name == "wrong-roles":
            target_end = world.target_position().copy()
    for a in BEHAVIOURS:
        for b in BEHAVIOURS:
            if a < b:
                assert np.abs(ends[a] - ends[b]).max() > 1.0, (a, b)
    dist = np.linalg.norm(ends["wrong-roles"] - target_end[:, None], axis=-1)
    assert np.all(dist[:, 1] < dist[:, 0])


def test_noisy_actions_are_seeded(short_cfg, obs_sequence):
    hobs, _ = obs_sequence
    a = _play(noisy_covert(short_cfg, seed=3), hobs)
    b = _play(noisy_covert(short_cfg, seed=3), hobs)
    c = _play(noisy_covert(short_cfg, seed=4), hobs)
    for x, y in zip(a, b, strict=True):
        np.testing.assert_array_equal(x, y)
    assert not np.allclose(np.array(a), np.array(c))
    reg_a = _play(make_hunter_policy("noisy-greedy", short_cfg, seed=9), hobs)
    reg_b = _play(make_hunter_policy("noisy-greedy", short_cfg, seed=9), hobs)
    np.testing.assert_array_equal(np.array(reg_a), np.array(reg_b))


def test_noisy_actions_without_noise_equal_the_base(short_cfg, obs_sequence):
    hobs, _ = obs_sequence
    base = _play(CovertEncirclement(short_cfg), hobs)
    quiet = NoisyActions(short_cfg, CovertEncirclement(short_cfg), sigma=0.0, seed=1)
    assert quiet.name == "noisy-covert"
    for x, y in zip(_play(quiet, hobs), base, strict=True):
        np.testing.assert_array_equal(x, y)
    # With noise the actions move, by about sigma where they are not clipped.
    noisy = np.array(_play(NoisyActions(short_cfg, CovertEncirclement(short_cfg), 0.3, seed=1), hobs))
    diff = (noisy - np.array(base))[np.abs(noisy) < 1.0]
    assert 0.2 < diff.std() < 0.4


def test_late_formation_switches_at_delay(short_cfg):
    """Greedy while t < delay, covert from then on, per episode (a batch with mixed t)."""
    cfg, B, delay = short_cfg, 4, 5
    world = HuntWorld(cfg, batch_size=B)
    world.reset(seed=2)
    late, greedy, covert = LateFormation(cfg, delay=delay), GreedyPursuit(cfg), CovertEncirclement(cfg)
    target = ScriptedEvader(cfg)
    for p in (late, greedy, covert):
        p.reset(B)
    mixed = False
    for step in range(12):
        if step == 3:  # restart half the batch: from here its t lags by 3
            mask = np.array([True, True, False, False])
            world.reset(mask=mask)
            for p in (late, greedy, covert):
                p.reset(B, mask)
        obs = world.hunter_observations()
        t = world.t.copy()
        a_late, a_greedy, a_covert = late.act(obs), greedy.act(obs), covert.act(obs)
        for b in range(B):
            np.testing.assert_array_equal(a_late[b], a_covert[b] if t[b] >= delay else a_greedy[b])
        if (t >= delay).any() and (t < delay).any():
            mixed = True
            assert not np.allclose(a_greedy, a_covert)
        world.step(a_late, target.act(world.target_observation()))
    assert mixed


def test_late_formation_default_delay_is_greedy_on_a_short_horizon(short_cfg, obs_sequence):
    hobs, _ = obs_sequence
    late = make_hunter_policy("late-covert", short_cfg)
    assert late.delay == 60
    for x, y in zip(_play(late, hobs), _play(GreedyPursuit(short_cfg), hobs), strict=True):
        np.testing.assert_array_equal(x, y)


def test_wrong_roles(short_cfg, obs_sequence):
    hobs, _ = obs_sequence
    policy = wrong_roles(short_cfg)
    np.testing.assert_array_equal(policy.roles, [1, 0, 2])
    right = np.array(_play(CovertEncirclement(short_cfg), hobs))
    assert not np.allclose(np.array(_play(policy, hobs)), right)
    four = EnvConfig().override(["world.num_hunters=4"])
    np.testing.assert_array_equal(wrong_roles(four).roles, [1, 0, 2, 3])


@pytest.mark.parametrize("roles", [[0, 0, 1], [0, 1], [0, 1, 3], [1, 2, 3]])
def test_roles_must_be_a_permutation(cfg, roles):
    with pytest.raises(ValueError, match="permutation"):
        CovertEncirclement(cfg, roles=roles)
    with pytest.raises(ValueError, match="permutation"):
        GreedyPursuit(cfg, roles=roles)


# ------------------------------------------------------------------------ DDPG evader
def _target_dim(cfg):
    return scenario.target_layout(cfg.world.num_hunters, cfg.world.num_obstacles).dim


def _actor(in_dim, seed=0):
    import torch

    torch.manual_seed(seed)
    return torch.nn.Sequential(torch.nn.Linear(in_dim, 8), torch.nn.ReLU(), torch.nn.Linear(8, 8),
                               torch.nn.ReLU(), torch.nn.Linear(8, 2), torch.nn.Tanh())


def _target_batch(obs_sequence):
    _, tobs = obs_sequence
    return np.concatenate(tobs[::3])  # (16, target_obs_dim), several times and episodes


def test_export_and_load_match_torch(cfg, obs_sequence, tmp_path):
    import torch

    dim = _target_dim(cfg)
    mu = _actor(dim)
    meta = {"timesteps": 123, "train_config": {"seed": 0}, "note": "test"}
    path = export_actor(mu, tmp_path / "sub" / "actor.npz", meta)
    assert path.is_file()
    evader = DDPGEvader(cfg, weights=path)
    assert evader.meta == meta and len(evader.layers) == 3
    obs = _target_batch(obs_sequence)
    assert obs.shape == (16, dim)
    got = evader.act(obs)
    with torch.no_grad():
        want = mu(torch.from_numpy(obs)).numpy()
    assert got.shape == (16, 2) and got.dtype == np.float64
    np.testing.assert_allclose(got, want, rtol=1e-5, atol=1e-6)
    assert np.all(np.abs(got) <= 1.0) and got.std() > 0
    via_registry = make_target_policy("ddpg", cfg, weights=str(path))
    np.testing.assert_array_equal(via_registry.act(obs), got)


def test_wrong_input_width(cfg, tmp_path):
    dim = _target_dim(cfg)
    path = export_actor(_actor(dim + 3), tmp_path / "wide.npz", {})
    with pytest.raises(ConfigError, match=f"expects {dim + 3} observation features.*gives {dim}"):
        DDPGEvader(cfg, weights=path)
    # Weights of the default world do not fit a world with another number of hunters.
    ok = export_actor(_actor(dim), tmp_path / "ok.npz", {})
    with pytest.raises(ConfigError, match=f"expects {dim} observation"):
        DDPGEvader(EnvConfig().override(["world.num_hunters=4"]), weights=ok)


def test_missing_weights(cfg, tmp_path):
    with pytest.raises(ConfigError, match=r"not found.*train-evader"):
        DDPGEvader(cfg, weights=tmp_path / "none.npz")
    with pytest.raises(ConfigError, match="not found"):
        make_target_policy("ddpg", cfg, weights=tmp_path / "none.npz")


def test_unreadable_weights(cfg, tmp_path):
    garbage = tmp_path / "garbage.npz"
    garbage.write_bytes(b"definitely not a numpy archive\n" * 20)
    with pytest.raises(ConfigError, match="unreadable"):
        DDPGEvader(cfg, weights=garbage)
    keys_missing = tmp_path / "keys.npz"
    np.savez(keys_missing, num_layers=2, w0=np.zeros((3, 2), np.float32))
    with pytest.raises(ConfigError, match="unreadable"):
        DDPGEvader(cfg, weights=keys_missing)


@pytest.mark.parametrize("damage", ["truncated", "empty"])
def test_damaged_weights_are_a_config_error(cfg, tmp_path, damage):
    path = export_actor(_actor(_target_dim(cfg)), tmp_path / "w.npz", {"timesteps": 1})
    data = path.read_bytes()
    path.write_bytes(data[: len(data) // 2] if damage == "truncated" else b"")
    with pytest.raises(ConfigError, match="unreadable"):
        DDPGEvader(cfg, weights=path)


def test_shipped_evader(cfg, obs_sequence):
    path = shipped_weights()
    if not path.is_file():
        pytest.skip("weights not shipped yet")
    evader = make_target_policy("ddpg", cfg)
    assert isinstance(evader, DDPGEvader)
    obs = _target_batch(obs_sequence)[:4]
    a = evader.act(obs)
    assert a.shape == (4, 2) and np.all(np.isfinite(a)) and np.all(np.abs(a) <= 1.0)
    assert {"timesteps", "train_config"} <= set(evader.meta)
    json.dumps(evader.meta)


# ------------------------------------------------------------------------- target env
def test_target_env_with_noisy_hunters_runs(short_cfg):
    env = gymnasium.make("CovertHuntTarget-v0", config=short_cfg, hunter_policies=("noisy-covert",))
    obs, info = env.reset(seed=0)
    env.action_space.seed(0)
    assert info["hunters"] == "noisy-covert"
    assert obs.shape == env.observation_space.shape and obs.dtype == np.float32
    for _ in range(20):
        obs, reward, term, trunc, info = env.step(env.action_space.sample())
        assert obs.shape == env.observation_space.shape and np.all(np.isfinite(obs))
        assert isinstance(reward, float) and np.isfinite(reward)
        assert info["hunters"] == "noisy-covert"
        if term or trunc:
            obs, info = env.reset()
    env.close()
