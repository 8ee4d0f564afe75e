"""Offline datasets: collection, the HDF5 file (round trip, refusals), cards, samplers, CLI."""

import json
import os

import h5py
import numpy as np
import pytest

from covert_hunt import cli
from covert_hunt.config import ConfigError, EnvConfig
from covert_hunt.data.card import dataset_card, format_card
from covert_hunt.data.collect import TIERS, collect, fit_normalisers, split_episodes
from covert_hunt.data.samplers import Normaliser, TrajectoryWindows, Transitions, returns_to_go
from covert_hunt.data.schema import (
    EPISODE_FIELDS,
    SCHEMA_VERSION,
    TRANSITION_FIELDS,
    Dataset,
    DatasetError,
    read_attrs,
    read_dataset,
    write_dataset,
)
from covert_hunt.world import HuntWorld
from covert_hunt.world.core import ENV_ID
from covert_hunt.world.scenario import actions_to_commands

SHORT = ["world.max_steps=40"]
# A slow target that may start close and a wide capture radius: within 40 decisions some
# episodes end in capture (one at t=1, one mid-episode with seed 0) and the rest are truncated.
CAPTURING = [*SHORT, "world.target_max_speed=0.01", "world.target_min_start_distance=0",
             "world.attack_radius=400", "world.wall_block_distance=400"]


def _collect(overrides, tier="mixed", episodes=8, seed=0):
    cfg = EnvConfig().override(overrides)
    arrays, episodes_, attrs = collect(cfg, tier, episodes, seed, target="scripted")
    return cfg, arrays, episodes_, attrs


@pytest.fixture(scope="module")
def short():
    return _collect(SHORT)


@pytest.fixture(scope="module")
def capturing():
    return _collect(CAPTURING)


@pytest.fixture(scope="module")
def written(short, tmp_path_factory):
    """The short mixed dataset written once; tests that damage it work on a copy."""
    cfg, arrays, episodes, attrs = short
    path = tmp_path_factory.mktemp("ds") / "mixed.h5"
    write_dataset(path, arrays, episodes, attrs, fit_normalisers(arrays))
    return path


def _copy(src, dst):
    dst.write_bytes(src.read_bytes())
    return dst


# ------------------------------------------------------------------------- collection
def test_every_field_has_its_shape_and_dtype(short):
    cfg, a, ep, _ = short
    world = HuntWorld(cfg, batch_size=1)
    M, obs_dim = cfg.world.num_hunters, world.hunter_layout.dim
    state_dim, tdim = world.global_state().shape[1], world.target_layout.dim
    N, E = a["actions"].shape[0], 8
    assert N == ep["lengths"].sum() > 0
    expected = {
        "observations": ((N, M, obs_dim), np.float32), "next_observations": ((N, M, obs_dim), np.float32),
        "states": ((N, state_dim), np.float32), "next_states": ((N, state_dim), np.float32),
        "target_observations": ((N, tdim), np.float32), "actions": ((N, M, 2), np.float32),
        "actions_physical": ((N, M, 2), np.float32), "rewards": ((N, M), np.float32),
        "terminations": ((N,), np.bool_), "truncations": ((N,), np.bool_), "kl": ((N,), np.float32),
        "covert_ok": ((N,), np.bool_), "detected": ((N,), np.bool_), "captured": ((N,), np.bool_),
        "collisions": ((N, M), np.bool_), "episode_ids": ((N,), np.int32), "timesteps": ((N,), np.int32),
        "positions": ((N, M + 1, 2), np.float64), "next_positions": ((N, M + 1, 2), np.float64),
    }
    assert set(expected) == set(TRANSITION_FIELDS) == set(a)
    for name, (shape, dtype) in expected.items():
        assert a[name].shape == shape and a[name].dtype == dtype, name
    expected_ep = {"starts": np.int64, "lengths": np.int64, "policy": np.int32, "success": np.bool_,
                   "returns": np.float32}
    assert set(expected_ep) == set(EPISODE_FIELDS) == set(ep)
    for name, dtype in expected_ep.items():
        assert ep[name].shape == (E,) and ep[name].dtype == dtype, name
    for name in ("observations", "next_observations", "states", "target_observations", "actions"):
        assert np.all(np.isfinite(a[name])), name
    assert np.all(np.abs(a["actions"]) <= 1.0)


