"""The batched world: seeding, batch == single runs, contacts, observations, rules, rewards."""

import math

import numpy as np
import pytest

from conftest import random_actions
from covert_hunt.config import ConfigError, EnvConfig
from covert_hunt.physics.dynamics import PSI, PSI_REF, U_REF, U, V, X, Y
from covert_hunt.policies import make_hunter_policy, make_target_policy
from covert_hunt.policies.scripted_evader import ScriptedEvader, StationaryTarget
from covert_hunt.policies.scripted_hunters import CovertEncirclement, GreedyPursuit
from covert_hunt.world import HuntWorld, scenario
from covert_hunt.world.current import current_velocity


def _positions(world):
    return world.vehicles[..., [X, Y]]


# ------------------------------------------------------------------ seeding and batching
def test_batch_reproduces_single_episode_runs(cfg):
    batch = HuntWorld(cfg, batch_size=4)
    batch.reset(seed=7)
    hunters, target = CovertEncirclement(cfg), ScriptedEvader(cfg)
    hunters.reset(4)
    target.reset(4)
    singles = []
    for b in range(4):
        w = HuntWorld(cfg, batch_size=1)
        w.reset(seed=7, first_episode=b)
        h, t = CovertEncirclement(cfg), ScriptedEvader(cfg)  # stateful: one per world
        h.reset(1)
        t.reset(1)
        singles.append((w, h, t))
    np.testing.assert_array_equal(batch.obstacles, np.concatenate([s[0].obstacles for s in singles]))
    heard = np.zeros(4, dtype=bool)
    for _ in range(100):
        r, term, trunc, info = batch.step(hunters.act(batch.hunter_observations()),
                                          target.act(batch.target_observation()))
        for b, (w, h, t) in enumerate(singles):
            r1, term1, trunc1, info1 = w.step(h.act(w.hunter_observations()),
                                              t.act(w.target_observation()))
            np.testing.assert_allclose(w.vehicles[0], batch.vehicles[b], rtol=0, atol=1e-9)
            assert r1[0] == pytest.approx(r[b], abs=1e-9)
            assert info1.kl[0] == pytest.approx(info.kl[b], rel=1e-9, abs=1e-15)
            assert info1.detected[0] == info.detected[b]
            assert term1[0] == term[b] and trunc1[0] == trunc[b]
        heard |= info.detected
    # The hunters moved and the target detected them: the comparison is not vacuous.
    assert heard.any()
    assert np.all(np.linalg.norm(_positions(batch)[:, 0] - [500.0, 500.0], axis=-1) > 50.0)


def _run(seed, steps, cfg, batch=3, action_seed=11):
    w = HuntWorld(cfg, batch_size=batch)
    w.reset(seed=seed)
    rng = np.random.default_rng(action_seed)
    traj, rewards, detected = [w.vehicles.copy()], [], []
    for _ in range(steps):
        r, _, _, info = w.step(*random_actions(rng, batch, w.M))
        traj.append(w.vehicles.copy())
        rewards.append(r)
        detected.append(info.detected)
    return np.array(traj), np.array(rewards), np.array(detected), w


def test_same_seed_same_trajectory_over_many_steps(cfg):
    a = _run(3, 200, cfg)
    b = _run(3, 200, cfg)
    for x, y in zip(a[:3], b[:3], strict=True):
        np.testing.assert_array_equal(x, y)
    np.testing.assert_array_equal(a[3].obstacles, b[3].obstacles)


def test_different_seed_different_world(cfg):
    a, b = _run(3, 5, cfg), _run(4, 5, cfg)
    assert not np.allclose(a[0][0], b[0][0])
    assert not np.allclose(a[3].obstacles, b[3].obstacles)


def test_reset_without_seed_continues_the_stream(cfg):
    w = HuntWorld(cfg, batch_size=2)
    w.reset(seed=5)
    first = w.vehicles.copy()
    w.reset()  # second start of each episode: entropy (5, b, 1)
    second = w.vehicles.copy()
    assert not np.allclose(first, second)
    w.reset(seed=5)
    np.testing.assert_array_equal(w.vehicles, first)


