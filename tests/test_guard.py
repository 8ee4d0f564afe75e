"""The covert guard: untouched when covert, covert when it steps in, blind to the world's state."""

import numpy as np
import pytest

from covert_hunt.cli import main
from covert_hunt.config import ConfigError, EnvConfig
from covert_hunt.experiments.presets import make_plan
from covert_hunt.physics.covert import covert_bound
from covert_hunt.physics.dynamics import PSI, PSI_REF, U_REF, U, X, Y
from covert_hunt.policies import make_hunter_policy, make_target_policy
from covert_hunt.policies.base import Policy
from covert_hunt.policies.guard import TIERS, CovertGuard, guarded
from covert_hunt.policies.guard_config import guard_options
from covert_hunt.policies.target_filter import TargetKalman
from covert_hunt.world import HuntWorld, scenario

CFG = EnvConfig().override(["world.num_obstacles=0"])
NOISY = CFG.override(["sensing.target_noise=10"])  # every policy, the guard too, senses the target so


class Spy(Policy):
    """Returns fixed actions (or another policy's) and remembers what it proposed."""

    name = "spy"

    def __init__(self, cfg, actions=None, base=None):
        super().__init__(cfg)
        self.actions, self.base, self.proposed = actions, base, None

    def reset(self, batch_size, mask=None):
        if self.base is not None:
            self.base.reset(batch_size, mask)

    def act(self, obs):
        self.proposed = self.base.act(obs) if self.base is not None else np.array(self.actions, float)
        return self.proposed


def formation(transmitter_radius, speed, jammer=20.0, target=(600.0, 600.0), cfg=CFG):
    """A one-episode world: target at rest, jammer ``jammer`` m east of it, two transmitters at
    ``transmitter_radius`` heading straight in at ``speed`` m/s; the actions that keep them
    coming at full speed and the jammer still."""
    world = HuntWorld(cfg, batch_size=1)
    world.reset(seed=0)
    world.vehicles[0] = 0.0
    world.vehicles[0, 3, X], world.vehicles[0, 3, Y] = target
    bearings = np.deg2rad([0.0, 120.0, 240.0])
    radii = [jammer, transmitter_radius, transmitter_radius]
    for i, (b, r) in enumerate(zip(bearings, radii, strict=True)):
        world.vehicles[0, i, X] = target[0] + r * np.cos(b)
        world.vehicles[0, i, Y] = target[1] + r * np.sin(b)
        inward = b + np.pi
        world.vehicles[0, i, PSI] = world.vehicles[0, i, PSI_REF] = np.arctan2(np.sin(inward), np.cos(inward))
        world.vehicles[0, i, U] = world.vehicles[0, i, U_REF] = speed if i else 0.0
    heading = world.vehicles[0, :3, PSI]
    inward_actions = scenario.commands_to_actions(heading, np.full(3, CFG.world.hunter_max_speed),
                                                  CFG.world.hunter_max_speed)[None]
    inward_actions[0, 0, 1] = -1.0  # the jammer holds still
    return world, inward_actions


def radius_where(guard, factor, jammer=20.0):
    """The transmitter radius at which the guard's worst-case D is ``factor`` times its budget."""
    radii = np.linspace(20.0, 400.0, 20000)
    d = guard.divergence(np.stack([np.full_like(radii, jammer), radii, radii], -1))
    return float(radii[np.argmin(np.abs(d - factor * guard.budget))])


