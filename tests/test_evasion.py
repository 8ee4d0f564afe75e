"""The alert-gated target (config.EvasionConfig, world/evasion.py): the world caps the target's
speed by what its detector has heard, whatever its policy commands."""

import numpy as np
import pytest

from covert_hunt.config import ConfigError, EnvConfig
from covert_hunt.physics.dynamics import PSI, PSI_REF, U, V, X, Y
from covert_hunt.world import HuntWorld

GATED = EnvConfig().override(["world.num_obstacles=0", "evasion.gate=alarm", "evasion.patrol_speed=0.1",
                              "evasion.sprint_speed=0.4", "evasion.sprint_budget=400", "covert.detector=sequential",
                              "covert.sequential_threshold=6.9"])


def _placed(cfg, hunters, target=(600.0, 600.0)):
    """One episode with the hunters at ``hunters`` (M, 2) [m] and the target at ``target``, at rest."""
    world = HuntWorld(cfg, batch_size=1)
    world.reset(seed=0)
    world.vehicles[0] = 0.0
    for i, (x, y) in enumerate([*hunters, target]):
        world.vehicles[0, i, X], world.vehicles[0, i, Y] = x, y
    world.vehicles[0, :, PSI] = world.vehicles[0, :, PSI_REF] = 0.0
    return world


def _run(world, decisions):
    """The target commands full speed east, the hunters stop; the target's speed after each decision."""
    hunters = np.tile([0.0, -1.0], (1, world.M, 1))
    speeds, alarmed = [], []
    for _ in range(decisions):
        world.step(hunters, np.array([[0.0, 1.0]]))
        speeds.append(float(np.hypot(world.vehicles[0, world.M, U], world.vehicles[0, world.M, V])))
        alarmed.append(bool(world.speed_gate.alarmed[0]))
    return np.array(speeds), np.array(alarmed)


def test_a_target_that_hears_nothing_stays_at_its_patrol_speed():
    """A covert formation (the jammer near the target, the transmitters far): no detection, so the
    target, commanding full speed, never goes faster than its patrol."""
    world = _placed(GATED, [(330.0, 600.0), (800.0, 100.0), (800.0, 1100.0)], target=(300.0, 600.0))
    assert world.step(np.tile([0.0, -1.0], (1, 3, 1)), np.zeros((1, 2)))[3].covert_ok[0]
    speeds, alarmed = _run(world, 40)
    assert not alarmed.any()
    assert speeds.max() <= 0.1 + 1e-6 and speeds[-1] > 0.09


def test_a_loud_formation_raises_the_alarm_and_the_target_sprints_within_its_budget():
    """Transmitters 30 m from the target and the jammer far: detected at once; the target then
    sprints faster than it can sustain, for the budget (400 s = 20 decisions), and slows to
    world.target_max_speed after."""
    world = _placed(GATED, [(100.0, 1100.0), (570.0, 600.0), (600.0, 570.0)])
    speeds, alarmed = _run(world, 60)
    first = int(np.argmax(alarmed))
    assert alarmed[first:].all() and first < 5  # the alarm lasts the episode
    assert speeds[: first + 1].max() <= 0.1 + 1e-6  # unaware until it heard them
    assert speeds[first + 1: first + 21].max() > GATED.world.target_max_speed + 0.05  # a sprint
    assert np.isclose(world.speed_gate.sprint_left[0], 0.0) or world.speed_gate.sprint_left[0] < 0
    assert speeds[-5:].max() <= GATED.world.target_max_speed + 1e-6  # spent: what it can sustain


def test_the_gate_is_off_by_default_and_stored_only_when_on():
    cfg = EnvConfig()
    assert not cfg.evasion.gated and "evasion" not in cfg.to_dict() and HuntWorld(cfg, 1).speed_gate is None
    gated = EnvConfig.from_yaml("configs/alert_gated.yaml")
    assert gated.evasion.gated and gated.to_dict()["evasion"]["sprint_speed"] == 0.4
    assert EnvConfig.from_stored(gated.to_dict()) == gated
    with pytest.raises(ConfigError, match="patrol_speed <= world.target_max_speed <= evasion.sprint_speed"):
        EnvConfig().override(["evasion.gate=alarm", "evasion.sprint_speed=0.15"])


def test_the_gap_seeker_runs_for_the_widest_gap_at_full_speed():
    """Two hunters it hears, due east and due north of it at the arena's centre (no centre pull, no
    wall within reach): it heads south-west, the bisector of the 270-degree gap, at full speed."""
    from covert_hunt.policies import make_target_policy

    cfg = GATED
    world = _placed(cfg, [(700.0, 600.0), (600.0, 700.0), (100.0, 100.0)], target=(600.0, 600.0))
    world.step(np.tile([0.0, -1.0], (1, 3, 1)), np.zeros((1, 2)))  # the sonar hears the two near ones
    action = make_target_policy("gap-seeker", cfg).act(world.target_observation())[0]
    heading = np.degrees(np.pi * action[0])
    assert abs(((heading - (-135.0)) + 180.0) % 360.0 - 180.0) < 5.0 and action[1] == pytest.approx(1.0)
