"""Configuration validation, YAML round trip, and the ``covert-hunt`` command line."""

import dataclasses
import json

import pytest
import yaml

from covert_hunt import cli
from covert_hunt.config import ConfigError, EnvConfig, describe


# ------------------------------------------------------------------------ config
def test_unknown_section():
    with pytest.raises(ConfigError, match=r"unknown config section 'wrld'.*world"):
        EnvConfig().override(["wrld.num_hunters=3"])
    with pytest.raises(ConfigError, match="unknown config section 'bogus'"):
        EnvConfig.from_dict({"bogus": {"a": 1}})


def test_unknown_key_names_it_and_suggests_the_near_one():
    with pytest.raises(ConfigError) as exc:
        EnvConfig().override(["world.num_huntrs=4"])
    msg = str(exc.value)
    assert "world.num_huntrs" in msg and "did you mean 'world.num_hunters'" in msg
    with pytest.raises(ConfigError, match="covert.epsilonn.*covert.epsilon"):
        EnvConfig.from_dict({"covert": {"epsilonn": 0.1}})
    # Nothing near: the section's keys are listed instead.
    with pytest.raises(ConfigError, match="keys of 'reward'.*lam"):
        EnvConfig().override(["reward.zzzzzz=1"])


@pytest.mark.parametrize("assignment, needle", [
    ("world.current=1", "must be true or false"),
    ("world.current=maybe", "must be true or false"),
    ("world.num_hunters=3.5", "must be an integer"),
    ("world.num_hunters=true", "must be an integer"),
    ("world.max_steps=many", "must be an integer"),
    ("world.arena_size=big", "must be a number"),
    ("world.arena_size=false", "must be a number"),
    ("covert.detector=psychic", "must be one of"),
])
def test_wrong_type(assignment, needle):
    with pytest.raises(ConfigError, match=needle) as exc:
        EnvConfig().override([assignment])
    assert assignment.split("=")[0] in str(exc.value)


def test_int_accepted_for_float_and_converted():
    cfg = EnvConfig().override(["world.arena_size=1000", "world.current=true"])
    assert cfg.world.arena_size == 1000.0 and isinstance(cfg.world.arena_size, float)
    assert cfg.world.current is True


def test_exponent_notation_floats_accepted():
    cfg = EnvConfig().override(["world.hunter_max_accel=1e-3", "world.arena_size=1.5e3"])
    assert cfg.world.hunter_max_accel == pytest.approx(1e-3)
    assert cfg.world.arena_size == pytest.approx(1500.0)


@pytest.mark.parametrize("assignment, shown", [
    ("world.num_hunters=50", "allowed [2, 15]"),
    ("world.num_hunters=1", "allowed [2, 15]"),
    ("covert.epsilon=0", "allowed (0.0, 1.0]"),
    ("acoustics.spreading=2.5", "allowed [1.0, 2.0]"),
    ("world.arena_size=.inf", "must be finite"),
])
def test_out_of_range(assignment, shown):
    with pytest.raises(ConfigError) as exc:
        EnvConfig().override([assignment])
    msg = str(exc.value)
    assert shown in msg and assignment.split("=")[0] in msg


def test_range_edges_are_inclusive_unless_open():
    assert EnvConfig().override(["world.num_hunters=15"]).world.num_hunters == 15
    assert EnvConfig().override(["covert.epsilon=1.0"]).covert.epsilon == 1.0


def test_cross_field_rules():
    with pytest.raises(ConfigError, match="obstacle_radius_min must not exceed"):
        EnvConfig().override(["world.obstacle_radius_min=60", "world.obstacle_radius_max=50"])
    with pytest.raises(ConfigError, match="whole multiple of dynamics.dt"):
        EnvConfig().override(["dynamics.dt=0.3"])
    with pytest.raises(ConfigError, match="must not exceed world.decision_period"):
        EnvConfig().override(["dynamics.dt=5", "world.decision_period=2"])
    with pytest.raises(ConfigError, match="start_x/start_y"):
        EnvConfig().override(["world.start_x=5000"])
    with pytest.raises(ConfigError, match="start circle .* leaves the 1200.0 m arena"):
        EnvConfig().override(["world.start_spread=900"])
    with pytest.raises(ConfigError, match="under half the arena"):
        EnvConfig().override(["world.obstacle_radius_min=4000", "world.obstacle_radius_max=5000"])
    assert EnvConfig().override(["dynamics.dt=0.1"]).dynamics.dt == 0.1


def test_malformed_overrides():
    with pytest.raises(ConfigError, match="section.key=value"):
        EnvConfig().override(["world.num_hunters"])
    with pytest.raises(ConfigError, match="must be section.key"):
        EnvConfig().override(["a.b.c=1"])