# --------------------------------------------------------------------- contacts
def test_random_actions_respect_arena_obstacles_and_separation(cfg):
    w = HuntWorld(cfg, batch_size=8)
    w.reset(seed=1)
    rng = np.random.default_rng(0)
    size, r_min = cfg.world.arena_size, cfg.world.min_separation
    for _ in range(200):
        w.step(*random_actions(rng, 8, w.M))
        pos = _positions(w)
        assert np.all(np.isfinite(w.vehicles))
        assert np.all((pos >= 0.0) & (pos <= size))
        rocks = w.obstacles[:, None]
        gap = np.linalg.norm(pos[:, :, None] - rocks[..., :2], axis=-1) - rocks[..., 2]
        assert gap.min() >= -1e-6
        hp = pos[:, : w.M]
        d = np.linalg.norm(hp[:, :, None] - hp[:, None], axis=-1) + np.eye(w.M) * 1e9
        # Separation is resolved in one pass, so only check it loosely.
        assert d.min() >= 0.5 * r_min


def _hand_world(hunters, obstacles=(), target=(100.0, 100.0), sets=()):
    M = len(hunters)
    sets = [f"world.num_hunters={M}", f"world.num_obstacles={len(obstacles)}",
            "world.obstacle_clearance=0", *sets]
    if M == 2:
        sets.append("world.encirclement_max_gap_deg=200")
    w = HuntWorld(EnvConfig().override(sets), batch_size=1)
    w.reset(seed=0)
    w.vehicles[0] = 0.0
    for i, (x, y) in enumerate([*hunters, target]):
        w.vehicles[0, i, X], w.vehicles[0, i, Y] = x, y
    if obstacles:
        w.obstacles[0] = np.array(obstacles, dtype=float)
    return w


def test_single_vehicle_is_stopped_by_obstacle_and_wall():
    w = _hand_world([(500.0, 500.0), (300.0, 300.0), (300.0, 340.0)], [(560.0, 500.0, 40.0)],
                    target=(1150.0, 600.0))
    go_east = np.array([[[0.0, 1.0], [-1.0, -1.0], [-1.0, -1.0]]])
    hits = []
    for _ in range(20):
        _, _, _, info = w.step(go_east, np.array([[0.0, 1.0]]))
        hits.append(info.collisions[0].copy())
        d = np.linalg.norm(_positions(w)[0, 0] - [560.0, 500.0])
        assert d >= 40.0 - 1e-6
    hits = np.array(hits)
    assert hits[:, 0].any()           # hunter 0 touched the rock
    assert hits[:, -1].any()          # the target touched the east wall
    assert _positions(w)[0, -1, 0] == pytest.approx(1200.0)
    assert _positions(w)[0, 0, 0] == pytest.approx(520.0, abs=0.5)  # resting on the rock's face


@pytest.mark.parametrize("checks, counted", [("substep", True), ("decision", False)])
def test_a_graze_that_is_over_before_the_decision_ends_is_a_contact(checks, counted):
    """A hunter at full speed whose path cuts 5 cm into a rock for 2.8 m, all inside one 6-m
    decision: checked at every substep it touches the rock (and slides along it); checked once
    after the decision it has passed and nothing is counted."""
    w = _hand_world([(496.5, 480.05), (300.0, 300.0), (300.0, 340.0)], [(500.0, 500.0, 20.0)],
                    target=(1100.0, 1100.0), sets=[f"world.contact_checks={checks}"])
    w.vehicles[0, 0, U] = w.vehicles[0, 0, U_REF] = 0.3  # surge and its reference at V_1
    east = np.array([[[0.0, 1.0], [-1.0, -1.0], [-1.0, -1.0]]])
    *_, info = w.step(east, np.array([[0.0, -1.0]]))
    assert _positions(w)[0, 0, 0] > 501.5                             # past the rock by the end
    assert bool(info.collisions[0, 0]) is counted
    # checked at every substep, it is put back as soon as it is in (within one substep's travel)
    assert (0.0 < info.contact_depth[0, 0] <= 0.3 * 0.5) if counted else info.contact_depth[0, 0] == 0.0


def test_contacts_inside_the_integration_keep_vehicles_within_their_limits(cfg):
    """Random actions, 8 episodes x 200 decisions: nothing goes deeper into a rock or a wall than
    one substep's travel before it is put back, no two hunters come closer than r_min less two
    substeps' travel, and no hunter moves more in a decision than V_1 T_d allows."""
    w = HuntWorld(cfg, batch_size=8)
    w.reset(seed=3)
    rng = np.random.default_rng(1)
    wd = cfg.world
    step_travel = wd.hunter_max_speed * cfg.dynamics.dt
    depth, closest, moved, hits = 0.0, np.inf, 0.0, 0
    for _ in range(200):
        before = _positions(w)[:, :w.M].copy()
        *_, info = w.step(*random_actions(rng, 8, w.M))
        depth = max(depth, info.contact_depth.max())
        closest = min(closest, info.closest_hunters.min())
        moved = max(moved, np.linalg.norm(_positions(w)[:, :w.M] - before, axis=-1).max())
        hits += int(info.collisions.sum())
    assert hits > 0                                                    # not vacuous
    assert depth <= step_travel + 1e-9
    assert closest >= wd.min_separation - 2 * step_travel
    assert moved <= wd.hunter_max_speed * wd.decision_period + 2 * step_travel