@pytest.mark.parametrize("viability", [False, True])
def test_covert_actions_pass_untouched_and_the_rest_are_predicted_covert(viability):
    """Over whole episodes of a noisy expert: wherever the proposal's predicted D is under the
    budget the action is the proposal, bit for bit (with ``viability``: unless no next action
    could keep the step after under the bound); wherever the guard stepped in and found a covert
    action, the action's predicted D is under the budget."""
    cfg = EnvConfig()
    spy = Spy(cfg, base=make_hunter_policy("noisy-covert", cfg))
    guard = CovertGuard(spy, viability=viability)
    world = HuntWorld(cfg, batch_size=6)
    world.reset(seed=2)
    target = make_target_policy("ddpg", cfg)
    guard.reset(6)
    target.reset(6)
    untouched = stepped_in = 0
    for _ in range(200):
        obs = world.hunter_observations()
        out = guard.act(obs)
        changed = np.any(out != spy.proposed, axis=(1, 2))
        assert np.all((guard.proposed_divergence > guard.budget)[changed] | guard.doomed[changed]), \
            "a covert action was changed"
        assert viability or not guard.doomed.any()
        assert np.all(guard.predicted_divergence[changed & guard.met] <= guard.budget)
        np.testing.assert_array_equal(out[~changed], spy.proposed[~changed])
        # the tier says which step decided: a kept proposal is "kept" (or blind), a change comes
        # from the search, "margin" exactly where the budget was met
        tier = np.array(TIERS)[guard.tier]
        assert set(tier[changed]) <= {"margin", "bound", "forming", "recovering"}
        np.testing.assert_array_equal(tier[changed] == "margin", guard.met[changed])
        kept = ~((guard.proposed_divergence > guard.budget) | guard.doomed)
        assert set(tier[kept]) <= {"kept"} and set(tier[np.isnan(guard.proposed_divergence)]) <= {"blind"}
        world.step(out, target.act(world.target_observation()))
        untouched += int((~changed).sum())
        stepped_in += int(changed.sum())
    assert untouched > 0 and stepped_in > 0  # both branches were exercised


def test_a_covert_proposal_is_returned_as_it_is():
    world, inward = formation(transmitter_radius=300.0, speed=0.0)
    guard = CovertGuard(Spy(CFG, actions=inward), target_uncertainty=0.0)
    guard.reset(1)
    obs = world.hunter_observations()
    out = guard.act(obs)
    assert guard.predicted_divergence[0] <= guard.budget
    np.testing.assert_array_equal(out, inward)
    assert TIERS[guard.tier[0]] == "kept"
    assert guard.covert_once[0]  # a covert formation is covert once, by the guard's own estimate


def test_a_violating_formation_is_made_covert_as_predicted_and_as_played():
    probe = CovertGuard(Spy(CFG, actions=np.zeros((1, 3, 2))))
    # transmitters just inside the budget, still closing at full speed: held, they would break it
    radius = radius_where(probe, 0.9)
    world, inward = formation(transmitter_radius=radius, speed=CFG.world.hunter_max_speed)
    guard = CovertGuard(Spy(CFG, actions=inward))
    guard.reset(1)
    obs = world.hunter_observations()
    from covert_hunt.policies.decode import decode_hunters

    view = decode_hunters(obs, guard.hunter_layout, CFG.world.arena_size, CFG.world.hunter_max_speed)
    target = world.target_position()
    held = guard.predictor.predict(guard.predictor.rebuild_states(obs, view), inward)
    assert guard.divergence(np.linalg.norm(held - target[:, None], axis=-1))[0] > guard.budget  # it violates
    out = guard.act(obs)
    assert not np.array_equal(out, inward)
    assert guard.predicted_divergence[0] <= guard.budget and TIERS[guard.tier[0]] == "margin"
    moved = guard.predictor.predict(guard.predictor.rebuild_states(obs, view), out)
    assert guard.divergence(np.linalg.norm(moved - target[:, None], axis=-1))[0] <= guard.budget
    _, _, _, info = world.step(out, np.zeros((1, 2)))
    assert info.kl[0] <= world.kl_bound  # and the world agrees
    # the fewest changes: one hunter (the jammer closing in mends both transmitters' terms)
    assert np.any(out[0] != inward[0], axis=-1).sum() == 1


def test_the_guard_reads_observations_only():
    """Two worlds that differ only in what the hunters cannot observe (the target's heading and
    speed, the autopilots' references) get the same guarded actions."""
    worlds = []
    for k in range(2):
        world, inward = formation(transmitter_radius=radius_where(CovertGuard(Spy(CFG, [[0, 0]] * 3)), 0.8),
                                  speed=CFG.world.hunter_max_speed)
        world.vehicles[0, 3, PSI] = 1.0 + k
        world.vehicles[0, 3, U] = 0.1 * k
        world.vehicles[0, :3, PSI_REF] += 0.3 * k
        world.vehicles[0, :3, U_REF] *= 1.0 - 0.5 * k
        worlds.append((world, inward))
    outs = []
    for world, inward in worlds:
        guard = CovertGuard(Spy(CFG, actions=inward))
        guard.reset(1)
        outs.append(guard.act(world.hunter_observations()))
    np.testing.assert_array_equal(outs[0], outs[1])
    assert not np.array_equal(worlds[0][0].vehicles, worlds[1][0].vehicles)


