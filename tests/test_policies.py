"""Scripted controllers: action contract, behaviour floors, and the evaluation metrics.

Floors measured on this code (seed 0; see the report in the PR/issue): covert vs scripted
evader, 16 episodes x 500 decisions: success 0.875, violation rate after the first covert step
0.068, whole-episode violation rate 0.32, first covert step median 85.5, never-covert 0.
Greedy vs stationary / scripted, 8 x 500: 8/8 captured each. The floors below leave margin.
"""

import numpy as np
import pytest

from covert_hunt.config import ConfigError, EnvConfig
from covert_hunt.evaluation import rollout, summarise
from covert_hunt.evaluation.rollout import first_covert_step
from covert_hunt.policies import HUNTER_POLICIES, make_hunter_policy, make_target_policy
from covert_hunt.policies.scripted_hunters import CovertEncirclement
from covert_hunt.world import HuntWorld


@pytest.mark.parametrize("hunter_name", sorted(HUNTER_POLICIES))
@pytest.mark.parametrize("target_name", ["scripted", "stationary"])  # (ddpg needs trained weights)
@pytest.mark.parametrize("sensing", [800.0, 10.0])  # target shared / never sensed (search mode)
def test_actions_shape_and_range(hunter_name, target_name, sensing):
    cfg = EnvConfig().override([f"world.sensing_radius={sensing}", "world.num_hunters=4",
                                "world.num_obstacles=5"])
    B = 3
    world = HuntWorld(cfg, batch_size=B)
    world.reset(seed=1)
    hunters, target = make_hunter_policy(hunter_name, cfg), make_target_policy(target_name, cfg)
    hunters.reset(B)
    target.reset(B)
    for _ in range(15):
        ha = np.asarray(hunters.act(world.hunter_observations()))
        ta = np.asarray(target.act(world.target_observation()))
        assert ha.shape == (B, 4, 2) and ta.shape == (B, 2)
        for a in (ha, ta):
            assert np.all(np.isfinite(a)) and np.all(np.abs(a) <= 1.0 + 1e-12)
        world.step(ha, ta)


def test_unknown_policy_names():
    with pytest.raises(ConfigError, match="unknown hunter policy"):
        make_hunter_policy("telepathic", EnvConfig())
    with pytest.raises(ConfigError, match="unknown target policy"):
        make_target_policy("teleporting", EnvConfig())


def test_random_hunters_are_seeded():
    cfg = EnvConfig()
    obs = np.zeros((2, 3, 29), dtype=np.float32)
    a = make_hunter_policy("random", cfg, seed=4).act(obs)
    b = make_hunter_policy("random", cfg, seed=4).act(obs)
    c = make_hunter_policy("random", cfg, seed=5).act(obs)
    np.testing.assert_array_equal(a, b)
    assert not np.array_equal(a, c)


def test_stationary_target_holds_still():
    cfg = EnvConfig()
    world = HuntWorld(cfg, batch_size=2)
    world.reset(seed=0)
    start = world.target_position().copy()
    target = make_target_policy("stationary", cfg)
    for _ in range(10):
        world.step(np.zeros((2, 3, 2)), target.act(world.target_observation()))
    # It commands zero speed at heading 0; turning in place from a random heading makes it sway
    # by centimetres (the sway-yaw added-mass coupling), nothing more.
    np.testing.assert_allclose(world.target_position(), start, atol=0.5)
    np.testing.assert_allclose(world.vehicles[:, -1, 3:5], 0.0, atol=1e-3)


def test_covert_radius_table_matches_model():
    # With no safety margin the controller's table is MODEL.md's minimum transmitter distance.
    table = CovertEncirclement(EnvConfig(), margin=1.0)
    radius = table.min_transmitter_radius(np.array([30.0, 50.0, 100.0, 300.0]))
    np.testing.assert_allclose(radius, [93.0, 149.0, 277.0, 684.0], rtol=0.01)
    # The default margin (0.8 of the bound) asks for more distance.
    assert np.all(CovertEncirclement(EnvConfig()).min_transmitter_radius(np.array([50.0, 100.0])) >
                  table.min_transmitter_radius(np.array([50.0, 100.0])))


def _end_positions(ro):
    return ro.positions[ro.lengths, np.arange(ro.lengths.size)]


def test_covert_jammer_closes_in_before_transmitters():
    cfg = EnvConfig().override(["world.max_steps=300"])
    ro = rollout(cfg, make_hunter_policy("covert", cfg), make_target_policy("stationary", cfg),
                 episodes=8, seed=0)
    end = _end_positions(ro)
    d = np.linalg.norm(end[:, :-1] - end[:, -1:], axis=-1)  # (B, M)
    med = np.median(d, axis=0)
    assert med[0] < med[1:].min()
    # Measured: jammer ~20 m (its standoff), transmitters ~65-70 m.
    assert med[0] < 40.0
    assert np.mean(d[:, 0] < d[:, 1:].min(axis=1)) >= 0.75