def test_the_largest_team_fills_one_simd_chunk_with_contacts():
    """15 hunters and the target are 16 vehicles: one chunk of the integrator per episode."""
    cfg = EnvConfig().override(["world.num_hunters=15"])
    w = HuntWorld(cfg, batch_size=3)
    w.reset(seed=0)
    rng = np.random.default_rng(0)
    for _ in range(5):
        *_, info = w.step(*random_actions(rng, 3, 15))
    assert np.isfinite(w.vehicles).all() and info.collisions.any()  # the 15 start 15 m apart


def test_column_of_hunters_against_an_obstacle():
    w = _hand_world([(555.0, 500.0), (546.0, 500.0), (300.0, 300.0)], [(600.0, 500.0, 40.0)])
    act = np.array([[[0.0, 1.0], [0.0, 1.0], [-1.0, -1.0]]])
    for _ in range(8):
        w.step(act, np.array([[0.0, -1.0]]))
        p = _positions(w)[0, :2]
        assert np.all(np.linalg.norm(p - [600.0, 500.0], axis=-1) >= 40.0 - 1e-6)
        assert np.linalg.norm(p[0] - p[1]) >= 5.0


def test_hunters_crowding_a_corner_stay_in_the_arena():
    w = _hand_world([(1190.0, 1190.0), (1185.0, 1195.0), (1195.0, 1185.0)])
    for _ in range(10):
        w.step(np.array([[[0.25, 1.0]] * 3]), np.array([[0.0, -1.0]]))
        p = _positions(w)[0]
        assert np.all((p >= 0.0) & (p <= 1200.0)), p


def test_obstacles_are_disjoint_inside_and_clear_of_starts():
    cfg = EnvConfig().override(["world.num_obstacles=6"])
    w = HuntWorld(cfg, batch_size=6)
    w.reset(seed=21)
    wc = cfg.world
    starts = _positions(w)
    for b in range(6):
        obs = w.obstacles[b]
        assert obs.shape == (6, 3)
        r = obs[:, 2]
        assert np.all((r >= wc.obstacle_radius_min) & (r <= wc.obstacle_radius_max))
        assert np.all(obs[:, :2] - r[:, None] >= 0) and np.all(obs[:, :2] + r[:, None] <= wc.arena_size)
        centre = np.linalg.norm(obs[:, None, :2] - obs[None, :, :2], axis=-1)
        gaps = centre - r[:, None] - r[None, :] + np.eye(6) * 1e9
        assert gaps.min() >= wc.obstacle_clearance - 1e-9
        to_start = np.linalg.norm(starts[b][:, None] - obs[None, :, :2], axis=-1) - r[None]
        assert to_start.min() >= wc.obstacle_clearance - 1e-9
        # Hunters start on the circle round (start_x, start_y); the target far enough away.
        hd = np.linalg.norm(starts[b, : w.M] - [wc.start_x, wc.start_y], axis=-1)
        np.testing.assert_allclose(hd, wc.start_spread)
        assert np.linalg.norm(starts[b, -1] - [wc.start_x, wc.start_y]) >= wc.target_min_start_distance


# ------------------------------------------------------------------ observations
@pytest.mark.parametrize("M, K", [(3, 4), (2, 0), (5, 6)])
def test_observation_shapes_match_layouts(M, K):
    sets = [f"world.num_hunters={M}", f"world.num_obstacles={K}"]
    if M == 2:
        sets.append("world.encirclement_max_gap_deg=200")
    w = HuntWorld(EnvConfig().override(sets), batch_size=2)
    w.reset(seed=0)
    ho, to = w.hunter_observations(), w.target_observation()
    assert w.hunter_layout.dim == 7 + 3 * K + 2 * (M - 1) + 3 + M
    assert w.target_layout.dim == 7 + 3 * K + 3 * M + 1
    assert ho.shape == (2, M, w.hunter_layout.dim) and ho.dtype == np.float32
    assert to.shape == (2, w.target_layout.dim) and to.dtype == np.float32
    assert w.global_state().shape == (2, 7 * (M + 1) + 3 * K)
    np.testing.assert_array_equal(w.hunter_layout.take(ho, "agent_id")[0], np.eye(M))
    # Own position decodes back to metres.
    pos = scenario.denormalise_position(w.hunter_layout.take(ho, "position"), 1200.0)
    np.testing.assert_allclose(pos, _positions(w)[:, :M], atol=1e-3)