def test_guard_options_and_errors_are_one_line():
    assert guard_options({"margin": "0.3", "headings": "8"}) == {"margin": 0.3, "headings": 8}
    with pytest.raises(ConfigError, match="unknown guard option 'margn'"):
        guard_options({"margn": "0.3"})
    with pytest.raises(ConfigError, match="not a float"):
        guard_options({"margin": "lots"})
    with pytest.raises(ConfigError, match=r"margin must be in \(0, 1\]"):
        CovertGuard(Spy(CFG, [[0, 0]] * 3), margin=1.5)
    for moved in ("target_noise", "target_sensors", "seed"):  # now the world's sensing model
        with pytest.raises(ConfigError, match=f"guard option '{moved}' is now the world's sensing model"):
            guard_options({moved: "10"})
    with pytest.raises(ConfigError, match="without a guard"):
        guarded(Spy(CFG, [[0, 0]] * 3), "none", margin=0.3)
    with pytest.raises(ConfigError, match="unknown guard 'shield'"):
        guarded(Spy(CFG, [[0, 0]] * 3), "shield")
    with pytest.raises(ConfigError, match="target_filter must be one of auto, exponential, kalman"):
        CovertGuard(Spy(NOISY, [[0, 0]] * 3), target_filter="kalmann")
    with pytest.raises(ConfigError, match="set sensing.target_noise > 0"):
        CovertGuard(Spy(CFG, [[0, 0]] * 3), target_filter="kalman")
    # auto: the Kalman filter exactly when the hunters sense the target with noise
    assert CovertGuard(Spy(CFG, [[0, 0]] * 3)).target_filter == "exponential"
    assert CovertGuard(Spy(NOISY, [[0, 0]] * 3)).target_filter == "kalman"
    # k fused measurements a decision: the hunters observe their mean, sigma / sqrt(k), and so does the filter
    fused = CovertGuard(Spy(CFG.override(["sensing.target_noise=10", "sensing.target_sensors=4"]), [[0, 0]] * 3))
    assert fused.make_filter(1).steady_prediction_std() < CovertGuard(Spy(NOISY, [[0, 0]] * 3)).make_filter(
        1).steady_prediction_std()
    assert fused.target_accel == pytest.approx(CFG.world.target_max_accel / 16)  # calibrated default
    # under noise the worst case covers the filter's error by default: one standard deviation for a
    # policy that plans against the bound itself, one and a half for any other
    assert CovertGuard(Spy(CFG, [[0, 0]] * 3)).target_uncertainty == 3.0
    default = CovertGuard(Spy(NOISY, [[0, 0]] * 3))
    assert default.target_sigmas == 1.5 and 9.0 < default.target_uncertainty < 10.5
    planned = CovertGuard(make_hunter_policy("covert", NOISY))
    assert planned.target_sigmas == 1.0 and 6.0 < planned.target_uncertainty < 7.5
    for name in ("noisy-covert", "late-covert"):  # the covert controller, degraded, still plans for the bound
        assert CovertGuard(make_hunter_policy(name, NOISY)).target_sigmas == 1.0
    assert CovertGuard(make_hunter_policy("greedy", NOISY)).target_sigmas == 1.5
    assert CovertGuard(Spy(NOISY, [[0, 0]] * 3), target_sigmas=0.0).target_uncertainty == 3.0
    widened = CovertGuard(Spy(NOISY, [[0, 0]] * 3), target_sigmas=2.0)
    spread = TargetKalman(1, CFG.world.decision_period, 10.0, widened.target_accel,
                          CFG.world.target_max_speed).steady_prediction_std()
    assert widened.target_uncertainty == pytest.approx(np.hypot(3.0, 2.0 * spread))
    with pytest.raises(ConfigError, match="target_sigmas widens the worst case by the Kalman filter"):
        CovertGuard(Spy(NOISY, [[0, 0]] * 3), target_sigmas=1.0, target_filter="exponential")
    with pytest.raises(ConfigError, match="sensing.target_sensors"):
        CFG.override(["sensing.target_sensors=0"])
    with pytest.raises(ConfigError, match="target_accel must be >= 0"):
        CovertGuard(Spy(NOISY, [[0, 0]] * 3), target_accel=-1.0)
    assert guard_options({"target_sigmas": "3", "target_accel": "0.002"}) == {"target_sigmas": 3.0,
                                                                              "target_accel": 0.002}