def test_override_returns_a_copy():
    base = EnvConfig()
    new = base.override(["world.num_hunters=5", "reward.lam=3"])
    assert new.world.num_hunters == 5 and new.reward.lam == 3.0
    assert base.world.num_hunters == 3 and base.reward.lam == 20.0
    with pytest.raises(ConfigError):
        base.override(["world.num_hunters=99"])
    assert base.world.num_hunters == 3


def test_yaml_round_trip(tmp_path):
    cfg = EnvConfig().override(["world.num_hunters=4", "world.current=true", "covert.epsilon=0.05",
                                "covert.detector=sequential", "dynamics.dt=0.25"])
    path = tmp_path / "cfg.yaml"
    path.write_text(yaml.safe_dump(cfg.to_dict(), sort_keys=False))
    back = EnvConfig.from_yaml(path)
    assert back == cfg
    assert back.to_dict() == cfg.to_dict()
    assert json.loads(back.to_json()) == cfg.to_dict()


def test_partial_yaml_keeps_defaults(tmp_path):
    path = tmp_path / "partial.yaml"
    path.write_text("world:\n  num_hunters: 5\nreward:\n  nu: 2.5\n")
    cfg = EnvConfig.from_yaml(path)
    assert cfg.world.num_hunters == 5 and cfg.reward.nu == 2.5
    assert cfg.world.arena_size == EnvConfig().world.arena_size
    empty = tmp_path / "empty.yaml"
    empty.write_text("")
    assert EnvConfig.from_yaml(empty) == EnvConfig()


def test_stored_config_keeps_the_rule_it_was_made_under():
    """A dataset or run written before world.wall_block_distance and world.contact_checks existed
    was made with walls blocking within R_2 and contacts once per decision; a config a user
    writes takes today's defaults."""
    old = EnvConfig().to_dict()
    del old["world"]["wall_block_distance"]
    del old["world"]["contact_checks"]
    assert EnvConfig.from_stored(old).world.wall_block_distance == old["world"]["attack_radius"] == 150.0
    assert EnvConfig.from_stored(old).world.contact_checks == "decision"
    assert EnvConfig.from_dict(old).world.wall_block_distance == 8.0
    assert EnvConfig.from_dict(old).world.contact_checks == "substep"
    assert EnvConfig.from_stored(EnvConfig().to_dict()) == EnvConfig()
    assert "wall_block_distance" not in old["world"] and "contact_checks" not in old["world"]  # left as it was


def test_bad_yaml_file(tmp_path):
    path = tmp_path / "bad.yaml"
    path.write_text("world: [unclosed\n  num_hunters: 3\n")
    with pytest.raises(ConfigError, match="not valid YAML") as exc:
        EnvConfig.from_yaml(path)
    assert "\n" not in str(exc.value)
    binary = tmp_path / "binary.yaml"
    binary.write_bytes(b"\x89PNG\r\n\x1a\n\xff\xfe\x00")
    with pytest.raises(ConfigError, match="not UTF-8"):
        EnvConfig.from_yaml(binary)
    assert cli.main(["simulate", "--config", str(binary), "--out", str(tmp_path / "x")]) == 2
    listed = tmp_path / "list.yaml"
    listed.write_text("- 1\n- 2\n")
    with pytest.raises(ConfigError, match="mapping"):
        EnvConfig.from_yaml(listed)
    flat = tmp_path / "flat.yaml"
    flat.write_text("world: 3\n")
    with pytest.raises(ConfigError, match="mapping"):
        EnvConfig.from_yaml(flat)


def test_yaml_values_are_validated(tmp_path):
    path = tmp_path / "range.yaml"
    path.write_text("world:\n  num_hunters: 40\n")
    with pytest.raises(ConfigError, match="out of range"):
        EnvConfig.from_yaml(path)


def test_missing_file(tmp_path):
    with pytest.raises(ConfigError, match="not found"):
        EnvConfig.from_yaml(tmp_path / "nope.yaml")


def test_describe_covers_every_field():
    rows = describe()
    keys = [k for k, _, _ in rows]
    flat = {f"{s}.{k}" for s, sec in dataclasses.asdict(EnvConfig()).items() for k in sec}
    assert set(keys) == flat and len(keys) == len(flat)
    assert all(doc for _, _, doc in rows)