def test_target_hidden_beyond_sensing_radius():
    w = HuntWorld(EnvConfig().override(["world.sensing_radius=10"]), batch_size=3)
    w.reset(seed=2)
    tgt = w.hunter_layout.take(w.hunter_observations(), "target")
    np.testing.assert_array_equal(tgt, 0.0)
    assert not w.target_sensed().any()


def test_target_shared_within_sensing_radius(cfg):
    w = HuntWorld(cfg, batch_size=8)
    w.reset(seed=2)
    pos = _positions(w)
    sensed = np.linalg.norm(pos[:, : w.M] - pos[:, -1:], axis=-1).min(axis=1) < cfg.world.sensing_radius
    assert sensed.any()
    tgt = w.hunter_layout.take(w.hunter_observations(), "target")
    np.testing.assert_array_equal(tgt[:, 0, 2], sensed.astype(np.float32))
    expected = (2 * pos[:, -1] / 1200.0 - 1) * sensed[:, None]
    np.testing.assert_allclose(tgt[:, 0, :2], expected, atol=1e-6)
    # Every hunter sees the same shared target entry.
    np.testing.assert_array_equal(tgt, np.broadcast_to(tgt[:, :1], tgt.shape))


def test_others_entry_lists_teammates_in_index_order(cfg):
    w = HuntWorld(cfg, batch_size=1)
    w.reset(seed=0)
    others = w.hunter_layout.take(w.hunter_observations(), "others")[0]
    pos = 2 * _positions(w)[0, : w.M] / 1200.0 - 1
    np.testing.assert_allclose(others[1].reshape(-1, 2), pos[[0, 2]], atol=1e-6)


# ---------------------------------------------------------------------- rewards
def _hand_reward(hunters, target, collided, covert_ok, lam=20.0, zeta=6000.0, nu=10.0, d_star=0.12):
    """Eq. 16-19 written out with math: distances in km."""
    d = [math.dist(h, target) / 1000.0 for h in hunters]
    mean = sum(d) / len(d)
    sigma = math.sqrt(sum((x - mean) ** 2 for x in d) / len(d))
    cx = sum(h[0] for h in hunters) / len(hunters)
    cy = sum(h[1] for h in hunters) / len(hunters)
    d_g = math.dist((cx, cy), target) / 1000.0
    r_e = -lam * sigma + (zeta * (d_star - d_g) if d_g <= d_star else 0.0)
    r_c = -nu if any(collided) else 0.0
    r_p = nu if covert_ok else -nu
    return r_e, r_c, r_p


def test_hunter_reward_eq_16_to_19(cfg):
    s3 = 30.0 * math.sqrt(3.0)
    cases = [  # (hunters, target, collided, covert_ok)
        ([(560.0, 500.0), (470.0, 500.0 + s3), (470.0, 500.0 - s3)], (500.0, 500.0), [0, 0, 0], True),
        ([(600.0, 500.0), (700.0, 500.0), (800.0, 500.0)], (500.0, 500.0), [0, 1, 0], False),
        ([(560.0, 500.0), (500.0, 520.0), (420.0, 500.0)], (500.0, 500.0), [1, 1, 0], True),
    ]
    hunters = np.array([c[0] for c in cases])
    target = np.array([c[1] for c in cases])
    collided = np.array([c[2] for c in cases], dtype=bool)
    covert_ok = np.array([c[3] for c in cases])
    reward, terms = scenario.hunter_reward(hunters, target, collided, covert_ok, cfg)
    for i, case in enumerate(cases):
        r_e, r_c, r_p = _hand_reward(*case)
        assert terms["formation"][i] == pytest.approx(r_e, abs=1e-9)
        assert terms["collision"][i] == pytest.approx(r_c)
        assert terms["covert"][i] == pytest.approx(r_p)
        assert reward[i] == pytest.approx(r_e + r_c + r_p, abs=1e-9)
    # Numbers written out: a perfect ring on the target earns zeta d* + nu = 730.
    assert reward[0] == pytest.approx(730.0, abs=1e-9)
    # A line at 100/200/300 m: centroid 200 m off, no bonus; sigma = 81.65 m.
    assert reward[1] == pytest.approx(-20 * 0.1 * math.sqrt(2 / 3) - 10 - 10, abs=1e-9)