def test_guard_rows_in_reproduce_plans():
    def names(rows):
        return [str(r) for r in rows]

    plan = make_plan("paper", seeds=1)
    assert "bc+guard" in names(plan.algorithms) and "covert+guard" in names(plan.references)
    assert "bc+guard" not in names(make_plan("paper", seeds=1, guard="none").algorithms)
    # the attention ablation is a row of the paper's table, without a +guard twin
    assert "amadp:attention=off" in names(plan.algorithms) and "amadp+guard:attention=off" not in names(plan.algorithms)
    assert names(make_plan("quick", seeds=1, algorithms=["bc", "bc+guard"]).algorithms) == ["bc", "bc+guard"]
    # the demo guards the rows it names (variants by their learner), not its @ row
    demo = names(make_plan("demo", seeds=1, algorithms=["amadp", "amadp:attention=off", "omar",
                                                        "amadp@inverse_model=vehicle"]).algorithms)
    assert {"amadp+guard", "amadp+guard:attention=off"} <= set(demo)
    assert "omar+guard" not in demo and "amadp+guard@inverse_model=vehicle" not in demo
    assert "amadp@inverse_model=learned,covert_guidance=0" in names(make_plan("demo", seeds=1).algorithms)


def test_simulate_with_the_guard(tmp_path, capsys):
    rc = main(["simulate", "--hunters", "greedy", "--guard", "covert", "--episodes", "2", "--no-gif", "--quiet",
               "--set", "world.max_steps=30", "--out", str(tmp_path / "sim")])
    assert rc == 0
    text = capsys.readouterr().out
    assert "greedy+guard hunters" in text and "guard: decisions changed" in text


def test_a_guarded_rollout_tells_which_tier_each_violation_came_from():
    """Every step after the first covert one is counted in exactly one of the guard's tiers, and
    the tiers' violations add up to the rollout's; an unguarded rollout has none."""
    from covert_hunt.evaluation.rollout import after_first_covert, guard_tiers, rollout, summarise

    cfg = EnvConfig().override(["world.max_steps=120"])
    target = make_target_policy("ddpg", cfg)
    noisy = cfg.override(["sensing.target_noise=10"])
    played = rollout(noisy, CovertGuard(make_hunter_policy("noisy-covert", noisy)), target, 4, 1)
    tiers = guard_tiers(played)
    assert list(tiers) == list(TIERS) and played.guard_tier.shape == played.kl.shape
    assert sum(t["share_of_steps"] for t in tiers.values()) == pytest.approx(1.0)
    steps_after = int(after_first_covert(played).sum())
    violations = summarise(played)["violation_rate_after_first_covert"] * steps_after
    assert sum(t["violations"] for t in tiers.values()) == round(violations)
    assert guard_tiers(rollout(cfg, make_hunter_policy("noisy-covert", cfg), target, 2, 1)) is None


def test_the_prediction_meets_rocks_and_walls_as_the_world_does():
    """Hunters driving at full speed into the east wall and into a rock: the guard's prediction
    (from their observations) ends where the world puts them, on the wall and on the rock's
    face, not beyond."""
    cfg = EnvConfig().override(["world.num_obstacles=1", "world.obstacle_clearance=0"])
    world = HuntWorld(cfg, batch_size=1)
    world.reset(seed=0)
    world.vehicles[0] = 0.0
    world.obstacles[0] = [[600.0, 300.0, 30.0]]
    for i, (x, y) in enumerate([(1196.0, 600.0), (566.0, 300.0), (300.0, 900.0), (900.0, 900.0)]):
        world.vehicles[0, i, X], world.vehicles[0, i, Y] = x, y
    world.vehicles[0, :2, U] = world.vehicles[0, :2, U_REF] = cfg.world.hunter_max_speed  # both heading east
    east = np.array([[[0.0, 1.0], [0.0, 1.0], [0.0, -1.0]]])
    guard = CovertGuard(Spy(cfg, actions=east))
    guard.reset(1)
    obs = world.hunter_observations()
    from covert_hunt.policies.decode import decode_hunters

    view = decode_hunters(obs, guard.hunter_layout, cfg.world.arena_size, cfg.world.hunter_max_speed)
    predicted = guard.predictor.predict(guard.predictor.rebuild_states(obs, view), east, view.obstacles)
    world.step(east, np.array([[0.0, -1.0]]))
    played = world.hunter_positions()
    assert predicted[0, 0, 0] == pytest.approx(1200.0) and played[0, 0, 0] == pytest.approx(1200.0)
    assert np.linalg.norm(predicted[0, 1] - [600.0, 300.0]) == pytest.approx(30.0, abs=1e-6)
    np.testing.assert_allclose(predicted[0, :2], played[0, :2], atol=0.05)
    free = guard.predictor.predict(guard.predictor.rebuild_states(obs, view), east)       # without the obstacles
    assert free[0, 0, 0] > 1200.0 and free[0, 1, 0] > 570.0


