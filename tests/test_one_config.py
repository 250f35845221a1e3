"""One configuration for every arm: the plain command's agent and budget depend on the arm's
shape (its joint count) only, never on its file name, and --print-config shows them."""

import json
import shutil

import pytest

from agents import DDPGConfig
from arm_mj import train as train_cli
from arm_mj.env.registration import LINKS
from arm_mj.run.config import STEPS_PER_JOINT, TrainConfig, arm_joints, default_agent_config, default_steps


def _printed(capsys, *argv) -> dict:
    assert train_cli.main([*argv, "--print-config"]) == 0
    return json.loads(capsys.readouterr().out)


def test_the_budget_is_one_formula_of_the_joints():
    assert [default_steps(n) for n in range(2, 9)] == [STEPS_PER_JOINT * (n - 1) for n in range(2, 9)]
    for model, n in LINKS.items():
        assert TrainConfig(model=model).resolved().total_steps == STEPS_PER_JOINT * (n - 1)
    with pytest.raises(ValueError, match="n_joints must be a whole number"):
        default_steps(0)


def test_every_arm_and_mode_trains_the_same_agent(capsys):
    agents = {json.dumps(_printed(capsys, "--model", model, "--mode", mode)["agent"], sort_keys=True)
              for model in LINKS for mode in ("kinematic", "position", "torque")}
    assert len(agents) == 1
    assert DDPGConfig.from_dict(json.loads(agents.pop())) == DDPGConfig() == default_agent_config()


def test_a_generated_arm_resolves_as_the_bundled_one_whatever_its_name(tmp_path, capsys):
    from arm_mj import generate

    mine = tmp_path / "my_arm.xml"
    assert generate.main(["--links", "5", "--out", str(mine)]) == 0
    capsys.readouterr()
    misnamed = tmp_path / "two_link.xml"  # a 5-link arm under another arm's name
    shutil.copy(mine, misnamed)
    bundled = _printed(capsys, "--model", "five_link", "--mode", "torque")
    for path in (mine, misnamed):
        assert arm_joints(str(path)) == 5
        printed = _printed(capsys, "--model", str(path), "--mode", "torque")
        assert printed["agent"] == bundled["agent"]
        assert printed["run"]["total_steps"] == bundled["run"]["total_steps"] == 4 * STEPS_PER_JOINT


def test_print_config_shows_the_user_s_flags_over_the_defaults(capsys):
    printed = _printed(capsys, "--model", "three_link", "--gamma", "0.8", "--total-steps", "1234")
    assert printed["agent"]["gamma"] == 0.8 and printed["run"]["total_steps"] == 1234
    assert printed["run"]["out"] == "runs/three_link-kinematic-random-s0"