def test_world_step_reports_eq_16_19_reward(cfg):
    w = HuntWorld(cfg, batch_size=2)
    w.reset(seed=9)
    r, _, _, info = w.step(*random_actions(np.random.default_rng(1), 2, w.M))
    hunters, target = _positions(w)[:, : w.M], _positions(w)[:, -1]
    for b in range(2):
        parts = _hand_reward([tuple(h) for h in hunters[b]], tuple(target[b]),
                             info.collisions[b, : w.M], bool(info.covert_ok[b]))
        assert r[b] == pytest.approx(sum(parts), abs=1e-9)
    # The co-located start is never covert (D ~ 0.07, MODEL.md).
    assert not info.covert_ok.any()
    assert np.all(info.kl > w.kl_bound)


# ------------------------------------------------------------------ capture rule
def _ring(target, radius, bearings_deg):
    t = np.asarray(target, dtype=float)
    a = np.radians(bearings_deg)
    return t + radius * np.stack([np.cos(a), np.sin(a)], -1)


def test_angular_gap_and_capture_triangle(cfg):
    target = np.array([[500.0, 500.0]])
    hunters = _ring(target[0], 100.0, [10.0, 130.0, 250.0])[None]
    gap = scenario.max_angular_gap(hunters, target)
    assert gap[0] == pytest.approx(math.radians(120.0))
    dist = np.linalg.norm(hunters - target[:, None], axis=-1)
    assert scenario.is_captured(dist, gap, cfg)[0]
    # One hunter outside R_2 = 150 m: not captured though encircled.
    far = hunters.copy()
    far[0, 0] = _ring(target[0], 200.0, [10.0])[0]
    far_d = np.linalg.norm(far - target[:, None], axis=-1)
    assert not scenario.is_captured(far_d, scenario.max_angular_gap(far, target), cfg)[0]


def test_hunters_on_one_side_do_not_capture(cfg):
    target = np.array([[500.0, 500.0]])
    hunters = _ring(target[0], 60.0, [-170.0, 170.0, 150.0])[None]  # 150..190 deg, across +-180
    gap = scenario.max_angular_gap(hunters, target)
    assert gap[0] == pytest.approx(math.radians(320.0))
    dist = np.linalg.norm(hunters - target[:, None], axis=-1)
    assert not scenario.is_captured(dist, gap, cfg)[0]


def test_wall_blocks_escape_directions(cfg):
    """A target pressed against a wall is encircled by hunters covering the open side only."""
    size, reach = cfg.world.arena_size, cfg.world.wall_block_distance
    target = np.array([[600.0, 0.0], [600.0, 600.0]])
    hunters = np.stack([_ring(target[i], 60.0, [90.0, 30.0, 150.0]) for i in range(2)])
    with_walls = scenario.max_angular_gap(hunters, target, size, reach)
    # On the wall: the wall cuts off bearings -180..0, the hunters 30/90/150; largest gap 60 deg.
    assert np.degrees(with_walls[0]) == pytest.approx(60.0, abs=1e-6)
    # In open water the same formation leaves the whole lower half open.
    assert np.degrees(with_walls[1]) == pytest.approx(240.0, abs=1e-6)
    assert np.degrees(scenario.max_angular_gap(hunters, target)[0]) == pytest.approx(240.0)
    dist = np.linalg.norm(hunters - target[:, None], axis=-1)
    np.testing.assert_array_equal(scenario.is_captured(dist, with_walls, cfg), [True, False])


@pytest.mark.parametrize("reach, captured", [(150.0, True), (8.0, False), (0.0, False)])
def test_wall_block_distance_decides_whether_a_far_wall_stands_in_for_a_hunter(reach, captured):
    """140 m of open water behind the target, hunters at 30/90/150 deg: a wall that blocks within
    R_2 = 150 m closes the ring (largest gap 99 deg); one that blocks within 8 m does not (240)."""
    target = (600.0, 140.0)
    hunters = [tuple(p) for p in _ring(target, 60.0, [30.0, 90.0, 150.0])]
    w = _hand_world(hunters, target=target, sets=[f"world.wall_block_distance={reach}"])
    stop = np.full((1, 3, 2), -1.0)
    *_, info = w.step(stop, np.array([[0.0, -1.0]]))
    assert bool(w.captured[0]) is captured


def test_wall_arc_width_follows_distance():
    """A wall at distance d blocks the bearings within arccos(d / R_2) of its normal."""
    target = np.array([[600.0, 75.0]])
    arc = np.degrees(scenario.wall_bearings(target, 1200.0, 150.0))
    bottom = arc[0, ~np.isnan(arc[0])]
    assert bottom.min() == pytest.approx(-90.0 - 60.0)
    assert bottom.max() == pytest.approx(-90.0 + 60.0)
    assert np.isnan(scenario.wall_bearings(np.array([[600.0, 600.0]]), 1200.0, 150.0)).all()