def test_step_divergence_is_recomputed_from_the_file(short):
    """Positions in metres and the roles are in the dataset: D of every step follows from them,
    and the normalised states hold the same positions (the documented layout)."""
    from covert_hunt.data.schema import STATE_LAYOUT
    from covert_hunt.world.scenario import normalise_position, step_divergence

    cfg, a, _, attrs = short
    M = cfg.world.num_hunters
    assert attrs["roles"] == ["jammer"] + ["transmitter"] * (M - 1) + ["target"]
    nxt = a["next_positions"]
    dist = np.linalg.norm(nxt[:, :M] - nxt[:, M:], axis=-1)
    np.testing.assert_allclose(step_divergence(dist, cfg), a["kl"], rtol=1e-5)
    per_vehicle = a["states"][:, : (M + 1) * len(STATE_LAYOUT)].reshape(-1, M + 1, len(STATE_LAYOUT))
    np.testing.assert_allclose(per_vehicle[..., 4:6], normalise_position(a["positions"], cfg.world.arena_size),
                               atol=1e-6)
    starts = np.flatnonzero(a["timesteps"] == 0)
    later = np.setdiff1d(np.arange(len(a["kl"])), starts)
    np.testing.assert_array_equal(a["positions"][later], a["next_positions"][later - 1])


def test_episode_index_is_consistent(short):
    _, a, ep, _ = short
    starts, lengths = ep["starts"], ep["lengths"]
    np.testing.assert_array_equal(starts, np.concatenate([[0], np.cumsum(lengths)[:-1]]))
    assert starts[-1] + lengths[-1] == len(a["actions"])
    for e, (s, n) in enumerate(zip(starts, lengths, strict=True)):
        assert np.all(a["episode_ids"][s:s + n] == e)
        np.testing.assert_array_equal(a["timesteps"][s:s + n], np.arange(n))
        # o_{t+1} of one step is o_t of the next, within the episode.
        np.testing.assert_array_equal(a["next_observations"][s:s + n - 1], a["observations"][s + 1:s + n])
        np.testing.assert_array_equal(a["next_states"][s:s + n - 1], a["states"][s + 1:s + n])
    assert np.all(np.diff(a["episode_ids"]) >= 0)
    # The policy index follows the tier's plan, in order.
    plan = split_episodes("mixed", 8)
    np.testing.assert_array_equal(ep["policy"], np.repeat(np.arange(len(plan)), [n for _, n in plan]))


def test_rewards_shared_returns_and_physical_actions(short):
    cfg, a, ep, _ = short
    np.testing.assert_array_equal(a["rewards"], np.repeat(a["rewards"][:, :1], a["rewards"].shape[1], 1))
    sums = [a["rewards"][s:s + n, 0].astype(np.float64).sum()
            for s, n in zip(ep["starts"], ep["lengths"], strict=True)]
    np.testing.assert_allclose(ep["returns"], sums, rtol=1e-5)
    physical = actions_to_commands(a["actions"], cfg.world.hunter_max_speed).astype(np.float32)
    np.testing.assert_array_equal(a["actions_physical"], physical)
    assert np.all(np.abs(a["actions_physical"][..., 0]) <= np.pi + 1e-6)
    assert np.all((a["actions_physical"][..., 1] >= 0)
                  & (a["actions_physical"][..., 1] <= cfg.world.hunter_max_speed + 1e-6))


@pytest.mark.parametrize("which", ["short", "capturing"])
def test_terminations_and_truncations_only_at_episode_ends(which, request):
    cfg, a, ep, _ = request.getfixturevalue(which)
    h = cfg.world.max_steps
    for s, n, ok in zip(ep["starts"], ep["lengths"], ep["success"], strict=True):
        term, trunc = a["terminations"][s:s + n], a["truncations"][s:s + n]
        assert not term[:-1].any() and not trunc[:-1].any()
        assert not (term & trunc).any()
        np.testing.assert_array_equal(term, a["captured"][s:s + n])
        if ok:
            assert term[-1] and not trunc[-1] and n <= h
        else:
            assert trunc[-1] and not term[-1] and n == h
    if which == "capturing":
        # Not vacuous: both endings occur, and a capture happens after the first step.
        success, lengths = ep["success"], ep["lengths"]
        assert success.any() and (~success).any()
        assert (lengths[success] > 1).any()


