"""The shipped configs/ read back through ``--config`` as documented."""

from pathlib import Path

import yaml

from covert_hunt.cli import main
from covert_hunt.config import EnvConfig

CONFIGS = Path(__file__).resolve().parents[1] / "configs"


def test_the_paper_config_is_the_package_default():
    """A changed default must be written into configs/paper.yaml (the file says how)."""
    assert EnvConfig.from_yaml(CONFIGS / "paper.yaml") == EnvConfig()


def test_the_scenario_configs_change_only_what_they_name():
    current = EnvConfig.from_yaml(CONFIGS / "ocean_current.yaml")
    assert current == EnvConfig().override(["world.current=true"]) and current != EnvConfig()
    sequential = EnvConfig.from_yaml(CONFIGS / "sequential_detector.yaml")
    assert sequential == EnvConfig().override(["covert.detector=sequential"])
    noisy = EnvConfig.from_yaml(CONFIGS / "noisy_sensing.yaml")
    assert noisy == EnvConfig().override(["sensing.target_noise=10", "sensing.target_sensors=3",
                                          "sensing.dropout=0.05"])


def test_config_yaml_reads_back_with_each_key_commented(tmp_path, capsys):
    assert main(["config", "--yaml", "--set", "world.max_steps=120"]) == 0
    text = capsys.readouterr().out
    assert "  max_steps: 120  # " in text
    (tmp_path / "c.yaml").write_text(text)
    assert yaml.safe_load(text)["world"]["max_steps"] == 120
    assert EnvConfig.from_yaml(tmp_path / "c.yaml") == EnvConfig().override(["world.max_steps=120"])