def test_two_hunters_need_gap_above_180():
    with pytest.raises(ConfigError, match="encirclement_max_gap_deg"):
        EnvConfig().override(["world.num_hunters=2"])
    cfg = EnvConfig().override(["world.num_hunters=2", "world.encirclement_max_gap_deg=200"])
    target = np.array([[500.0, 500.0], [500.0, 500.0]])
    hunters = np.stack([_ring(target[0], 80.0, [0.0, 170.0]), _ring(target[0], 80.0, [0.0, 150.0])])
    gap = scenario.max_angular_gap(hunters, target)
    np.testing.assert_allclose(np.degrees(gap), [190.0, 210.0])
    dist = np.linalg.norm(hunters - target[:, None], axis=-1)
    np.testing.assert_array_equal(scenario.is_captured(dist, gap, cfg), [True, False])


# ---------------------------------------------------------------------- actions
def test_actions_commands_round_trip():
    vmax = np.array([0.3, 0.3, 0.2])
    rng = np.random.default_rng(0)
    actions = rng.uniform(-1.0, 1.0, (5, 3, 2))
    cmds = scenario.actions_to_commands(actions, vmax)
    np.testing.assert_allclose(cmds[..., 0], math.pi * actions[..., 0])
    np.testing.assert_allclose(cmds[..., 1], vmax * (actions[..., 1] + 1) / 2)
    back = scenario.commands_to_actions(cmds[..., 0], cmds[..., 1], vmax)
    np.testing.assert_allclose(back, actions, atol=1e-12)


def test_actions_are_clipped():
    cmds = scenario.actions_to_commands(np.array([[2.0, 5.0], [-3.0, -7.0], [0.5, 0.0]]), 0.3)
    np.testing.assert_allclose(cmds, [[math.pi, 0.3], [-math.pi, 0.0], [math.pi / 2, 0.15]])


def test_commands_to_actions_wraps_heading():
    out = scenario.commands_to_actions(np.array([1.5 * math.pi, -1.5 * math.pi, 0.0]),
                                       np.array([0.0, 0.3, 0.15]), 0.3)
    np.testing.assert_allclose(out, [[-0.5, -1.0], [0.5, 1.0], [0.0, 0.0]], atol=1e-12)


def test_non_finite_actions_rejected(cfg):
    w = HuntWorld(cfg, batch_size=1)
    w.reset(seed=0)
    bad = np.zeros((1, w.M, 2))
    bad[0, 1, 0] = np.nan
    with pytest.raises(ValueError, match="NaN"):
        w.step(bad, np.zeros((1, 2)))


# ------------------------------------------------------------- episode lifecycle
def test_finished_episodes_stay_frozen():
    cfg = EnvConfig().override(["world.max_steps=30", "world.current=true"])
    w = HuntWorld(cfg, batch_size=3)
    w.reset(seed=4)
    hunters, target = GreedyPursuit(cfg), StationaryTarget(cfg)
    hunters.reset(3)
    truncated_any = np.zeros(3, dtype=bool)
    for _ in range(30):
        _, _, trunc, _ = w.step(hunters.act(w.hunter_observations()), target.act(w.target_observation()))
        truncated_any |= trunc
    assert w.done.all() and truncated_any.all()
    np.testing.assert_array_equal(w.t, 30)
    frozen, current, obs = w.vehicles.copy(), w.current_state.copy(), w.hunter_observations()
    rng = np.random.default_rng(0)
    for _ in range(5):
        r, term, trunc, info = w.step(*random_actions(rng, 3, w.M))
        np.testing.assert_array_equal(w.vehicles, frozen)
        np.testing.assert_array_equal(w.current_state, current)
        np.testing.assert_array_equal(r, 0.0)
        np.testing.assert_array_equal(info.kl, 0.0)
        assert not (term.any() or trunc.any() or info.detected.any() or info.active.any())
        assert not info.collisions.any()
    np.testing.assert_array_equal(w.t, 30)
    np.testing.assert_array_equal(w.hunter_observations(), obs)


def test_partial_reset_restarts_only_masked_episodes(cfg):
    w = HuntWorld(cfg, batch_size=3)
    w.reset(seed=1)
    w.step(*random_actions(np.random.default_rng(0), 3, w.M))
    before = w.vehicles.copy()
    w.reset(mask=np.array([False, True, False]))
    np.testing.assert_array_equal(w.vehicles[[0, 2]], before[[0, 2]])
    assert not np.allclose(w.vehicles[1], before[1])
    np.testing.assert_array_equal(w.t, [1, 0, 1])


