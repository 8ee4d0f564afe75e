"""Batched envs (Gymnasium vector env, hunters' batched parallel env) and their SB3 views."""

import gymnasium
import numpy as np
import pytest

import covert_hunt.env  # noqa: F401  (registers CovertHuntTarget-v0)
from covert_hunt.config import ConfigError, EnvConfig
from covert_hunt.env.sb3 import SB3VecEnv
from covert_hunt.env.vector import HunterVectorEnv, TargetVectorEnv
from covert_hunt.policies import make_hunter_policy
from covert_hunt.world import HuntWorld
from covert_hunt.world.scenario import evader_reward

_SHORT = EnvConfig().override(["world.max_steps=40"])


def test_make_vec_builds_the_batched_env_not_copies():
    env = gymnasium.make_vec("CovertHuntTarget-v0", num_envs=5)
    single = gymnasium.make("CovertHuntTarget-v0")
    assert isinstance(env.unwrapped, TargetVectorEnv) and env.num_envs == 5
    assert env.unwrapped.world.B == 5
    assert env.single_observation_space == single.observation_space
    assert env.single_action_space == single.action_space
    obs, info = env.reset(seed=0)
    assert obs.shape == (5, single.observation_space.shape[0]) and obs.dtype == np.float32
    assert set(info["hunters"]) <= {"covert", "greedy"}


def test_target_vector_env_rows_are_single_world_episodes():
    """Row b of the vector env plays exactly episode b of the world's stream (seed), reward included."""
    cfg, seed, n = EnvConfig(), 3, 4
    env = TargetVectorEnv(n, cfg, hunter_policies=("covert",))
    obs, _ = env.reset(seed=seed)
    rng = np.random.default_rng(0)
    actions = rng.uniform(-1, 1, (30, n, 2))
    singles = []
    for b in range(n):
        w = HuntWorld(cfg, batch_size=1)
        w.reset(seed=seed, first_episode=b)
        hunters = make_hunter_policy("covert", cfg)
        hunters.reset(1)
        singles.append((w, hunters))
        np.testing.assert_array_equal(w.target_observation()[0], obs[b])
    for a in actions:
        obs, reward, terminated, truncated, _ = env.step(a)
        for b, (w, hunters) in enumerate(singles):
            _, te, tr, info = w.step(hunters.act(w.hunter_observations()), a[b:b + 1])
            np.testing.assert_array_equal(w.target_observation()[0], obs[b])
            assert reward[b] == evader_reward(info, te, tr, cfg)[0]
            assert te[0] == terminated[b] and tr[0] == truncated[b]


def test_same_step_autoreset_reports_the_final_observation():
    env = TargetVectorEnv(3, _SHORT)
    env.reset(seed=1)
    time_index = env.world.target_layout["time"].start
    for _ in range(40):
        obs, _, terminated, truncated, infos = env.step(np.zeros((3, 2)))
        if (terminated | truncated).any():
            break
    done = terminated | truncated
    assert done.any(), "an episode of 40 decisions must end within 40 steps"
    np.testing.assert_array_equal(infos["_final_obs"], done)
    assert np.all(obs[done, time_index] == 0.0)                       # a new episode starts
    assert np.all(infos["final_obs"][done, time_index] > 0.0)       # the old one's last view
    assert not env.world.done.any()


def test_vector_envs_are_reproducible_from_the_seed():
    def play(seed):
        env = TargetVectorEnv(4, _SHORT)
        out = [env.reset(seed=seed)[0]]
        rng = np.random.default_rng(5)
        for _ in range(60):
            out.append(env.step(rng.uniform(-1, 1, (4, 2)))[0])
        return np.stack(out)
    np.testing.assert_array_equal(play(2), play(2))
    assert not np.array_equal(play(2), play(3))


def test_hunter_vector_env_shapes_rewards_and_autoreset():
    env = HunterVectorEnv(4, _SHORT)
    obs, _ = env.reset(seed=0)
    assert list(obs) == env.possible_agents == ["hunter_0", "hunter_1", "hunter_2"]
    assert all(o.shape == (4,) + env.observation_space("hunter_0").shape for o in obs.values())
    ended = False
    for _ in range(45):
        actions = {a: np.zeros((4, 2)) for a in env.possible_agents}
        obs, rewards, terms, truncs, infos = env.step(actions)
        assert all(np.array_equal(rewards["hunter_0"], r) for r in rewards.values())
        if (terms["hunter_0"] | truncs["hunter_0"]).any():
            ended = True
            assert infos["final_obs"].shape == (4, 3, obs["hunter_0"].shape[1])
    assert ended
    with pytest.raises(KeyError, match="hunter_2"):
        env.step({"hunter_0": np.zeros((4, 2)), "hunter_1": np.zeros((4, 2))})


def test_bad_num_envs_is_one_line():
    for bad in (0, -2, 1.5, True):
        with pytest.raises(ConfigError, match="num_envs"):
            TargetVectorEnv(bad)
    with pytest.raises(ConfigError, match="hunter_policies"):
        TargetVectorEnv(2, hunter_policies=())


def test_sb3_views_follow_sb3_conventions():
    hunters = SB3VecEnv(HunterVectorEnv(2, _SHORT))
    assert hunters.num_envs == 6                              # 2 episodes x 3 hunters
    obs = hunters.reset()
    assert obs.shape == (6, hunters.observation_space.shape[0])
    for _ in range(40):
        obs, rewards, dones, infos = hunters.step(np.zeros((6, 2)))
        np.testing.assert_array_equal(rewards[0::3], rewards[2::3])  # one shared reward per episode
    assert dones.all()                                       # 40-decision episodes end together
    assert all("terminal_observation" in i and i["TimeLimit.truncated"] for i in infos)
    target = SB3VecEnv(TargetVectorEnv(3, _SHORT))
    assert target.reset().shape == (3, target.observation_space.shape[0])
    with pytest.raises(TypeError, match="TargetVectorEnv"):
        SB3VecEnv(gymnasium.make("CovertHuntTarget-v0"))


def test_sb3_ppo_trains_on_the_vector_env():
    from stable_baselines3 import PPO
    from stable_baselines3.common.vec_env import VecMonitor

    env = VecMonitor(SB3VecEnv(TargetVectorEnv(16, _SHORT)))
    model = PPO("MlpPolicy", env, n_steps=16, batch_size=128, n_epochs=1, seed=0, device="cpu")
    model.learn(1024)
    assert model.num_timesteps >= 1024
    assert len(model.ep_info_buffer) > 0                     # VecMonitor saw whole episodes
