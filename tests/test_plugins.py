"""Plugins (rampc_cli.registry.load_plugin_file, load_entry_points): the example plugin of
examples/plugin/ loaded by ``--plugin FILE.py`` and by entry point (a ``*.dist-info`` on
the path, which is what importlib.metadata reads: no pip, no network), run, read back; a
scenario cannot make rampc import code; a broken plugin is one line, exit 2.

Every case runs the CLI in a subprocess: the plugins a process loads stay loaded, and the
rest of the test session must not see them."""

from __future__ import annotations

import os
import shutil
import subprocess
from pathlib import Path

import numpy as np
import pytest

from conftest import ROOT, rampc_cmd
from rampc_cli.record.mcap_read import read_mcap

PLUGIN = ROOT / "examples" / "plugin"
MODULE = PLUGIN / "rampc_vanderpol.py"
SCENARIO = PLUGIN / "vanderpol_nmpc.yaml"


def cli(*args, env=None, cwd=None):
    full = {**os.environ, **(env or {})}
    full.pop("RAMPC_PLUGINS", None) if "RAMPC_PLUGINS" not in (env or {}) else None
    return subprocess.run(rampc_cmd(*args), capture_output=True, text=True, env=full, cwd=cwd)


def one_line(res) -> str:
    assert res.returncode == 2, (res.returncode, res.stdout, res.stderr)
    lines = res.stderr.strip().splitlines()
    assert len(lines) == 1 and "Traceback" not in res.stderr, res.stderr
    return lines[0]


def _ran(res, out: Path) -> None:
    assert res.returncode == 0, res.stderr
    run_dir = Path(res.stdout.strip().splitlines()[-1])
    assert run_dir.parent.parent == out
    log = read_mcap(run_dir / "log.mcap")
    t, x = log.series("/truth/x", "x")
    assert len(t) > 0 and x[0][0] == pytest.approx(1.5)


def test_without_the_plugin_its_type_is_unknown():
    line = one_line(cli("validate", SCENARIO))
    assert line.startswith(f"{SCENARIO}:7:9: plant.type: unknown type 'vanderpol'")


def test_the_example_plugin_by_file_validates_lists_and_runs(tmp_path):
    assert cli("--plugin", MODULE, "validate", SCENARIO).returncode == 0
    listed = cli("--plugin", MODULE, "list", "plants")
    assert "vanderpol      Forced Van der Pol oscillator" in listed.stdout
    schema = cli("--plugin", MODULE, "schema")
    assert "VanderpolConfig" in schema.stdout
    check = cli("--plugin", MODULE, "check", SCENARIO)
    assert check.returncode == 0 and "vanderpol" in check.stdout, check.stderr
    env = cli("list", "plants", env={"RAMPC_PLUGINS": str(MODULE)})
    assert "vanderpol" in env.stdout
    out = tmp_path / "runs"
    _ran(cli("--plugin", MODULE, "run", SCENARIO, "--duration", "0.3", "--rerun", "off", "-q",
             "--out", out), out)


def _dist_info(site: Path, module_src: Path, group: str = "rampc.plants",
               value: str = "rampc_vanderpol:VanderpolConfig") -> None:
    shutil.copy(module_src, site / module_src.name)
    info = site / "rampc_vanderpol-0.1.0.dist-info"
    info.mkdir()
    (info / "METADATA").write_text("Metadata-Version: 2.1\nName: rampc-vanderpol\nVersion: 0.1.0\n")
    (info / "entry_points.txt").write_text(f"[{group}]\nvanderpol = {value}\n")


def test_the_example_plugin_by_entry_point_runs(tmp_path):
    site = tmp_path / "site"
    site.mkdir()
    _dist_info(site, MODULE)
    env = {"PYTHONPATH": os.pathsep.join([str(site), os.environ.get("PYTHONPATH", "")])}
    assert "vanderpol" in cli("list", "plants", env=env).stdout
    out = tmp_path / "runs"
    _ran(cli("run", SCENARIO, "--duration", "0.3", "--rerun", "off", "-q", "--out", out, env=env), out)


def test_an_entry_point_that_raises_on_import_is_one_line(tmp_path):
    site = tmp_path / "site"
    site.mkdir()
    bad = tmp_path / "rampc_vanderpol.py"
    bad.write_text("import does_not_exist_anywhere\n")
    _dist_info(site, bad)
    env = {"PYTHONPATH": os.pathsep.join([str(site), os.environ.get("PYTHONPATH", "")])}
    line = one_line(cli("list", "plants", env=env))
    assert line.startswith("error: plugin entry point vanderpol = rampc_vanderpol:VanderpolConfig "
                           "(group rampc.plants): raised on import: ModuleNotFoundError"), line