@pytest.mark.parametrize("M", [2, 3, 5])
def test_hunter_counts_run(M):
    sets = [f"world.num_hunters={M}", "world.max_steps=25"]
    if M == 2:
        sets.append("world.encirclement_max_gap_deg=200")
    cfg = EnvConfig().override(sets)
    w = HuntWorld(cfg, batch_size=2)
    w.reset(seed=M)
    pol, tgt = CovertEncirclement(cfg), ScriptedEvader(cfg)
    pol.reset(2)
    for _ in range(25):
        r, _, _, info = w.step(pol.act(w.hunter_observations()), tgt.act(w.target_observation()))
        assert np.all(np.isfinite(r)) and np.all(np.isfinite(w.vehicles))
        assert info.beta.shape == (2, M - 1) and info.distances.shape == (2, M)
        assert info.collisions.shape == (2, M + 1)
    assert w.done.all()
    assert w.hunter_observations().shape == (2, M, w.hunter_layout.dim)


def _hold_still(w):
    """Actions that keep every vehicle's heading and ask for zero through-water speed."""
    act = scenario.commands_to_actions(w.vehicles[..., PSI], np.zeros((w.B, w.N)), w.vmax)
    return act[:, : w.M], act[:, w.M]


def test_ocean_current_drifts_stopped_vehicles():
    cfg = EnvConfig().override(["world.current=true", "world.num_obstacles=0"])
    w = HuntWorld(cfg, batch_size=4)
    w.reset(seed=3)
    speed = w.current_state[:, 0]
    assert np.all((speed >= 0) & (speed <= cfg.world.current_max)) and np.any(speed > 0)
    states = []
    for _ in range(5):
        hold, stop = _hold_still(w)
        before, flow = _positions(w).copy(), current_velocity(w.current_state).copy()
        w.step(hold, stop)
        states.append(w.current_state.copy())
        drift = np.broadcast_to(flow[:, None] * cfg.world.decision_period, before.shape)
        np.testing.assert_allclose(_positions(w) - before, drift, atol=1e-6)
        np.testing.assert_allclose(w.vehicles[..., [U, V]], 0.0, atol=1e-9)
    states = np.array(states)
    assert np.all(np.diff(states, axis=0) != 0)  # speed and direction both evolve
    assert np.all((states[..., 0] >= 0) & (states[..., 0] <= cfg.world.current_max))


def test_current_off_means_still_water(cfg):
    w = HuntWorld(cfg, batch_size=2)
    w.reset(seed=3)
    np.testing.assert_array_equal(w.current_state, 0.0)
    before = _positions(w).copy()
    w.step(*_hold_still(w))
    np.testing.assert_allclose(_positions(w), before, atol=1e-9)


def test_reset_state_is_at_rest_with_matching_reference(cfg):
    w = HuntWorld(cfg, batch_size=2)
    w.reset(seed=0)
    np.testing.assert_array_equal(w.vehicles[..., [U, V]], 0.0)
    np.testing.assert_array_equal(w.vehicles[..., PSI], w.vehicles[..., PSI_REF])
    assert not w.done.any()


@pytest.mark.parametrize("seed", [7, 11])
@pytest.mark.parametrize("target_policy, checks", [("ddpg", "substep"), ("scripted", "substep"),
                                                   ("stationary", "substep"), ("ddpg", "decision")])
def test_batch_equals_single_runs_bit_for_bit_with_every_target(seed, target_policy, checks):
    """8 episodes in one batch and one at a time, each target policy against the covert hunters
    (contacts included: obstacles, walls and teammates are hit in these episodes), under both
    contact rules."""
    from covert_hunt.policies import make_target_policy

    cfg = EnvConfig().override([f"world.contact_checks={checks}"])
    B = 8
    batch = HuntWorld(cfg, batch_size=B)
    batch.reset(seed=seed)
    hunters, target = CovertEncirclement(cfg), make_target_policy(target_policy, cfg)
    hunters.reset(B)
    target.reset(B)
    singles = []
    for b in range(B):
        w = HuntWorld(cfg, batch_size=1)
        w.reset(seed=seed, first_episode=b)
        h, t = CovertEncirclement(cfg), make_target_policy(target_policy, cfg)
        h.reset(1)
        t.reset(1)
        singles.append((w, h, t))
    contacts = 0
    for _ in range(150):
        _, _, _, info = batch.step(hunters.act(batch.hunter_observations()), target.act(batch.target_observation()))
        contacts += int(info.collisions.sum())
        for b, (w, h, t) in enumerate(singles):
            w.step(h.act(w.hunter_observations()), t.act(w.target_observation()))
            np.testing.assert_array_equal(w.vehicles[0], batch.vehicles[b])
    np.testing.assert_array_equal(batch.t, [w.t[0] for w, _, _ in singles])
    assert contacts > 0 or (target_policy, seed) == ("stationary", 7)  # a still target: seed 7 touches nothing