@pytest.mark.parametrize("target_name", ["stationary", "scripted"])
def test_greedy_captures_most_episodes(target_name):
    cfg = EnvConfig()
    ro = rollout(cfg, make_hunter_policy("greedy", cfg), make_target_policy(target_name, cfg),
                 episodes=8, seed=0)
    assert ro.captured.sum() >= 6  # measured 8/8
    m = summarise(ro)
    # Greedy ignores covertness: it rushes in with the transmitters beside the jammer.
    assert m["violation_rate"] > 0.5


@pytest.fixture(scope="module")
def covert_vs_evader():
    cfg = EnvConfig()
    ro = rollout(cfg, make_hunter_policy("covert", cfg), make_target_policy("scripted", cfg),
                 episodes=16, seed=0)
    return ro, summarise(ro)


def test_covert_controller_floors(covert_vs_evader):
    _, m = covert_vs_evader
    assert m["episodes"] == 16
    assert m["success_rate"] >= 0.6                       # measured 0.875
    assert m["violation_rate_after_first_covert"] <= 0.15  # measured 0.068
    assert m["never_covert_fraction"] <= 0.1               # measured 0.0
    # The co-located start cannot be covert, so the formation phase always costs something.
    assert m["first_covert_step_median"] > 0
    assert m["violation_rate"] > m["violation_rate_after_first_covert"]


def test_rollout_records_and_summary_are_consistent(covert_vs_evader):
    ro, m = covert_vs_evader
    T, B = ro.kl.shape
    assert ro.positions.shape == (T + 1, B, 4, 2)
    assert T == ro.lengths.max() and np.all(ro.lengths <= 500)
    np.testing.assert_array_equal(ro.active.sum(axis=0), ro.lengths)
    assert np.all(ro.lengths[~ro.captured] == 500)  # escaped episodes ran to the horizon
    # Inactive steps record nothing.
    assert np.all(ro.kl[~ro.active] == 0) and not ro.covert_ok[~ro.active].any()
    assert np.array_equal(ro.covert_ok, (ro.kl <= ro.kl_bound) & ro.active)
    first = first_covert_step(ro)
    for b in range(B):
        ok = np.flatnonzero(ro.covert_ok[:, b])
        assert first[b] == (ok[0] if ok.size else -1)
    viol = ro.active & ~ro.covert_ok
    assert m["violation_rate"] == pytest.approx(viol.sum() / ro.active.sum())
    assert m["success_rate"] == pytest.approx(ro.captured.mean())
    assert m["steps_to_capture_median"] == pytest.approx(np.median(ro.lengths[ro.captured]))
    assert m["mean_kl"] == pytest.approx(ro.kl[ro.active].mean())


def test_strict_success_needs_the_hunters_alone_round_the_target():
    """A capture that counts a wall as a blocker (hunters at 0 and +-60 degrees) is not strict;
    hunters at 0/120/240 degrees are."""
    from covert_hunt.evaluation.rollout import Rollout, strict_captures

    target = np.array([600.0, 600.0])
    ring = lambda degs: np.stack([target + 100 * np.array([np.cos(a), np.sin(a)]) for a in np.radians(degs)])  # noqa: E731
    pos = np.zeros((2, 2, 4, 2))
    pos[1, 0, :3], pos[1, 1, :3] = ring([0, 120, 240]), ring([0, 60, -60])
    pos[1, :, 3] = target
    ro = Rollout(positions=pos, kl=np.zeros((1, 2)), covert_ok=np.ones((1, 2), bool), detected=np.zeros((1, 2), bool),
                 collisions=np.zeros((1, 2, 4), bool), rewards=np.zeros((1, 2)), active=np.ones((1, 2), bool),
                 captured=np.array([True, True]), lengths=np.array([1, 1]), obstacles=np.zeros((2, 0, 3)),
                 kl_bound=0.0032, max_gap=np.radians(EnvConfig().world.encirclement_max_gap_deg))
    np.testing.assert_array_equal(strict_captures(ro), [True, False])


def test_policies_played_together_record_what_each_alone_would(cfg):
    """rollout_many: several hunter policies on the same episodes in one world, each block as its own rollout."""
    from covert_hunt.evaluation.rollout import rollout_many

    names = ("covert", "greedy", "noisy-covert")
    together = rollout_many(cfg, [make_hunter_policy(n, cfg) for n in names], make_target_policy("ddpg", cfg),
                            4, seed=2, split="validation")
    for name, ro in zip(names, together, strict=True):
        alone = rollout(cfg, make_hunter_policy(name, cfg), make_target_policy("ddpg", cfg), 4, seed=2,
                        split="validation")
        for key in ("positions", "kl", "covert_ok", "active", "collisions", "captured", "lengths", "obstacles"):
            np.testing.assert_array_equal(getattr(ro, key), getattr(alone, key), err_msg=f"{name}: {key}")