@pytest.mark.parametrize("plant,field,col", [
    ("{type: 'rampc_vanderpol:VanderpolConfig', x0: [1.5, 0.0]}", "plant.type", 9),
    ("{type: vanderpol, module: rampc_vanderpol, x0: [1.5, 0.0]}", "plant.module", 9),
])
def test_a_scenario_naming_a_module_is_refused(tmp_path, plant, field, col):
    path = tmp_path / "s.yaml"
    path.write_text(SCENARIO.read_text().replace("plant:\n  type: vanderpol\n  x0: [1.5, 0.0]",
                                                 f"plant: {plant}"))
    for args in (("validate", path), ("--plugin", MODULE, "validate", path)):
        line = one_line(cli(*args))
        assert f"{path}:6:" in line and f": {field}: " in line, line
        assert "never makes rampc import code" in line and "--plugin" in line


BROKEN = {
    "raises": ("import math\nraise RuntimeError('no licence server')\n",
               "raised on import (line 2): RuntimeError: no licence server"),
    "syntax": ("def broken(:\n", "raised on import (line 1): SyntaxError"),
    "nothing": ("X = 1\n", "declares no rampc_plugins"),
    "x0-outside-X": (MODULE.read_text().replace('return cls(x0=[0.0] * cls.n_states)', '')
                     + "\nVanderpolConfig.example = classmethod(lambda cls: cls(x0=[9.0, 0.0]))\n",
                     "VanderpolConfig fails the plant contract: vanderpol: breaks PlantConfig.example: x0 = [9.0, 0.0] lies outside X"),
    "wrong-name": (MODULE.read_text().replace('control_affine_plant("vanderpol"', 'control_affine_plant("vdp"'),
                   "fails the plant contract: vanderpol: breaks Plant.name: name 'vdp': use the type tag 'vanderpol'"),
    "taken-tag": (MODULE.read_text().replace('Literal["vanderpol"] = "vanderpol"', 'Literal["poly2"] = "poly2"'),
                  "type 'poly2' is already taken (a built-in)"),
}


@pytest.mark.parametrize("case", list(BROKEN))
def test_a_broken_plugin_file_is_refused_with_one_line(tmp_path, case):
    text, message = BROKEN[case]
    path = tmp_path / f"{case.replace('-', '_')}.py"
    path.write_text(text)
    line = one_line(cli("--plugin", path, "validate", SCENARIO))
    assert line.startswith(f"error: plugin {path}: "), line
    assert message in line, line


def test_a_plugin_path_that_is_not_a_python_file_is_one_line(tmp_path):
    line = one_line(cli("--plugin", tmp_path / "missing.py", "list"))
    assert "not a .py file" in line


# --------------------------------------------------------------------------- nested unions

NESTED = PLUGIN / "vanderpol_bryson.yaml"


def _pulse_delta(t, x):
    """Δ of vanderpol_bryson.yaml written out by hand: affine_state [[0, 0], [0.05, 0]] x plus
    the plugin's pulse [0, 0.5]·exp(−((t − 0.5)/0.2)²)."""
    return np.array([0.0, 0.05 * x[0] + 0.5 * np.exp(-(((t - 0.5) / 0.2) ** 2))])


def _nested_run(out: Path, scenario: Path = NESTED, env=None, plugin=True):
    args = ("--plugin", MODULE) if plugin else ()
    res = cli(*args, "run", scenario, "--duration", "1.0", "--rerun", "off", "-q", "--out", out, env=env)
    assert res.returncode == 0, res.stderr
    return read_mcap(Path(res.stdout.strip().splitlines()[-1]) / "log.mcap")


def test_a_plugin_cost_and_disturbance_nest_in_the_builtin_unions_and_run(tmp_path):
    log = _nested_run(tmp_path / "runs")
    t, x = log.series("/truth/x", "x")
    _, d = log.series("/truth/delta", "delta")
    assert np.allclose(d, [_pulse_delta(ti, xi) for ti, xi in zip(t, x)], rtol=1e-12, atol=1e-14)
    assert d[:, 1].max() > 0.4  # the pulse (nested in plus:) really acted
    # bryson with x_scale [1, 1], u_scale [3] is Q = diag(1, 1), R = 1/9: the same run as those weights
    same = tmp_path / "same.yaml"
    same.write_text(NESTED.read_text().replace("{type: bryson, x_scale: [1, 1], u_scale: [3]}",
                                               "{type: quadratic, Q: [1, 1], R: [0.1111111111111111]}"))
    _, x_q = _nested_run(tmp_path / "runs_q", same).series("/truth/x", "x")
    assert np.allclose(x, x_q, rtol=0, atol=1e-7)
    other = tmp_path / "other.yaml"
    other.write_text(NESTED.read_text().replace("u_scale: [3]", "u_scale: [0.3]"))
    _, x_o = _nested_run(tmp_path / "runs_o", other).series("/truth/x", "x")
    assert np.abs(x - x_o).max() > 1e-3  # the cost's own fields decide the weights


