"""Egocentric features and the planners' frame: invariances and hand-computed values."""

import numpy as np
import pytest
import torch

from covert_hunt.config import EnvConfig
from covert_hunt.learn.features import (
    PLAN_UNIT,
    UNIT,
    EgoFeatures,
    TargetTracker,
    hide_teammates,
    plan_origin,
    plan_state,
    target_estimates,
    teammate_observations,
    to_plan_frame,
)
from covert_hunt.physics import covert
from covert_hunt.policies import make_hunter_policy, make_target_policy
from covert_hunt.policies.base import cap_norm
from covert_hunt.world import HuntWorld
from covert_hunt.world.scenario import hunter_layout, normalise_position

CFG = EnvConfig().override(["world.num_hunters=3", "world.num_obstacles=2"])
A = CFG.world.arena_size
LAY = hunter_layout(3, 2)


def scene(hunters, target, obstacles, sensed=True, time=0.25):
    """Hand-built observations (3, obs_dim) of three hunters [m], a target [m], obstacles [x, y, r m]."""
    obs = np.zeros((3, LAY.dim), np.float32)
    hunters, target, obstacles = map(np.asarray, (hunters, target, obstacles))
    for i in range(3):
        obs[i, LAY["velocity"]] = [0.5, -0.25]
        obs[i, LAY["heading"]] = [1.0, 0.0]
        obs[i, LAY["position"]] = normalise_position(hunters[i], A)
        obs[i, LAY["time"]] = time
        obs[i, LAY["obstacles"]] = np.concatenate([np.r_[normalise_position(o[:2], A), 2 * o[2] / A]
                                                   for o in obstacles])
        obs[i, LAY["others"]] = normalise_position(np.delete(hunters, i, 0), A).reshape(-1)
        obs[i, LAY["target"]] = np.r_[normalise_position(target, A), 1.0] if sensed else 0.0
        obs[i, LAY["agent_id"]] = np.eye(3)[i]
    return obs


HUNTERS = [[400.0, 500.0], [550.0, 520.0], [480.0, 380.0]]
OBST = [[300.0, 300.0, 40.0], [900.0, 700.0, 25.0]]


def track(*frames):
    """The tracker's estimate after the hand-built frames, in order."""
    tracker = TargetTracker(CFG)
    tracker.reset(1)
    for f in frames:
        est = tracker.update(f[None])
    return est


def test_features_of_a_hand_built_scene():
    enc = EgoFeatures(CFG)
    now = scene(HUNTERS, [460.0, 470.0], OBST)
    before = scene(HUNTERS, [457.0, 466.0], OBST)
    f = enc(now[None], track(before, now))[0]
    assert f.shape == (3, enc.dim)
    h1 = f[1]
    np.testing.assert_allclose(enc.take(h1, "velocity"), [0.5, -0.25])
    np.testing.assert_allclose(enc.take(h1, "walls"), np.array([550, 650, 520, 680]) / UNIT, rtol=1e-5)
    np.testing.assert_allclose(enc.take(h1, "target"), np.array([-90.0, -50.0]) / UNIT, atol=1e-4)
    np.testing.assert_allclose(enc.take(h1, "sensed"), [1.0])
    # 3 m east, 4 m north in one 20 s decision: 0.3 x (0.15, 0.2) m/s, capped at V_2 = 0.2 m/s
    np.testing.assert_allclose(enc.take(h1, "target_velocity"), np.array([0.045, 0.06]) / 0.2, atol=1e-4)
    np.testing.assert_allclose(enc.take(h1, "velocity_known"), [1.0])
    np.testing.assert_allclose(enc.take(h1, "teammates"), np.array([-150, -20, -70, -140]) / UNIT, atol=1e-4)
    np.testing.assert_allclose(enc.take(h1, "obstacles"),
                               np.array([-250, -220, 40, 350, 180, 25]) / UNIT, atol=1e-4)
    np.testing.assert_allclose(enc.take(h1, "agent_id"), [0, 1, 0])
    np.testing.assert_allclose(enc.take(h1, "time"), [0.25])