def test_bad_collect_arguments():
    cfg = EnvConfig().override(SHORT)
    with pytest.raises(ConfigError, match="episodes"):
        collect(cfg, "expert", 0, 0, target="scripted")
    with pytest.raises(ConfigError, match="unknown tier 'nope'"):
        collect(cfg, "nope", 2, 0, target="scripted")


# ------------------------------------------------------------------------- tier split
@pytest.mark.parametrize("tier", list(TIERS))
@pytest.mark.parametrize("n", [1, 2, 3, 5, 7, 10, 100])
def test_split_episodes_sums_exactly(tier, n):
    plan = split_episodes(tier, n)
    assert sum(c for _, c in plan) == n
    assert all(c > 0 for _, c in plan)
    names = [name for name, _ in TIERS[tier]]
    assert [name for name, _ in plan] == [name for name in names if name in dict(plan)]


@pytest.mark.parametrize("tier, n", [
    ("expert", 7), ("medium", 7), ("random", 3), ("mixed", 7), ("mixed", 100),
    ("mixed", 5), ("mixed", 10),
])
def test_split_episodes_rounds_each_share_by_at_most_one(tier, n):
    """Largest-remainder rounding: each count is the floor or the ceiling of share * n."""
    plan = dict(split_episodes(tier, n))
    for name, share in TIERS[tier]:
        exact = share * n
        assert plan.get(name, 0) in (np.floor(exact + 1e-9), np.ceil(exact - 1e-9)), (name, plan)


def test_split_episodes_unknown_tier():
    with pytest.raises(ConfigError, match="unknown tier 'expertt'"):
        split_episodes("expertt", 10)


# --------------------------------------------------------------------- the HDF5 file
def test_write_read_round_trip(short, written):
    cfg, a, ep, attrs = short
    ds = read_dataset(written)
    assert ds.path == written
    assert set(ds.arrays) == set(TRANSITION_FIELDS) and set(ds.episodes) == set(EPISODE_FIELDS)
    for name in TRANSITION_FIELDS:
        assert ds[name].dtype == a[name].dtype, name
        np.testing.assert_array_equal(ds[name], a[name], err_msg=name)
    for name in EPISODE_FIELDS:
        assert ds.episodes[name].dtype == ep[name].dtype, name
        np.testing.assert_array_equal(ds.episodes[name], ep[name], err_msg=name)
    assert ds.num_transitions == len(a["actions"]) and ds.num_episodes == 8
    assert ds.attrs["tier"] == "mixed" and int(ds.attrs["seed"]) == 0
    assert ds.attrs["env_id"] == ENV_ID and int(ds.attrs["schema_version"]) == SCHEMA_VERSION
    assert ds.attrs["target_policy"] == "scripted"
    assert json.loads(ds.attrs["policies"]) == attrs["policies"]
    assert json.loads(ds.attrs["policy_episodes"]) == attrs["policy_episodes"]
    assert int(ds.attrs["num_transitions"]) == ds.num_transitions
    assert int(ds.attrs["num_episodes"]) == ds.num_episodes
    loaded = EnvConfig.from_dict(json.loads(ds.attrs["config"]))
    assert loaded.to_dict() == cfg.to_dict() and ds.config.to_dict() == cfg.to_dict()
    assert ds.config.world.max_steps == 40
    norms = ds.attrs["normalisers"]
    assert set(norms) == {"observations", "states", "actions"}
    fitted = fit_normalisers(a)
    for name, stats in fitted.items():
        assert set(norms[name]) == {"mean", "std", "min", "max"}
        for key, value in stats.items():
            np.testing.assert_allclose(norms[name][key], value, err_msg=f"{name}/{key}")
    assert not list(written.parent.glob("*.partial"))
    assert list(written.parent.iterdir()) == [written]


def test_refuses_to_overwrite_unless_told(short, tmp_path):
    _, a, ep, attrs = short
    path = tmp_path / "d.h5"
    path.write_bytes(b"precious")
    with pytest.raises(DatasetError, match="exists; pass --overwrite"):
        write_dataset(path, a, ep, attrs)
    assert path.read_bytes() == b"precious"
    write_dataset(path, a, ep, attrs, overwrite=True)
    ds = read_dataset(path)
    np.testing.assert_array_equal(ds["actions"], a["actions"])
    assert ds.attrs["normalisers"] == {}
    assert not list(tmp_path.glob("*.partial"))