# --------------------------------------------------------------------------- CLI
def test_simulate_writes_run_folder(tmp_path, capsys):
    out = tmp_path / "run"
    code = cli.main(["simulate", "--episodes", "3", "--out", str(out), "--no-gif", "--quiet",
                     "--set", "world.max_steps=60"])
    assert code == 0
    for name in ("trajectory.png", "kl_per_step.png", "metrics.json", "config.yaml", "provenance.json"):
        assert (out / name).is_file() and (out / name).stat().st_size > 0, name
    assert not (out / "hunt.gif").exists()
    assert (out / "trajectory.png").read_bytes()[:8] == b"\x89PNG\r\n\x1a\n"
    metrics = json.loads((out / "metrics.json").read_text())
    assert metrics["episodes"] == 3
    assert 0.0 <= metrics["success_rate"] <= 1.0
    assert 0.0 <= metrics["violation_rate"] <= 1.0
    assert EnvConfig.from_yaml(out / "config.yaml").world.max_steps == 60
    prov = json.loads((out / "provenance.json").read_text())
    assert prov["env_id"] == "covert_hunt_v0"
    assert prov["arguments"]["episodes"] == 3
    printed = capsys.readouterr().out
    assert "success rate" in printed


def test_simulate_writes_gif(tmp_path, capsys):
    out = tmp_path / "gif"
    argv = ["simulate", "--episodes", "2", "--out", str(out), "--quiet", "--hunters", "greedy",
            "--target", "stationary", "--set", "world.max_steps=40"]
    assert cli.main(argv) == 0
    assert (out / "hunt.gif").read_bytes()[:6] in (b"GIF87a", b"GIF89a")
    # a second simulation into the same folder is refused, then replaces every file (no stale GIF)
    assert cli.main(argv + ["--no-gif"]) == 2
    err = capsys.readouterr().err
    assert "holds an earlier simulation" in err and "--overwrite" in err and err.count("\n") == 1
    assert cli.main(argv + ["--no-gif", "--overwrite"]) == 0
    assert not (out / "hunt.gif").exists() and (out / "metrics.json").exists()


def test_folders_given_for_files_are_named(tmp_path, capsys):
    assert cli.main(["simulate", "--config", str(tmp_path), "--out", str(tmp_path / "x")]) == 2
    assert "is a folder; pass a YAML file" in capsys.readouterr().err
    assert cli.main(["dataset-info", str(tmp_path)]) == 2
    assert "is a folder; pass the .h5 file" in capsys.readouterr().err


def test_interrupt_is_one_line_naming_the_resume_command(monkeypatch, capsys):
    def interrupted(args):
        raise KeyboardInterrupt

    parser = cli.build_parser
    monkeypatch.setattr(cli, "build_parser", lambda: _with_func(parser(), interrupted))
    assert cli.main(["train", "bc", "--dataset", "d.h5", "--out", "runs/x"]) == 130
    err = capsys.readouterr().err
    assert err.count("\n") == 1 and "the last checkpoint is kept" in err
    assert "rerun `covert-hunt train bc --dataset d.h5 --out runs/x` to resume" in err
    assert cli.main(["simulate", "--out", "runs/x"]) == 130
    assert "nothing was written" in capsys.readouterr().err


def _with_func(parser, func):
    for action in parser._subparsers._group_actions:
        for sub in action.choices.values():
            sub.set_defaults(func=func)
    return parser


@pytest.mark.parametrize("argv", [
    ["simulate", "--set", "world.num_huntrs=4"],
    ["simulate", "--set", "world.num_hunters=99"],
    ["simulate", "--set", "nonsense"],
    ["simulate", "--episodes", "0"],
    ["config", "--set", "covert.epsilon=-1"],
])
def test_bad_arguments_exit_2_with_one_line(argv, tmp_path, capsys):
    code = cli.main([*argv, "--out", str(tmp_path / "x"), "--quiet"] if argv[0] == "simulate" else argv)
    assert code == 2
    err = capsys.readouterr().err
    lines = err.strip().splitlines()
    assert len(lines) == 1 and lines[0].startswith("covert-hunt: error:")
    assert "Traceback" not in err
    assert not (tmp_path / "x").exists()


def test_bad_config_file_exit_2(tmp_path, capsys):
    bad = tmp_path / "bad.yaml"
    bad.write_text("world: {num_hunters: [\n")
    for path in (bad, tmp_path / "missing.yaml"):
        assert cli.main(["config", "--config", str(path)]) == 2
        err = capsys.readouterr().err.strip().splitlines()
        assert len(err) == 1 and err[0].startswith("covert-hunt: error:")


def test_config_subcommand_lists_keys(capsys):
    assert cli.main(["config", "--set", "world.num_hunters=4"]) == 0
    out = capsys.readouterr().out
    for key, _, _doc in describe():
        assert key in out
    line = next(line for line in out.splitlines() if line.startswith("world.num_hunters"))
    assert " 4 " in line


def test_config_subcommand_yaml(capsys, tmp_path):
    assert cli.main(["config", "--yaml", "--set", "covert.epsilon=0.05"]) == 0
    data = yaml.safe_load(capsys.readouterr().out)
    assert data["covert"]["epsilon"] == 0.05
    assert EnvConfig.from_dict(data) == EnvConfig().override(["covert.epsilon=0.05"])
