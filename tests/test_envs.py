"""PettingZoo and Gymnasium adapters: API conformance, seeding, determinism, rendering."""

import warnings

import gymnasium
import numpy as np
import pytest
from gymnasium.utils.env_checker import check_env
from pettingzoo.test import api_test, max_cycles_test, parallel_api_test, parallel_seed_test, render_test

import covert_hunt.env  # noqa: F401  (registers CovertHuntTarget-v0)
from covert_hunt.config import ConfigError, EnvConfig
from covert_hunt.env import CovertHuntTargetEnv, covert_hunt_v0


def _cfg(M=3, K=4, current=False, extra=()):
    sets = [f"world.num_hunters={M}", f"world.num_obstacles={K}", f"world.current={str(current).lower()}"]
    if M == 2:
        sets.append("world.encirclement_max_gap_deg=200")
    return EnvConfig().override(sets + list(extra))


@pytest.mark.parametrize("M, K, current, target_as_agent", [
    (3, 4, False, False),
    (2, 0, True, True),
    (5, 6, False, True),
    (3, 0, True, False),
    (3, 6, True, True),
])
def test_parallel_api(M, K, current, target_as_agent):
    # The shipped DDPG evader reads the default layout (M = 3, 4 obstacles); others use the scripted one.
    target = "ddpg" if (M, K) == (3, 4) else "scripted"
    env = covert_hunt_v0.parallel_env(_cfg(M, K, current), target_as_agent=target_as_agent, target_policy=target)
    parallel_api_test(env, num_cycles=100)
    expected = [f"hunter_{i}" for i in range(M)] + (["target"] if target_as_agent else [])
    assert env.possible_agents == expected


def test_parallel_seed_test():
    parallel_seed_test(lambda: covert_hunt_v0.parallel_env(_cfg()), num_cycles=50)


@pytest.mark.parametrize("target_as_agent", [False, True])
def test_parallel_env_multi_step_determinism(target_as_agent):
    cfg = _cfg(current=True)
    envs = [covert_hunt_v0.parallel_env(cfg, target_as_agent=target_as_agent) for _ in range(2)]
    first = [env.reset(seed=123)[0] for env in envs]
    for agent in first[0]:
        np.testing.assert_array_equal(first[0][agent], first[1][agent])
    rng = np.random.default_rng(9)
    steps = 0
    while envs[0].agents and steps < 300:
        actions = {a: rng.uniform(-1, 1, 2).astype(np.float32) for a in envs[0].agents}
        out = [env.step(actions) for env in envs]
        (o1, r1, te1, tr1, i1), (o2, r2, te2, tr2, i2) = out
        assert o1.keys() == o2.keys()
        for agent in o1:
            np.testing.assert_array_equal(o1[agent], o2[agent])
        assert r1 == r2 and te1 == te2 and tr1 == tr2
        for agent in i1:
            assert i1[agent]["kl"] == i2[agent]["kl"]
            assert i1[agent]["detected"] == i2[agent]["detected"]
        steps += 1
    assert steps == 300
    np.testing.assert_array_equal(envs[0].state(), envs[1].state())
    # And a different seed gives a different episode.
    other = covert_hunt_v0.parallel_env(cfg, target_as_agent=target_as_agent)
    obs = other.reset(seed=124)[0]
    assert not np.array_equal(obs["hunter_0"], first[0]["hunter_0"])


def test_parallel_env_spaces_and_episode_end():
    cfg = _cfg(extra=["world.max_steps=40"])
    env = covert_hunt_v0.parallel_env(cfg, target_as_agent=True)
    obs, infos = env.reset(seed=0)
    rng = np.random.default_rng(0)
    assert env.state().shape == env.state_space.shape
    for t in range(40):
        for agent, o in obs.items():
            assert env.observation_space(agent).contains(o), (agent, t)
        actions = {a: rng.uniform(-1, 1, 2).astype(np.float32) for a in env.agents}
        obs, rewards, terms, truncs, infos = env.step(actions)
        assert set(rewards) == set(env.possible_agents)
        hunter_rewards = {rewards[a] for a in env.possible_agents if a.startswith("hunter")}
        assert len(hunter_rewards) == 1  # shared reward
        info = infos["hunter_0"]
        assert {"kl", "covert_ok", "detected", "captured", "collisions", "distances",
                "target_sensed"} <= set(info)
        assert info["distances"].shape == (3,) and info["collisions"].shape == (3,)
    assert all(truncs.values()) and not any(terms.values())
    assert env.agents == []
    with pytest.raises(RuntimeError):
        env.step(actions)