def test_write_rejects_missing_fields(short, tmp_path):
    _, a, ep, attrs = short
    arrays = {k: v for k, v in a.items() if k != "kl"}
    with pytest.raises(DatasetError, match="kl"):
        write_dataset(tmp_path / "d.h5", arrays, ep, attrs)
    assert not any(tmp_path.iterdir())


def test_missing_file(tmp_path):
    path = tmp_path / "none.h5"
    with pytest.raises(DatasetError, match="not found") as exc:
        read_dataset(path)
    assert "none.h5" in str(exc.value) and ".partial" not in str(exc.value)
    (tmp_path / "none.h5.partial").write_bytes(b"half")
    with pytest.raises(DatasetError, match=r"not found.*\.partial"):
        read_dataset(path)


@pytest.mark.parametrize("attr, value, needle", [
    ("schema_version", SCHEMA_VERSION + 1, f"schema version {SCHEMA_VERSION + 1}"),
    ("env_id", "covert_hunt_v9", "covert_hunt_v9"),
])
def test_wrong_version_or_env(written, tmp_path, attr, value, needle):
    path = _copy(written, tmp_path / "v.h5")
    with h5py.File(path, "r+") as f:
        f.attrs[attr] = value
    for read in (read_dataset, read_attrs):
        with pytest.raises(DatasetError, match=needle) as exc:
            read(path)
        assert len(str(exc.value).splitlines()) == 1


def test_attributes_alone_are_the_datasets(written, tmp_path):
    full = read_dataset(written).attrs
    assert read_attrs(written) == {k: v for k, v in full.items() if k != "normalisers"}
    with pytest.raises(DatasetError, match="not found"):
        read_attrs(tmp_path / "nowhere.h5")
    (tmp_path / "junk.h5").write_text("this is not HDF5\n" * 50)
    with pytest.raises(DatasetError, match="truncated or corrupt"):
        read_attrs(tmp_path / "junk.h5")


@pytest.mark.parametrize("name, index", [("rewards", (0, 0)), ("observations", (5, 1, 2)),
                                         ("episodes/returns", (3,))])
def test_checksum_mismatch(written, tmp_path, name, index):
    path = _copy(written, tmp_path / "c.h5")
    with h5py.File(path, "r+") as f:
        f[name][index] = f[name][index] + 1.0
    with pytest.raises(DatasetError, match="checksum"):
        read_dataset(path)
    # verify=False loads it anyway (and shows the change).
    read_dataset(path, verify=False)


def _edited_config(text: str) -> str:
    cfg = json.loads(text)
    cfg["world"]["arena_size"] = 2 * cfg["world"]["arena_size"]
    return json.dumps(cfg)


@pytest.mark.parametrize("attr, edit, needle", [
    ("config", _edited_config, "'config' attribute was changed"),
    ("tier", lambda v: "expert", "'tier' attribute was changed"),
    ("seed_scheme", lambda v: "legacy-v0", "'seed_scheme' attribute was changed"),
    ("config", lambda v: "{not json", "'config' attribute is not JSON"),
])
def test_attributes_that_change_meaning_are_checked(written, tmp_path, attr, edit, needle):
    """The arrays' checksum alone let an edited world or tier pass into training."""
    path = _copy(written, tmp_path / "a.h5")
    with h5py.File(path, "r+") as f:
        value = f.attrs[attr]
        f.attrs[attr] = edit(value.decode() if isinstance(value, bytes) else str(value))
    with pytest.raises(DatasetError, match=needle) as exc:
        read_dataset(path)
    assert len(str(exc.value).splitlines()) == 1
    assert cli.main(["dataset-info", str(path)]) == 2


def test_datasets_without_attribute_hashes_still_read(written, tmp_path):
    path = _copy(written, tmp_path / "old.h5")
    with h5py.File(path, "r+") as f:
        del f.attrs["attr_checksums"]
    assert read_dataset(path).attrs["tier"] == "mixed"