def test_a_hunter_pressed_against_a_rock_may_slide_along_it_but_not_in():
    """The clearance rule forbids candidates that end nearer a rock than the hunter is now; a
    hunter already touching one keeps the candidates that slide along its face (a metre of slack),
    so it is not pinned to whatever its policy proposes."""
    cfg = EnvConfig().override(["world.num_obstacles=1", "world.obstacle_clearance=0"])
    guard = CovertGuard(Spy(cfg, [[0, 0]] * 3))
    rocks = np.array([[[600.0, 300.0, 30.0]]])
    start = np.array([[[570.0, 300.0]]])                                 # on the rock's west face
    ends = np.array([[[[569.8, 310.0], [575.0, 300.0], [560.0, 300.0]]]])  # along, into, away
    assert guard.predictor.blocked(ends, start, rocks).tolist() == [[[False, True, False]]]


def test_viability_steps_in_before_a_formation_out_of_reach():
    """The jammer drives away from the target at full speed and keeps going; the transmitters
    hold still. Under the budget this decision either way, but from the nearer formation (D at
    the budget now) no next action can stop the jammer soon enough to stay under the bound: left
    alone with ``viability=False``, changed with ``viability=True`` (the default). From the
    farther one it stays mendable: left alone either way."""
    guard = CovertGuard(Spy(CFG, [[0, 0]] * 3))
    V = CFG.world.hunter_max_speed
    for factor, doomed in ((0.3, False), (0.48, True)):
        for viability in (False, True):
            world, inward = formation(radius_where(guard, factor), 0.0)
            world.vehicles[0, 0, PSI] = world.vehicles[0, 0, PSI_REF] = 0.0      # east: away from the target
            world.vehicles[0, 0, U] = world.vehicles[0, 0, U_REF] = V
            proposal = inward.copy()
            proposal[0, 0], proposal[0, 1:, 1] = [0.0, 1.0], -1.0
            g = CovertGuard(Spy(CFG, proposal), viability=viability)
            g.reset(1)
            out = g.act(world.hunter_observations())
            assert g.proposed_divergence[0] <= g.budget
            assert np.array_equal(out, proposal) == (not (doomed and viability)), (factor, viability)


def test_recovery_over_more_decisions_turns_hunters_round():
    """A formation at rest, over the bound, its transmitters facing in and the jammer facing away:
    over two decisions (``recovery=2``) no turn pays off (a 180-degree turn takes about two), so
    that guard held everyone still, decision after decision; judged over five (the default) the
    transmitters turn round (on the spot: they are at rest) to back off."""
    guard = CovertGuard(Spy(CFG, [[0, 0]] * 3))
    outward = np.deg2rad([120.0, 240.0])
    for recovery in (2, 5):
        world, inward = formation(radius_where(guard, 6.0, jammer=60.0), 0.0, jammer=60.0)
        world.vehicles[0, 0, PSI] = world.vehicles[0, 0, PSI_REF] = 0.0      # the jammer faces away
        stop = inward.copy()
        stop[0, :, 1], stop[0, 0, 0] = -1.0, 0.0
        g = CovertGuard(Spy(CFG, stop), recovery=recovery)
        g.reset(1)
        g.assume_covert_once()
        out = g.act(world.hunter_observations())
        assert not g.met[0] and TIERS[g.tier[0]] == "recovering"
        heading = np.pi * out[0, 1:, 0]
        backing = np.abs(np.angle(np.exp(1j * (heading - outward)))) < np.deg2rad(30)
        assert backing.all() == (recovery == 5), (recovery, out)
    with pytest.raises(ConfigError, match="recovery must be >= 2"):
        CovertGuard(Spy(CFG, [[0, 0]] * 3), recovery=1)