def test_parallel_env_rejects_missing_actions():
    env = covert_hunt_v0.parallel_env(_cfg())
    env.reset(seed=0)
    with pytest.raises(KeyError):
        env.step({"hunter_0": np.zeros(2, dtype=np.float32)})


def test_target_env_check_env():
    with warnings.catch_warnings():
        warnings.simplefilter("ignore")
        check_env(CovertHuntTargetEnv(_cfg(extra=["world.max_steps=50"])))


def test_target_env_via_gymnasium_make():
    env = gymnasium.make("CovertHuntTarget-v0")
    with warnings.catch_warnings():
        warnings.simplefilter("ignore")
        check_env(env.unwrapped)
    obs, info = env.reset(seed=3)
    assert env.observation_space.contains(obs)
    assert info["hunters"] in ("covert", "greedy")
    obs2, reward, term, trunc, info2 = env.step(env.action_space.sample())
    assert env.observation_space.contains(obs2)
    assert isinstance(reward, float) and np.isfinite(reward)
    assert {"kl", "detected", "captured", "hunters"} <= set(info2)
    env.close()


def test_target_env_seeding_is_reproducible():
    cfg = _cfg(extra=["world.max_steps=60"])
    runs = []
    for _ in range(2):
        env = CovertHuntTargetEnv(cfg)
        obs, info = env.reset(seed=77)
        seq, rng = [obs], np.random.default_rng(1)
        for _ in range(60):
            obs, reward, term, trunc, _ = env.step(rng.uniform(-1, 1, 2))
            seq.append(np.append(obs, reward))
            if term or trunc:
                break
        runs.append((info["hunters"], np.concatenate(seq)))
    assert runs[0][0] == runs[1][0]
    np.testing.assert_array_equal(runs[0][1], runs[1][1])


def test_render_rgb_array():
    env = covert_hunt_v0.parallel_env(_cfg(), render_mode="rgb_array")
    env.reset(seed=0)
    frame = env.render()
    assert frame.ndim == 3 and frame.shape[2] == 3 and frame.dtype == np.uint8
    assert frame.shape[0] > 50 and frame.shape[1] > 50
    assert frame.std() > 0  # not a blank image
    tenv = CovertHuntTargetEnv(_cfg(), render_mode="rgb_array")
    tenv.reset(seed=0)
    tframe = tenv.render()
    assert tframe.ndim == 3 and tframe.shape[2] == 3 and tframe.dtype == np.uint8


def test_bad_render_mode_rejected():
    with pytest.raises(ValueError, match="'ansi' is not supported"):
        covert_hunt_v0.parallel_env(_cfg(), render_mode="ansi")
    with pytest.raises(ValueError):
        CovertHuntTargetEnv(_cfg(), render_mode="human")


def test_aec_env_passes_pettingzoo_api_and_render_tests():
    """PettingZoo's conventions: env()/raw_env() beside parallel_env(), max_cycles, render modes."""
    import matplotlib

    matplotlib.use("Agg")
    short = _cfg(extra=["world.max_steps=30"])
    with warnings.catch_warnings():
        warnings.simplefilter("ignore")
        api_test(covert_hunt_v0.env(short), num_cycles=60)
        render_test(lambda render_mode=None: covert_hunt_v0.env(short, render_mode=render_mode))
        max_cycles_test(covert_hunt_v0)
    aec = covert_hunt_v0.raw_env(short)
    aec.reset(seed=0)
    assert aec.agents == ["hunter_0", "hunter_1", "hunter_2"]


def test_max_cycles_truncates_and_bad_values_are_one_line():
    env = covert_hunt_v0.parallel_env(_cfg(), max_cycles=3)
    env.reset(seed=0)
    for _ in range(3):
        _, _, terms, truncs, _ = env.step({a: np.zeros(2, dtype=np.float32) for a in env.agents})
    assert all(truncs.values()) and not env.agents
    for bad in (0, -1, 2.5):
        with pytest.raises(ConfigError, match="max_cycles"):
            covert_hunt_v0.parallel_env(_cfg(), max_cycles=bad)


def test_both_envs_refuse_a_step_after_the_end():
    """Gymnasium and PettingZoo agree: an ended episode raises until reset()."""
    env = CovertHuntTargetEnv(_cfg(extra=["world.max_steps=3"]))
    env.reset(seed=0)
    ended = False
    while not ended:
        _, _, terminated, truncated, _ = env.step(env.action_space.sample())
        ended = terminated or truncated
    with pytest.raises(RuntimeError, match="finished episode"):
        env.step(env.action_space.sample())
    env.reset(seed=1)
    env.step(env.action_space.sample())