def test_truncated_file(written, tmp_path):
    path = _copy(written, tmp_path / "t.h5")
    with open(path, "r+b") as f:
        f.truncate(path.stat().st_size // 2)
    with pytest.raises(DatasetError, match="truncated or corrupt") as exc:
        read_dataset(path)
    assert len(str(exc.value).splitlines()) == 1


def test_not_an_hdf5_file(tmp_path):
    path = tmp_path / "junk.h5"
    path.write_text("this is not HDF5\n" * 50)
    with pytest.raises(DatasetError, match="truncated or corrupt"):
        read_dataset(path)


def test_file_without_a_field(written, tmp_path):
    path = _copy(written, tmp_path / "k.h5")
    with h5py.File(path, "r+") as f:
        del f["kl"]
    with pytest.raises(DatasetError, match="truncated or corrupt"):
        read_dataset(path)


# ------------------------------------------------------------------------ determinism
def test_same_seed_same_dataset_and_checksum(short, written, tmp_path):
    cfg, a, ep, attrs = short
    _, a2, ep2, attrs2 = _collect(SHORT)
    for name in TRANSITION_FIELDS:
        np.testing.assert_array_equal(a2[name], a[name], err_msg=name)
    for name in EPISODE_FIELDS:
        np.testing.assert_array_equal(ep2[name], ep[name], err_msg=name)
    again = write_dataset(tmp_path / "again.h5", a2, ep2, attrs2, fit_normalisers(a2))
    with h5py.File(written) as f1, h5py.File(again) as f2:
        assert f1.attrs["checksum"] == f2.attrs["checksum"]
    _, a3, ep3, attrs3 = _collect(SHORT, seed=1)
    assert not np.array_equal(a3["observations"], a["observations"])
    other = write_dataset(tmp_path / "other.h5", a3, ep3, attrs3)
    with h5py.File(written) as f1, h5py.File(other) as f3:
        assert f1.attrs["checksum"] != f3.attrs["checksum"]


# --------------------------------------------------------------------------- samplers
def _tiny_dataset():
    """Two episodes (lengths 3 and 5), M = 2 hunters, obs_dim = 3; values encode their index."""
    lengths = np.array([3, 5], dtype=np.int64)
    starts = np.array([0, 3], dtype=np.int64)
    N, M, D = 8, 2, 3
    n, m, d = np.meshgrid(np.arange(N), np.arange(M), np.arange(D), indexing="ij")
    obs = (100.0 * n + 10.0 * m + d).astype(np.float32)
    next_obs = obs + 1000.0
    actions = (np.arange(N * M * 2, dtype=np.float32).reshape(N, M, 2) + 1) / 100.0
    r = np.array([1, 2, 3, 4, 0, 2, 0, 8], dtype=np.float32)
    terminations = np.zeros(N, bool)
    terminations[2] = True            # episode 0 captured, episode 1 truncated
    truncations = np.zeros(N, bool)
    truncations[7] = True
    arrays = {"observations": obs, "next_observations": next_obs, "actions": actions,
              "rewards": np.repeat(r[:, None], M, 1), "terminations": terminations,
              "truncations": truncations, "states": np.arange(N * 4, dtype=np.float32).reshape(N, 4),
              "next_states": np.arange(N * 4, dtype=np.float32).reshape(N, 4) + 0.5,
              "timesteps": np.array([0, 1, 2, 0, 1, 2, 3, 4], dtype=np.int32),
              "episode_ids": np.array([0, 0, 0, 1, 1, 1, 1, 1], dtype=np.int32)}
    episodes = {"starts": starts, "lengths": lengths, "policy": np.zeros(2, np.int32),
                "success": np.array([True, False]), "returns": np.array([6.0, 14.0], np.float32)}
    return Dataset(arrays, episodes, {"tier": "hand"})


# R_t = r_t + 0.5 R_{t+1} per episode:
#   episode 0, r = [1, 2, 3]:        R = [1 + 1 + 0.75, 2 + 1.5, 3]        = [2.75, 3.5, 3]
#   episode 1, r = [4, 0, 2, 0, 8]:  R4 = 8, R3 = 4, R2 = 2 + 2 = 4, R1 = 2, R0 = 4 + 1 = 5
HAND_RTG = np.array([2.75, 3.5, 3.0, 5.0, 2.0, 4.0, 4.0, 8.0])


def test_returns_to_go_by_hand():
    ds = _tiny_dataset()
    got = returns_to_go(ds["rewards"][:, 0], ds.episodes["starts"], ds.episodes["lengths"], 0.5)
    np.testing.assert_allclose(got, HAND_RTG, rtol=0, atol=1e-12)
    undiscounted = returns_to_go(ds["rewards"][:, 0], ds.episodes["starts"], ds.episodes["lengths"], 1.0)
    np.testing.assert_allclose(undiscounted, [6, 5, 3, 14, 10, 10, 8, 8])
    np.testing.assert_allclose(undiscounted[ds.episodes["starts"]], ds.episodes["returns"])


def _expected_window(ds, t, H):
    """Window t .. t+H-1 built by hand: observations, actions, mask."""
    ep = int(ds["episode_ids"][t])
    end = int(ds.episodes["starts"][ep] + ds.episodes["lengths"][ep])
    obs, act, mask = [], [], []
    for k in range(t, t + H):
        inside = k < end
        obs.append(ds["observations"][k] if inside else ds["next_observations"][end - 1])
        act.append(ds["actions"][k] if inside else np.zeros_like(ds["actions"][0]))
        mask.append(1.0 if inside else 0.0)
    return np.array(obs), np.array(act), np.array(mask, dtype=np.float32)


def test_trajectory_windows_pad_and_condition():
    ds = _tiny_dataset()
    tw = TrajectoryWindows(ds, horizon=4, gamma=0.5, return_scale=10.0)
    assert len(tw) == 8
    np.testing.assert_allclose(tw.returns, HAND_RTG / 10.0, rtol=1e-6)
    np.testing.assert_allclose(tw.returns[[0, 2, 3]], [0.275, 0.3, 0.5], rtol=1e-6)
    # The window from the last step of episode 0 (t = 2): one real step, then padding with
    # episode 0's final next_observation and zero actions.
    idx = tw.window_starts[2] + np.arange(4)
    np.testing.assert_array_equal(tw.mask[idx], [1, 0, 0, 0])
    np.testing.assert_array_equal(tw.obs[idx[0]], ds["observations"][2])
    for k in idx[1:]:
        np.testing.assert_array_equal(tw.obs[k], ds["next_observations"][2])
        np.testing.assert_array_equal(tw.actions[k], 0.0)
    # Episode 1's window from t = 2 (transition 5) runs 2 steps past its end.
    idx = tw.window_starts[5] + np.arange(4)
    np.testing.assert_array_equal(tw.mask[idx], [1, 1, 1, 0])
    np.testing.assert_array_equal(tw.obs[idx[3]], ds["next_observations"][7])
    for t in range(8):
        obs, act, mask = _expected_window(ds, t, 4)
        idx = tw.window_starts[t] + np.arange(4)
        np.testing.assert_array_equal(tw.obs[idx], obs)
        np.testing.assert_array_equal(tw.actions[idx], act)
        np.testing.assert_array_equal(tw.mask[idx], mask)


def test_trajectory_windows_sample():
    ds = _tiny_dataset()
    tw = TrajectoryWindows(ds, horizon=4, gamma=0.5, return_scale=10.0)
    batch = tw.sample(64, np.random.default_rng(0))
    assert batch["observations"].shape == (64, 4, 2, 3)
    assert batch["actions"].shape == (64, 4, 2, 2)
    assert batch["mask"].shape == (64, 4) and batch["returns"].shape == (64, 1)
    assert batch["timesteps"].shape == (64,)
    assert batch["observations"].dtype == np.float32 and batch["returns"].dtype == np.float32
    # The first observation of a window encodes its start transition (100 * n).
    starts = (batch["observations"][:, 0, 0, 0] // 100).astype(int)
    assert set(starts.tolist()) == set(range(8))  # every start drawn at least once
    for b, t in enumerate(starts):
        obs, act, mask = _expected_window(ds, t, 4)
        np.testing.assert_array_equal(batch["observations"][b], obs)
        np.testing.assert_array_equal(batch["actions"][b], act)
        np.testing.assert_array_equal(batch["mask"][b], mask)
        assert batch["returns"][b, 0] == pytest.approx(HAND_RTG[t] / 10.0, rel=1e-6)
        assert batch["timesteps"][b] == ds["timesteps"][t]
    again = tw.sample(64, np.random.default_rng(0))
    for key, value in batch.items():
        np.testing.assert_array_equal(again[key], value)


def test_trajectory_windows_on_collected_data(short):
    _, a, ep, attrs = short
    tw = TrajectoryWindows(Dataset(a, ep, attrs), horizon=10)
    assert len(tw) == len(a["actions"])
    batch = tw.sample(5, np.random.default_rng(1))
    M, D = a["observations"].shape[1:]
    assert batch["observations"].shape == (5, 10, M, D) and batch["actions"].shape == (5, 10, M, 2)
    # A window's mask is ones then zeros.
    assert np.all(np.diff(batch["mask"], axis=1) <= 0)


def test_transitions_sample():
    ds = _tiny_dataset()
    tr = Transitions(ds)
    assert len(tr) == 8
    np.testing.assert_array_equal(tr.dones, ds["terminations"].astype(np.float32))
    batch = tr.sample(32, np.random.default_rng(0))
    assert batch["observations"].shape == (32, 2, 3) and batch["next_observations"].shape == (32, 2, 3)
    assert batch["actions"].shape == (32, 2, 2) and batch["rewards"].shape == (32, 2)
    assert batch["dones"].shape == (32,) and batch["dones"].dtype == np.float32
    assert batch["states"].shape == (32, 4) and batch["next_states"].shape == (32, 4)
    n = (batch["observations"][:, 0, 0] // 100).astype(int)
    np.testing.assert_array_equal(batch["next_observations"], ds["next_observations"][n])
    np.testing.assert_array_equal(batch["actions"], ds["actions"][n])
    np.testing.assert_array_equal(batch["rewards"], ds["rewards"][n])
    np.testing.assert_array_equal(batch["states"], ds["states"][n])
    # done is the termination only: the truncated last step of episode 1 bootstraps.
    np.testing.assert_array_equal(batch["dones"], (n == 2).astype(np.float32))


def test_normaliser_maps_range_and_inverts():
    x = np.array([[0.0, -5.0, 3.0], [10.0, 5.0, 3.0], [2.5, 0.0, 3.0]], dtype=np.float32)
    stats = {"min": x.min(0), "max": x.max(0)}
    norm = Normaliser(stats)
    with np.errstate(all="raise"):
        y = norm.normalise(x)
    np.testing.assert_allclose(y[0, :2], [-1.0, -1.0])
    np.testing.assert_allclose(y[1, :2], [1.0, 1.0])
    np.testing.assert_allclose(y[2, :2], [-0.5, 0.0])
    assert np.all(np.isfinite(y)) and np.all(y[:, 2] == -1.0)  # a constant feature maps to -1
    np.testing.assert_allclose(norm.unnormalise(y), x, atol=1e-5)


def test_normaliser_from_saved_stats(written):
    ds = read_dataset(written)
    norm = Normaliser(ds.attrs["normalisers"]["observations"])
    y = norm.normalise(ds["observations"])
    assert np.all(np.isfinite(y))
    assert y.min() >= -1.0 - 1e-5 and y.max() <= 1.0 + 1e-5
    np.testing.assert_allclose(norm.unnormalise(y), ds["observations"], atol=1e-4)


# --------------------------------------------------------------------------- the card
CARD_KEYS = {"file", "tier", "env_id", "target_policy", "seed", "seed_scheme", "episodes", "transitions",
             "success_rate", "return_mean", "return_p10_p50_p90", "steps_to_capture_mean", "violation_rate",
             "violation_rate_after_first_covert", "first_covert_step_median", "detection_rate",
             "collisions_per_episode", "action_coverage", "per_policy"}


def test_dataset_card(capturing, tmp_path):
    cfg, a, ep, attrs = capturing
    path = write_dataset(tmp_path / "cap.h5", a, ep, attrs, fit_normalisers(a))
    ds = read_dataset(path)
    card = dataset_card(ds)
    assert set(card) == CARD_KEYS
    assert card["file"] == str(path) and card["tier"] == "mixed" and card["env_id"] == ENV_ID
    assert card["episodes"] == 8 and card["transitions"] == len(a["actions"])
    assert card["success_rate"] == pytest.approx(ep["success"].mean())
    assert 0 < card["success_rate"] < 1
    assert card["steps_to_capture_mean"] == pytest.approx(ep["lengths"][ep["success"]].mean())
    assert card["return_mean"] == pytest.approx(float(ep["returns"].mean()))
    p10, p50, p90 = card["return_p10_p50_p90"]
    assert p10 <= p50 <= p90
    assert sum(s["episodes"] for s in card["per_policy"].values()) == ds.num_episodes
    assert list(card["per_policy"]) == attrs["policies"]
    for rate in ("violation_rate", "violation_rate_after_first_covert", "detection_rate",
                 "action_coverage"):
        assert 0.0 <= card[rate] <= 1.0, rate
    json.dumps(card)  # serialisable as it is
    text = format_card(card)
    assert text.startswith(f"# Dataset card: {path}") and "per behaviour policy" in text


def test_dataset_card_of_an_in_memory_dataset(short):
    _, a, ep, attrs = short
    card = dataset_card(Dataset(a, ep, attrs))
    assert list(card["per_policy"]) == attrs["policies"]


# ---------------------------------------------------------------------------- the CLI
def _collect_argv(out):
    return ["collect", "--tier", "expert", "--episodes", "2", "--seed", "0", "--out", str(out),
            "--target", "scripted", "--quiet", "--set", "world.max_steps=30"]


def test_cli_collect_and_dataset_info(tmp_path, capsys):
    out = tmp_path / "e.h5"
    assert cli.main(_collect_argv(out)) == 0
    printed = capsys.readouterr()
    assert "# Dataset card" in printed.out and "wrote" in printed.out
    assert out.is_file() and not list(tmp_path.glob("*.partial"))
    card = json.loads((tmp_path / "e.card.json").read_text())
    assert card["episodes"] == 2 and card["tier"] == "expert" and card["target_policy"] == "scripted"
    md = (tmp_path / "e.card.md").read_text()
    assert md.startswith("# Dataset card")
    ds = read_dataset(out)
    assert ds.config.world.max_steps == 30 and ds.num_episodes == 2
    assert float(ds.attrs["collection_wall_time_s"]) >= 0.0

    # Again without --overwrite: refused in one line, the file untouched.
    before, stat = out.read_bytes(), out.stat()
    assert cli.main(_collect_argv(out)) == 2
    captured = capsys.readouterr()
    lines = captured.err.strip().splitlines()
    assert len(lines) == 1 and lines[0].startswith("covert-hunt: error:") and "--overwrite" in lines[0]
    assert "Traceback" not in captured.err
    assert out.read_bytes() == before and out.stat().st_mtime_ns == stat.st_mtime_ns

    assert cli.main(["dataset-info", str(out)]) == 0
    info = capsys.readouterr().out
    assert info == md
    assert "- episodes: 2" in info and "- tier: expert" in info


def test_cli_collect_overwrite(tmp_path, capsys):
    out = tmp_path / "e.h5"
    out.write_bytes(b"old")
    assert cli.main([*_collect_argv(out), "--overwrite"]) == 0
    capsys.readouterr()
    assert read_dataset(out).num_episodes == 2


def test_cli_dataset_info_missing_file(tmp_path, capsys):
    assert cli.main(["dataset-info", str(tmp_path / "missing.h5")]) == 2
    captured = capsys.readouterr()
    lines = captured.err.strip().splitlines()
    assert len(lines) == 1 and lines[0].startswith("covert-hunt: error:") and "not found" in lines[0]
    assert captured.out == ""
    assert not os.listdir(tmp_path)


def test_cli_dataset_info_corrupt_file(tmp_path, capsys):
    bad = tmp_path / "bad.h5"
    bad.write_text("nope")
    assert cli.main(["dataset-info", str(bad)]) == 2
    lines = capsys.readouterr().err.strip().splitlines()
    assert len(lines) == 1 and "truncated or corrupt" in lines[0]


def test_dataset_info_in_a_read_only_folder_prints_the_card(written, capsys, monkeypatch):
    """Root writes anywhere, so the read-only folder is the write that fails."""
    def refuse(path, card):
        raise PermissionError(13, "Permission denied", str(path))

    monkeypatch.setattr(cli.commands, "_write_card", refuse)
    assert cli.main(["dataset-info", str(written)]) == 0
    printed = capsys.readouterr()
    assert "# Dataset card" in printed.out and "not saved" in printed.err and "Permission denied" in printed.err


def test_ctrl_c_during_the_hdf5_write_is_raised_and_leaves_no_file(short, tmp_path, monkeypatch):
    import signal

    from covert_hunt.data import schema

    _, a, ep, attrs = short
    hashes = schema._attr_hashes

    def interrupted(values):  # runs inside the write, while h5py holds the file
        os.kill(os.getpid(), signal.SIGINT)
        return hashes(values)

    monkeypatch.setattr(schema, "_attr_hashes", interrupted)
    before = signal.signal(signal.SIGINT, signal.default_int_handler)  # as in a terminal (CI may ignore it)
    try:
        with pytest.raises(KeyboardInterrupt):
            write_dataset(tmp_path / "i.h5", a, ep, attrs)
        assert signal.getsignal(signal.SIGINT) is signal.default_int_handler  # restored
    finally:
        signal.signal(signal.SIGINT, before)
    assert list(tmp_path.iterdir()) == []