def test_covert_features_of_a_hand_built_formation():
    """Jammer 30 m from the target, transmitters at 200 and 150 m: MODEL.md's geometry puts the
    covert radius for a 30-m jammer at 93 m and the jammer distance a 150-m transmitter allows
    at 50 m."""
    enc = EgoFeatures(CFG, covert=True)
    target = np.array([500.0, 500.0])
    hunters = [target + [30.0, 0.0], target + [0.0, 200.0], target + [-150.0, 0.0]]
    obs = scene(hunters, target, OBST)
    f = enc(obs[None], np.zeros((1, 3, 3)))[0]
    beta = covert.snr_at_target(np.array([200.0, 150.0]), 30.0, f_khz=25.0, spreading=1.5,
                                bandwidth_hz=5000.0, shipping=0.5, wind_mps=0.0, tx_power_w=0.1,
                                jammer_power_w=0.2)
    D = covert.kl_divergence(beta, 1).sum()
    np.testing.assert_allclose(enc.take(f, "covert_margin")[:, 0], np.log(D / 0.0032) / 4, rtol=1e-4)
    assert D < 0.0032                                      # this formation is covert
    slack = enc.take(f, "covert_slack")[:, 0] * UNIT
    np.testing.assert_allclose(slack, [50 - 30, 200 - 93, 150 - 93], atol=2.0)
    unsensed = enc(scene(hunters, target, OBST, sensed=False)[None], np.zeros((1, 3, 3)))[0]
    assert not enc.take(unsensed, "covert_margin").any() and not enc.take(unsensed, "covert_slack").any()
    assert enc.dim == EgoFeatures(CFG).dim + 2


def test_unsensed_target_and_first_decision_give_no_motion():
    enc = EgoFeatures(CFG)
    blind = scene(HUNTERS, [0.0, 0.0], OBST, sensed=False)
    f = enc(blind[None], track(blind))[0]
    assert np.all(enc.take(f, "target") == 0) and np.all(enc.take(f, "sensed") == 0)
    seen = scene(HUNTERS, [460.0, 470.0], OBST)
    f = enc(seen[None], track(blind, seen))[0]        # sensed now, not before: no measured motion
    assert np.all(enc.take(f, "target_velocity") == 0) and np.all(enc.take(f, "velocity_known") == 0)


@pytest.mark.parametrize("shift", [(130.0, -70.0), (-210.0, 260.0)])
def test_translating_the_scene_changes_no_relative_feature(shift):
    enc = EgoFeatures(CFG, covert=True)
    d = np.asarray(shift)
    moved = lambda pts: (np.asarray(pts) + d).tolist()  # noqa: E731
    obst2 = [[x + d[0], y + d[1], r] for x, y, r in OBST]
    a0, a1 = scene(HUNTERS, [457, 466], OBST), scene(HUNTERS, [460, 470], OBST)
    b0, b1 = scene(moved(HUNTERS), moved([457, 466]), obst2), scene(moved(HUNTERS), moved([460, 470]), obst2)
    a, b = enc(a1[None], track(a0, a1)), enc(b1[None], track(b0, b1))
    for name in enc.names:
        if name != "walls":
            np.testing.assert_allclose(enc.take(a, name), enc.take(b, name), atol=2e-4, err_msg=name)
    np.testing.assert_allclose(enc.take(b, "walls")[..., 0] - enc.take(a, "walls")[..., 0], d[0] / UNIT, atol=1e-4)


def test_teammate_observations_equal_the_teammates_own_but_velocity():
    world = HuntWorld(EnvConfig(), 4)
    world.reset(seed=3)
    obs = world.hunter_observations()
    enc = EgoFeatures(world.cfg)
    M = world.cfg.world.num_hunters
    est = np.zeros(obs.shape[:-1] + (3,))
    truth = enc(obs, est)
    for i in range(M):
        rebuilt = teammate_observations(obs[:, i], world.hunter_layout, i, M)
        view = enc(rebuilt, est[:, i:i + 1].repeat(M, 1))
        hidden = hide_teammates(torch.as_tensor(truth), torch.full((4,), i)).numpy()
        np.testing.assert_allclose(view, hidden, atol=1e-5)
        np.testing.assert_array_equal(rebuilt[:, i], obs[:, i])


def test_dataset_estimates_equal_the_trackers_and_the_experts_filter():
    """target_estimates along a dataset's episodes = TargetTracker while acting = the velocity the
    scripted hunters act on (one filter, three users)."""
    cfg = EnvConfig().override(["world.max_steps=40"])
    world = HuntWorld(cfg, 3)
    world.reset(seed=5)
    expert, target = make_hunter_policy("covert", cfg), make_target_policy("scripted", cfg)
    expert.reset(3)
    target.reset(3)
    tracker = TargetTracker(cfg)
    tracker.reset(3)
    seen, live, nexts = [], [], []
    for _ in range(12):
        obs = world.hunter_observations()
        seen.append(obs)
        live.append(tracker.update(obs))
        act = expert.act(obs)
        np.testing.assert_allclose(live[-1][:, 0, :2], cap_norm(expert._vel, cfg.world.target_max_speed), atol=1e-12)
        world.step(act, target.act(world.target_observation()))
        nexts.append(world.hunter_observations())
    obs = np.stack(seen, 1).reshape(-1, *seen[0].shape[1:])                # episode-major rows
    nxt = np.stack(nexts, 1).reshape(obs.shape)
    est, est_next = target_estimates(obs, np.arange(3) * 12, np.full(3, 12), cfg, nxt)
    np.testing.assert_allclose(est, np.stack(live, 1).reshape(est.shape), atol=1e-6)
    np.testing.assert_allclose(est_next.reshape(3, 12, 3, 3)[:, :-1], est.reshape(3, 12, 3, 3)[:, 1:], atol=1e-6)
    tracker.reset(3, np.array([True, False, False]))
    assert np.all(tracker.update(seen[0])[0, :, 2] == 0)                     # episode 0 forgot its estimate