# ------------------------------------------------------------------------------------ sensing
def _target_entries(world):
    """The target's entry of every hunter's observation: position [m] (B, M, 2) and flag (B, M)."""
    obs = world.hunter_observations()
    seen = world.hunter_layout.take(obs, "target").astype(float)
    size = world.cfg.world.arena_size
    return (seen[..., :2] + 1.0) * size / 2.0, seen[..., 2]


def _random_walk(cfg, batch, steps, seed=3):
    """A world stepped with random hunters and a scripted target; the observations' target entries."""
    world = HuntWorld(cfg, batch_size=batch)
    world.reset(seed=seed)
    hunters, target = make_hunter_policy("random", cfg), make_target_policy("scripted", cfg)
    hunters.reset(batch)
    target.reset(batch)
    entries, truth = [], []
    for _ in range(steps):
        entries.append(_target_entries(world))
        truth.append(world.target_position())
        world.step(hunters.act(world.hunter_observations()), target.act(world.target_observation()))
    return world, entries, truth


def test_sensing_is_exact_by_default_and_a_noise_free_config_stores_no_sensing_section():
    cfg = EnvConfig()
    assert cfg.sensing.exact and "sensing" not in cfg.to_dict()
    assert EnvConfig.from_stored(cfg.to_dict()) == cfg  # files from before the section read as exact
    noisy = cfg.override(["sensing.target_noise=10"])
    assert noisy.to_dict()["sensing"]["target_noise"] == 10.0 and EnvConfig.from_stored(noisy.to_dict()) == noisy
    world, entries, truth = _random_walk(cfg.override(["world.max_steps=5"]), 4, 3)
    for (pos, flag), true in zip(entries, truth, strict=True):
        sensed = flag[:, 0] == 1.0
        np.testing.assert_allclose(pos[sensed], np.broadcast_to(true[:, None], pos.shape)[sensed], atol=0.05)


def test_sensing_noise_is_what_every_hunter_observes_and_changes_no_other_draw():
    """sigma / sqrt(k) of Gaussian error on the shared target position, a new draw each decision,
    the same for every hunter; the world's own draws (channel, current) are those of exact sensing,
    so a run whose policies ignore the target plays out identically."""
    base = EnvConfig().override(["world.max_steps=40", "world.current=true"])
    noisy = base.override(["sensing.target_noise=12", "sensing.target_sensors=4"])
    exact_world, exact, _ = _random_walk(base, 64, 30)
    noisy_world, seen, truth = _random_walk(noisy, 64, 30)
    np.testing.assert_array_equal(exact_world.vehicles, noisy_world.vehicles)
    np.testing.assert_array_equal(exact_world.current_state, noisy_world.current_state)
    errors = []
    for (pos, flag), true in zip(seen, truth, strict=True):
        sensed = flag[:, 0] == 1.0
        assert np.all(pos[:, :1] == pos)  # one fused measurement, shared by the formation
        errors.append(pos[sensed, 0] - true[sensed])
    errors = np.concatenate(errors)
    assert errors.std() == pytest.approx(12.0 / 2.0, rel=0.1) and abs(errors.mean()) < 0.5
    both = (seen[5][1][:, 0] == 1.0) & (seen[6][1][:, 0] == 1.0)
    lag = np.corrcoef(seen[5][0][both, 0, 0] - truth[5][both, 0], seen[6][0][both, 0, 0] - truth[6][both, 0])[0, 1]
    assert both.sum() > 30 and abs(lag) < 0.4  # a new draw each decision


def test_sensing_dropout_loses_that_share_of_the_measurements():
    cfg = EnvConfig().override(["world.max_steps=40", "sensing.dropout=0.25"])
    world, entries, _ = _random_walk(cfg, 64, 30)
    exact_world, exact_entries, _ = _random_walk(cfg.override(["sensing.dropout=0"]), 64, 30)
    within = np.concatenate([flag[:, 0] for _, flag in exact_entries]) == 1.0
    kept = np.concatenate([flag[:, 0] for _, flag in entries])[within] == 1.0
    assert kept.mean() == pytest.approx(0.75, abs=0.05)
    assert np.array_equal(world.target_sensed(), _target_entries(world)[1][:, 0] == 1.0)
