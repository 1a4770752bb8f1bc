"""Components by name (``--set controller=lampc``): the section replaced by that component's
preset for the plant, refusals in one line naming the override, and explicit paths that do
not exist never run a shipped scenario."""

from __future__ import annotations

import json
from pathlib import Path

import yaml
from click.testing import CliRunner

from conftest import SCENARIOS
from rampc_cli.cli import cli
from rampc_cli.config.errors import ScenarioError
from rampc_cli.config.load import load_model
from rampc_cli.scenario import Scenario, load_scenario


def test_controller_by_name_takes_the_shipped_preset_for_this_plant():
    scn = load_scenario(str(SCENARIOS / "crane_nmpc.yaml"), ["controller=lampc"])
    preset = load_scenario(str(SCENARIOS / "crane_lampc.yaml")).resolved()["controller"]
    assert scn.controller.type == "lampc"
    assert scn.resolved()["controller"] == preset
    assert scn.plant == load_scenario(str(SCENARIOS / "crane_nmpc.yaml")).plant  # the rest stays


def test_a_swapped_controller_runs(tmp_path):
    res = CliRunner().invoke(cli, ["run", "crane_nmpc", "--set", "controller=lampc", "--duration", "0.5",
                                   "--rerun", "off", "-q", "--out", str(tmp_path)])
    assert res.exit_code == 0, res.output
    run = Path(res.stdout.strip().splitlines()[-1])
    resolved = yaml.safe_load((run / "scenario.yaml").read_text())
    assert resolved["controller"]["type"] == "lampc" and resolved["plant"]["type"] == "crane"
    assert json.loads((run / "manifest.json").read_text())["status"] == "completed"


def test_a_component_the_plant_cannot_take_is_one_line_naming_why():
    res = CliRunner().invoke(cli, ["run", "crane_nmpc", "--set", "controller=tube", "--rerun", "off"])
    assert res.exit_code == 2
    lines = res.output.strip().splitlines()
    assert len(lines) == 1 and lines[0].startswith("--set controller=tube: tube needs a linear plant")
    assert "'crane' does not provide it" in lines[0]
    res = CliRunner().invoke(cli, ["run", "crane_nmpc", "--set", "controller=lamp"])
    assert res.exit_code == 2 and "did you mean lampc" in res.output and res.output.count("\n") == 1


def test_changing_only_the_type_says_how_to_swap_the_whole_section():
    try:
        load_scenario(str(SCENARIOS / "aircraft_nmpc.yaml"), ["controller.type=lampc"])
    except ScenarioError as err:
        text = str(err)
    else:
        raise AssertionError("controller.type=lampc on aircraft_nmpc should not validate")
    assert "--set controller.type=lampc: this changes only the type" in text
    assert "use --set controller=lampc" in text


def test_problems_in_an_expanded_override_name_the_override_as_typed():
    text = (SCENARIOS / "aircraft_nmpc.yaml").read_text()
    try:
        load_model(Scenario, text, "f.yaml", [('controller={"type": "nmpc", "horizon": "long"}',
                                               "controller=mine")])
    except ScenarioError as err:
        lines = [str(p) for p in err.problems]
    assert any(line.startswith("--set controller=mine: controller.") for line in lines), lines
    assert not any(line.startswith("f.yaml") and "horizon" in line for line in lines)


def test_an_explicit_path_that_does_not_exist_is_an_error_not_a_shipped_scenario(tmp_path, monkeypatch):
    monkeypatch.chdir(tmp_path)
    for arg in ("aircraft_nmpc.yml", "aircraft_nmpc.yaml", "sub/aircraft_nmpc"):
        res = CliRunner().invoke(cli, ["run", arg, "--rerun", "off"])
        assert res.exit_code == 2 and "no such file" in res.output, arg
        assert not (tmp_path / "runs").exists()
    res = CliRunner().invoke(cli, ["run", "aircraft_nmcp"])
    assert res.exit_code == 2 and "did you mean aircraft_nmpc" in res.output


def test_seed_and_duration_problems_name_the_option_as_typed():
    for args, start in ((["--seed", "-1"], "--seed -1: seed:"), (["--duration", "-2"], "--duration -2.0: duration:"),
                        (["--set", "seed=-1"], "--set seed=-1: seed:")):
        res = CliRunner().invoke(cli, ["run", "aircraft_nmpc", *args])
        assert res.exit_code == 2 and res.output.startswith(start), res.output