def test_forming_keep_leaves_an_opening_it_cannot_make_covert_to_the_policy():
    """A formation that has never been covert, three times over the bound, its transmitters
    closing in (D rises): no candidate brings it under the bound this decision. ``forming=keep``
    (the default since 2026-12-20) leaves the policy's own way to the formation untouched;
    ``forming=calm`` swaps the proposal for the cheapest one no less covert than now."""
    guard = CovertGuard(Spy(CFG, [[0, 0]] * 3))
    for forming in ("calm", "keep"):
        world, inward = formation(radius_where(guard, 6.0, jammer=60.0), CFG.world.hunter_max_speed, jammer=60.0)
        g = CovertGuard(Spy(CFG, inward), forming=forming)
        g.reset(1)
        out = g.act(world.hunter_observations())
        assert not g.met[0] and g.proposed_divergence[0] > g.budget / g.margin
        assert TIERS[g.tier[0]] == "forming"
        assert np.array_equal(out, inward) == (forming == "keep"), forming
        assert not g.covert_once[0]  # what step 6 read: still forming
    with pytest.raises(ConfigError, match="forming must be one of keep, calm"):
        CovertGuard(Spy(CFG, [[0, 0]] * 3), forming="wait")


def test_covert_once_plausible_counts_a_formation_that_may_have_met_the_bound():
    """Under noise, ``covert_once=plausible`` reads "covert once" at the best case within the
    filter's error (z filtered standard deviations, the jammer nearer and the transmitters further):
    a formation just over the bound at the estimate may have met it; ``estimate`` (the default)
    says it has not. Without noise the two are the same."""
    bound = covert_bound(CFG.covert.epsilon)
    probe = CovertGuard(Spy(CFG, [[0, 0]] * 3), target_uncertainty=0.0)
    radii = np.linspace(20.0, 400.0, 20000)
    d = probe.divergence(np.stack([np.full_like(radii, 20.0), radii, radii], -1))
    r = radii[np.argmin(np.abs(d - 1.1 * bound))]
    just_over = np.array([[20.0, r, r]])                     # jammer and transmitters [m] from the target
    estimate = CovertGuard(Spy(NOISY, [[0, 0]] * 3))
    plausible = CovertGuard(Spy(NOISY, [[0, 0]] * 3), covert_once="plausible")
    assert estimate.covert_now(just_over)[0] > bound >= plausible.covert_now(just_over)[0]
    filtered = TargetKalman(1, CFG.world.decision_period, 10.0, plausible.target_accel,
                            CFG.world.target_max_speed).steady_prediction_std(ahead=0)
    assert plausible.now_uncertainty == pytest.approx(plausible.target_sigmas * filtered) and 4.0 < filtered < 6.1
    noise_free = CovertGuard(Spy(CFG, [[0, 0]] * 3), covert_once="plausible")
    assert noise_free.covert_now(just_over)[0] == pytest.approx(scenario.step_divergence(just_over, CFG)[0])
    with pytest.raises(ConfigError, match="covert_once must be one of estimate, plausible"):
        CovertGuard(Spy(CFG, [[0, 0]] * 3), covert_once="maybe")
    assert guard_options({"covert_once": "plausible"}) == {"covert_once": "plausible"}


def test_hunters_at_rest_are_offered_turns_on_the_spot():
    """A vehicle starts slowly and turns round in about 2.6 decisions: held candidates from rest
    barely free a hunter facing a wall. At rest (and only then) the half-speed candidates become
    "turn to the bearing on the spot, then drive at full speed"."""
    guard = CovertGuard(Spy(CFG, [[0, 0]] * 3))
    states = np.zeros((1, 3, 8))
    states[0, 1, U] = CFG.world.hunter_max_speed                         # hunter 1 is moving
    first, later = guard.predictor.candidates(np.zeros((1, 3, 2)), states, guard.headings)
    H = guard.headings
    half = slice(2 + H, 2 + 2 * H)
    assert (first[0, [0, 2], half, 1] == -1.0).all() and (later[0, [0, 2], half, 1] == 1.0).all()
    assert (first[0, 1, half, 1] == 0.0).all() and (later[0, 1, half, 1] == 0.0).all()
    np.testing.assert_array_equal(first[..., :2 + H, :], later[..., :2 + H, :])  # the rest are held