def test_the_nested_plugins_by_entry_point(tmp_path):
    site = tmp_path / "site"
    site.mkdir()
    _dist_info(site, MODULE)
    (site / "rampc_vanderpol-0.1.0.dist-info" / "entry_points.txt").write_text(
        "[rampc.plants]\nvanderpol = rampc_vanderpol:VanderpolConfig\n"
        "[rampc.costs]\nbryson = rampc_vanderpol:BrysonCostConfig\n"
        "[rampc.disturbances]\npulse = rampc_vanderpol:PulseConfig\n")
    env = {"PYTHONPATH": os.pathsep.join([str(site), os.environ.get("PYTHONPATH", "")])}
    listed = cli("list", env=env).stdout
    assert "bryson" in listed and "pulse" in listed
    log = _nested_run(tmp_path / "runs", env=env, plugin=False)
    t, x = log.series("/truth/x", "x")
    _, d = log.series("/truth/delta", "delta")
    assert np.allclose(d, [_pulse_delta(ti, xi) for ti, xi in zip(t, x)], rtol=1e-12, atol=1e-14)


def test_without_the_plugin_a_nested_pulse_is_an_unknown_type():
    res = cli("validate", NESTED)
    assert res.returncode == 2 and "Traceback" not in res.stderr
    assert (f"{NESTED}:18:16: disturbance.plus.type: unknown type 'pulse'; known types: none, sinusoid, "
            "affine_state") in res.stderr


COSTS = '''
from typing import Literal
from rampc_cli.config.base import Strict
from rampc_cli.controllers.costs import FlowNormCostConfig


class SoftCostConfig(FlowNormCostConfig):
    """A flow-norm cost with another terminal weight (lampc's kind of cost)."""

    type: Literal["soft"] = "soft"


class OddCostConfig(Strict):
    """A cost that is neither quadratic nor lampc's."""

    type: Literal["odd"] = "odd"

    def stage_numpy(self, x, u, plant=None):
        return (x ** 4).sum(axis=1)


rampc_plugins = {"costs": [SoftCostConfig, OddCostConfig]}
'''


@pytest.mark.parametrize("tag, users", [("soft", "lampc"), ("odd", "none")])
def test_a_plugin_cost_a_controller_cannot_use_is_one_line_naming_who_can(tmp_path, tag, users):
    plugin = tmp_path / "costs.py"
    plugin.write_text(COSTS)
    path = tmp_path / "s.yaml"
    path.write_text(SCENARIO.read_text().replace("plant:\n  type: vanderpol\n  x0: [1.5, 0.0]",
                                                 "plant:\n  type: double_integrator\n  x0: [0.5, 0.0]")
                    .replace("{type: quadratic, Q: [1, 1], R: [0.1]}", f"{{type: {tag}}}"))
    line = one_line(cli("--plugin", plugin, "validate", path))
    assert line.startswith(f"{path}:13:16: controller.cost.type: the plugin cost '{tag}' cannot be used by nmpc: "
                           "it takes a cost that is a QuadraticCostConfig"), line
    assert line.endswith(f"controllers that accept '{tag}': {users}"), line


def test_a_plugin_cost_without_stage_numpy_is_refused(tmp_path):
    plugin = tmp_path / "bad.py"
    plugin.write_text(COSTS.replace("def stage_numpy", "def stage"))
    line = one_line(cli("--plugin", plugin, "list"))
    assert "OddCostConfig fails the cost contract: no stage_numpy(x, u, plant)" in line, line


def test_a_plugin_cost_of_lampcs_kind_runs_in_lampc(tmp_path):
    """soft subclasses FlowNormCostConfig unchanged: lampc takes it, and the run equals flow_norm's."""
    plugin = tmp_path / "costs.py"
    plugin.write_text(COSTS)
    crane = ROOT / "scenarios" / "crane_lampc.yaml"
    soft = tmp_path / "soft.yaml"
    soft.write_text(crane.read_text().replace("type: flow_norm ", "type: soft "))
    runs = []
    for args in (("--plugin", plugin, "run", soft), ("run", crane)):
        res = cli(*args, "--duration", "1.0", "--rerun", "off", "-q", "--out", tmp_path / "runs")
        assert res.returncode == 0, res.stderr
        runs.append(read_mcap(Path(res.stdout.strip().splitlines()[-1]) / "log.mcap").series("/truth/x", "x")[1])
    assert runs[0].shape == runs[1].shape and np.array_equal(runs[0], runs[1])