def test_plan_frame_is_displacement_and_translation_free():
    obs = scene(HUNTERS, [460.0, 470.0], OBST)[None]
    x = torch.as_tensor(plan_state(obs, LAY, A))                                  # (1, 3, 9) metres
    origin = plan_origin(x)
    np.testing.assert_allclose(origin[0, 1], [550.0, 520.0, 460.0, 470.0], atol=1e-3)  # own, target
    np.testing.assert_allclose(to_plan_frame(x, origin, "displacement")[..., 4:8], 0.0, atol=1e-6)  # not moved
    later = torch.as_tensor(plan_state(scene((np.asarray(HUNTERS) + [30, -60]).tolist(), [463.0, 474.0],
                                             OBST)[None], LAY, A))
    f = to_plan_frame(later, origin, "displacement")
    np.testing.assert_allclose(f[0, 1, 4:6], np.array([30.0, -60.0]) / PLAN_UNIT, atol=1e-5)
    np.testing.assert_allclose(f[0, 1, 6:8], np.array([3.0, 4.0]) / PLAN_UNIT, atol=1e-5)
    shift = [100.0, -50.0]
    moved = lambda pts: (np.asarray(pts) + shift).tolist()  # noqa: E731
    y0 = torch.as_tensor(plan_state(scene(moved(HUNTERS), moved([460.0, 470.0]), OBST)[None], LAY, A))
    y1 = torch.as_tensor(plan_state(scene(moved(np.asarray(HUNTERS) + [30, -60]), moved([463.0, 474.0]),
                                          OBST)[None], LAY, A))
    np.testing.assert_allclose(to_plan_frame(y1, plan_origin(y0), "displacement"), f, atol=1e-5)
    blind = torch.as_tensor(plan_state(scene(HUNTERS, [0, 0], OBST, sensed=False)[None], LAY, A))
    np.testing.assert_allclose(to_plan_frame(blind, plan_origin(blind), "displacement")[..., 6:8], 0.0, atol=1e-6)


def test_target_frame_is_the_formation_around_the_target():
    x = torch.as_tensor(plan_state(scene(HUNTERS, [460.0, 470.0], OBST)[None], LAY, A))
    f = to_plan_frame(x, plan_origin(x), "target")
    np.testing.assert_allclose(f[0, 1, 4:6], np.array([90.0, 50.0]) / PLAN_UNIT, atol=1e-5)
    later = torch.as_tensor(plan_state(scene((np.asarray(HUNTERS) + 10).tolist(), [470.0, 480.0], OBST)[None],
                                       LAY, A))
    g = to_plan_frame(later, plan_origin(x), "target")     # everyone moved together: same pattern
    np.testing.assert_allclose(g[..., 4:6], f[..., 4:6], atol=1e-5)
    np.testing.assert_allclose(g[0, 0, 6:8], np.array([10.0, 10.0]) / PLAN_UNIT, atol=1e-5)


def test_relative_frame_is_the_change_of_the_formation_since_the_plan_began():
    x = torch.as_tensor(plan_state(scene(HUNTERS, [460.0, 470.0], OBST)[None], LAY, A))
    origin = plan_origin(x)
    np.testing.assert_allclose(to_plan_frame(x, origin, "relative")[..., 4:8], 0.0, atol=1e-6)  # starts at 0
    # the hunters close in by (5, -3) m on the target while everyone drifts together by 40 m
    drift = np.array([40.0, 40.0])
    later = torch.as_tensor(plan_state(scene((np.asarray(HUNTERS) + drift + [5.0, -3.0]).tolist(),
                                             (np.array([460.0, 470.0]) + drift).tolist(), OBST)[None], LAY, A))
    f = to_plan_frame(later, origin, "relative")
    np.testing.assert_allclose(f[..., 4:6], np.broadcast_to(np.array([5.0, -3.0]) / PLAN_UNIT, (1, 3, 2)), atol=1e-5)
    np.testing.assert_allclose(f[0, 0, 6:8], drift / PLAN_UNIT, atol=1e-5)  # the target's own displacement