def test_joint_plans_that_drive_teammates_through_each_other_are_not_offered():
    """Each candidate is predicted alone, so the search judges joint plans: a hunter may move up
    to where its teammate is now if the teammate moves off, not if it stays (the world would stop
    it at contact, and the plan's predicted D would be a fiction)."""
    guard = CovertGuard(Spy(CFG, [[0, 0]] * 3))
    start = np.array([[[600.0, 600.0], [600.0, 590.0], [300.0, 300.0]]])
    pos = np.repeat(start[:, :, None], 2, axis=2)                         # candidate 0: stay
    pos[0, 0, 1], pos[0, 1, 1] = [600.0, 612.0], [600.0, 598.0]           # candidate 1: both north
    ok = guard.apart(pos, start).reshape(2, 2, 2)                        # [hunter 0, hunter 1, hunter 2]
    assert ok[0, 0].all() and ok[1, 0].all() and ok[1, 1].all()
    assert not ok[0, 1].any()                                             # into the teammate that stays


def test_a_pair_pinned_on_a_wall_is_freed():
    """OMAR, paper preset seed 2, episode 27 (2026-12-18): the jammer and a transmitter at rest 10 m
    apart on the east wall, facing each other, while the target walks off south along the wall;
    the guard of 2026-12-18 held them there for 140 decisions (each predicted driving through the
    other). Now the jammer goes after the target."""
    world = HuntWorld(CFG, batch_size=1)
    world.reset(seed=0)
    world.vehicles[0] = 0.0
    for i, (x, y, psi) in enumerate([(1198.5, 539.5, -np.pi / 2), (1200.0, 529.6, np.pi / 2),
                                     (1064.0, 0.0, np.pi), (1200.0, 276.0, -np.pi / 2)]):
        world.vehicles[0, i, X], world.vehicles[0, i, Y] = x, y
        world.vehicles[0, i, PSI] = world.vehicles[0, i, PSI_REF] = psi
    into_wall = np.array([[[0.28, 1.0], [0.26, 0.8], [0.0, 0.7]]])       # what OMAR proposed
    guard = CovertGuard(Spy(CFG, into_wall))
    guard.reset(1)
    guard.assume_covert_once()
    south = np.array([[-0.5, 1.0]])
    start = world.hunter_positions()[0, 0].copy()
    for _ in range(10):
        world.step(guard.act(world.hunter_observations()), south)
    assert start[1] - world.hunter_positions()[0, 0, 1] > 15.0, world.hunter_positions()


def test_no_formation_is_covert_against_a_target_no_hunter_senses():
    """docs/log/guard.md, blind steps: an unsensed target is beyond R_1 of the jammer, and there every
    transmitter would need to be farther from it than most of the arena allows."""
    cfg = EnvConfig()
    r1 = cfg.world.sensing_radius
    assert scenario.CovertRadius(cfg)(r1) > 0.8 * np.sqrt(2) * cfg.world.arena_size
    phi = np.linspace(0.0, 2 * np.pi, 72, endpoint=False)
    for spread in (30.0, 120.0, 600.0):            # transmitters north and south of the jammer
        hunters = np.array([[0.0, 0.0], [0.0, spread], [0.0, -spread]])
        target = (r1 + spread) * np.c_[np.cos(phi), np.sin(phi)]   # >= R_1 from every hunter
        distances = np.linalg.norm(target[:, None] - hunters, axis=-1)
        assert distances.min() >= r1 - 1e-9
        assert scenario.step_divergence(distances, cfg).min() > 5 * covert_bound(cfg.covert.epsilon)


def test_a_blind_guard_waits_or_guards_against_the_worst_unsensed_place():
    """Hunters bunched in one corner, the target in the opposite one, unsensed for longer than the
    guard's memory: ``blind=wait`` (the default) leaves the target unknown and the proposal alone;
    ``blind=worst`` scores the step at the grid point, beyond R_1 of every hunter, where D is highest."""
    cfg = EnvConfig().override(["world.num_obstacles=0"])
    world = HuntWorld(cfg, batch_size=1)
    world.reset(seed=0)
    world.vehicles[0] = 0.0
    world.vehicles[0, :3, X] = world.vehicles[0, :3, Y] = [60.0, 100.0, 140.0]
    world.vehicles[0, 3, X] = world.vehicles[0, 3, Y] = 1150.0
    still = np.tile([[0.0, -1.0]], (1, 3, 1))
    for blind in ("wait", "worst"):
        g = CovertGuard(Spy(cfg, still), blind=blind, memory=0)
        g.reset(1)
        out = g.act(world.hunter_observations())
        if blind == "wait":
            assert np.isnan(g.predicted_target).all() and TIERS[g.tier[0]] == "blind"
            np.testing.assert_array_equal(out, still)
            continue
        where = g.predicted_target[0]
        hunters = world.vehicles[0, :3, :2]
        assert np.linalg.norm(hunters - where, axis=-1).min() >= cfg.world.sensing_radius
        assert np.isfinite(g.proposed_divergence[0]) and TIERS[g.tier[0]] != "blind"
        assert g.stats["blind"] == 1  # still counted as a decision without a sensed target
    with pytest.raises(ConfigError, match="blind must be one of wait, worst"):
        CovertGuard(Spy(CFG, [[0, 0]] * 3), blind="guess")


def test_guide_planner_sets_a_guided_planners_radius_to_the_guards_worst_case():
    """``guide_planner=true``: a planner with D-guided sampling plans at the guard's own radius (3 m
    without noise, the filter's error in quadrature under noise), as the guard's own copy (the
    planner given is not written into); a policy without guidance is left as it is; a radius given
    that differs is a one-line error, not silently replaced."""
    planner = Spy(CFG, actions=np.zeros((1, 3, 2)))
    planner.covert_guidance, planner.covert_guidance_radius = 1000.0, 0.0
    guard = CovertGuard(planner, guide_planner=True)
    assert guard.policy.covert_guidance_radius == guard.target_uncertainty == 3.0
    assert guard.policy is not planner and planner.covert_guidance_radius == 0.0
    noisy = CovertGuard(planner, NOISY, guide_planner=True)
    assert noisy.policy.covert_guidance_radius == noisy.target_uncertainty > 6.0
    unguided = Spy(CFG, actions=np.zeros((1, 3, 2)))
    unguided.covert_guidance, unguided.covert_guidance_radius = 0.0, 0.0
    assert CovertGuard(unguided, guide_planner=True).policy is unguided
    CovertGuard(make_hunter_policy("covert", CFG), guide_planner=True)  # no planner: nothing to guide
    planner.covert_guidance_radius = 9.6
    with pytest.raises(ConfigError, match="guide_planner.*drop one"):
        CovertGuard(planner, guide_planner=True)
    assert guard_options({"guide_planner": "true"}) == {"guide_planner": True}


def test_by_default_a_planner_is_guided_at_the_guards_radius_under_noise_only():
    """``guide_planner`` left out: off without sensing noise (the planner as given), on under it (the
    planner plans at the guard's 1-sigma worst case, the width for a policy that plans covertly);
    a radius the planner was given by hand is kept rather than an error; false turns it off."""
    planner = Spy(CFG, actions=np.zeros((1, 3, 2)))
    planner.covert_guidance, planner.covert_guidance_radius = 1000.0, 0.0
    planner.plans_covertly = True
    quiet = CovertGuard(planner)
    assert not quiet.guide_planner and quiet.policy is planner
    noisy = CovertGuard(planner, NOISY)
    assert noisy.guide_planner and noisy.target_sigmas == 1.0
    assert noisy.policy.covert_guidance_radius == noisy.target_uncertainty and planner.covert_guidance_radius == 0.0
    planner.covert_guidance_radius = 9.6  # by hand (--plan-opt): kept
    kept = CovertGuard(planner, NOISY)
    assert not kept.guide_planner and kept.policy.covert_guidance_radius == 9.6
    assert not CovertGuard(Spy(NOISY, [[0, 0]] * 3)).guide_planner  # nothing to guide
    planner.covert_guidance_radius = 0.0
    off = CovertGuard(planner, NOISY, guide_planner=False)
    assert not off.guide_planner and off.policy.covert_guidance_radius == 0.0


