"""Plugins (rampc_cli.registry.load_plugin_file, load_entry_points): the example plugin of
examples/plugin/ loaded by ``--plugin FILE.py`` and by entry point (a ``*.dist-info`` on
the path, which is what importlib.metadata reads: no pip, no network), run, read back; a
scenario cannot make rampc import code; a broken plugin is one line, exit 2.

Every case runs the CLI in a fresh interpreter: the plugins a process loads stay loaded, and
the rest of the test session must not see them. The commands that see the same plugins run
one after the other in one interpreter (:func:`cli_batch`; a module fixture per plugin set,
read by the tests it serves): none of them unloads anything, so a later command sees what
an earlier one loaded, and a batch holds only commands given the same plugins."""

from __future__ import annotations

import json
import os
import shutil
import subprocess
import sys
from pathlib import Path

import numpy as np
import pytest

from conftest import ROOT
from rampc_cli.record.mcap_read import read_mcap

PLUGIN = ROOT / "examples" / "plugin"
MODULE = PLUGIN / "rampc_vanderpol.py"
SCENARIO = PLUGIN / "vanderpol_nmpc.yaml"
NESTED = PLUGIN / "vanderpol_bryson.yaml"

# each command as ``rampc ARGS`` would run it (click's CliRunner inside the fresh
# interpreter: exit code, stdout, stderr; an exception escaping the CLI is its traceback)
BATCH = r"""
import json, sys, traceback
from click.testing import CliRunner
from rampc_cli.cli import cli
out = []
for args, env in json.loads(sys.argv[1]):
    res = CliRunner().invoke(cli, args, prog_name="rampc", env=env)
    err = res.stderr
    if res.exception is not None and not isinstance(res.exception, SystemExit):
        err += "Traceback (most recent call last):\n" + "".join(traceback.format_exception(res.exception))
    out.append([res.exit_code, res.stdout, err])
print("BATCH" + json.dumps(out))
"""


def cli_batch(*calls, env=None) -> list[subprocess.CompletedProcess]:
    """The ``rampc`` commands ``calls`` (each a tuple of arguments, or ``(arguments, env)``
    with variables set for that command only) in order, in one fresh interpreter whose
    environment is this one's plus ``env``, without ``RAMPC_PLUGINS`` unless given."""
    full = {**os.environ, **(env or {})}
    full.pop("RAMPC_PLUGINS", None) if "RAMPC_PLUGINS" not in (env or {}) else None
    todo = [(list(map(str, c[0])), c[1]) if len(c) == 2 and isinstance(c[1], dict) else (list(map(str, c)), None)
            for c in calls]
    proc = subprocess.run([sys.executable, "-c", BATCH, json.dumps(todo)], capture_output=True, text=True,
                          env=full, timeout=600)
    line = [ln for ln in proc.stdout.splitlines() if ln.startswith("BATCH")]
    assert proc.returncode == 0 and line, proc.stdout[-2000:] + proc.stderr[-2000:]
    return [subprocess.CompletedProcess(args, code, out, err)
            for (args, _), (code, out, err) in zip(todo, json.loads(line[-1][5:]))]


def cli(*args, env=None):
    """One command in a fresh interpreter of its own."""
    return cli_batch(args, env=env)[0]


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


def _nested_log(res):
    assert res.returncode == 0, res.stderr
    return read_mcap(Path(res.stdout.strip().splitlines()[-1]) / "log.mcap")


def _nested_run_args(out: Path, scenario: Path = NESTED) -> tuple:
    return ("run", scenario, "--duration", "1.0", "--rerun", "off", "-q", "--out", out)


NAMING = [  # a scenario naming a module: (plant line, the field refused, the column of its value)
    ("{type: 'rampc_vanderpol:VanderpolConfig', x0: [1.5, 0.0]}", "plant.type", 15),
    ("{type: vanderpol, module: rampc_vanderpol, x0: [1.5, 0.0]}", "plant.module", 34),
]


def _naming_files(folder: Path) -> list[Path]:
    paths = []
    for i, (plant, _, _) in enumerate(NAMING):
        path = folder / f"s{i}.yaml"
        path.write_text(SCENARIO.read_text().replace("plant:\n  type: vanderpol\n  x0: [1.5, 0.0]",
                                                     f"plant: {plant}"))
        paths.append(path)
    return paths


def _nested_variants(folder: Path) -> tuple[Path, Path]:
    """vanderpol_bryson with the bryson cost written as its quadratic weights, and with
    another u_scale."""
    same = folder / "same.yaml"
    same.write_text(NESTED.read_text().replace("{type: bryson, x_scale: [1, 1], u_scale: [3]}",
                                               "{type: quadratic, Q: [1, 1], R: [0.1111111111111111]}"))
    other = folder / "other.yaml"
    other.write_text(NESTED.read_text().replace("u_scale: [3]", "u_scale: [0.3]"))
    return same, other


@pytest.fixture(scope="module")
def bare(tmp_path_factory):
    """No plugin: the commands that must not know it, then (last) ``list plants`` with the
    plugin named by RAMPC_PLUGINS, in one interpreter."""
    naming = _naming_files(tmp_path_factory.mktemp("bare"))
    res = cli_batch(("validate", SCENARIO), ("validate", NESTED), *[("validate", p) for p in naming],
                    (("list", "plants"), {"RAMPC_PLUGINS": str(MODULE)}))
    return {"scenario": res[0], "nested": res[1], "naming": dict(zip(naming, res[2:4])), "env": res[4]}


@pytest.fixture(scope="module")
def by_file(tmp_path_factory):
    """``--plugin MODULE`` on every command, in one interpreter: validate, list, schema,
    check, run; the scenarios naming a module; the nested cost and disturbance runs."""
    folder = tmp_path_factory.mktemp("by_file")
    naming = _naming_files(folder)
    same, other = _nested_variants(folder)
    calls = {"validate": ("validate", SCENARIO), "list": ("list", "plants"), "schema": ("schema",),
             "check": ("check", SCENARIO),
             "run": ("run", SCENARIO, "--duration", "0.3", "--rerun", "off", "-q", "--out", folder / "runs"),
             **{p: ("validate", p) for p in naming},
             "nested": _nested_run_args(folder / "nested"), "same": _nested_run_args(folder / "same", same),
             "other": _nested_run_args(folder / "other", other)}
    res = dict(zip(calls, cli_batch(*[("--plugin", MODULE, *args) for args in calls.values()])))
    return {**res, "naming": {p: res[p] for p in naming}, "out": folder / "runs"}


def test_without_the_plugin_its_type_is_unknown(bare):
    line = one_line(bare["scenario"])
    assert line.startswith(f"{SCENARIO}:7:9: plant.type: unknown type 'vanderpol'")


def test_the_example_plugin_by_file_validates_lists_and_runs(by_file, bare):
    assert by_file["validate"].returncode == 0, by_file["validate"].stderr
    assert "vanderpol      Forced Van der Pol oscillator" in by_file["list"].stdout
    assert "VanderpolConfig" in by_file["schema"].stdout
    check = by_file["check"]
    assert check.returncode == 0 and "vanderpol" in check.stdout, check.stderr
    assert "vanderpol" in bare["env"].stdout  # RAMPC_PLUGINS, in an interpreter that had not loaded it
    _ran(by_file["run"], by_file["out"])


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
    out = tmp_path / "runs"
    listed, ran = cli_batch(("list", "plants"), ("run", SCENARIO, "--duration", "0.3", "--rerun", "off",
                                                 "-q", "--out", out), env=env)
    assert "vanderpol" in listed.stdout
    _ran(ran, out)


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


@pytest.mark.parametrize("i", range(len(NAMING)), ids=[f for _, f, _ in NAMING])
def test_a_scenario_naming_a_module_is_refused(bare, by_file, i):
    _, field, col = NAMING[i]
    for naming in (bare["naming"], by_file["naming"]):  # without and with the plugin loaded
        path, res = list(naming.items())[i]
        line = one_line(res)
        assert f"{path}:6:{col}: {field}: " in line, line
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


@pytest.fixture(scope="module")
def broken(tmp_path_factory):
    """Every broken plugin file of BROKEN, a path that is no .py file and a cost without
    stage_numpy, each on its own command, in one interpreter: a refused file registers
    nothing (its plants come first in its rampc_plugins); the cost file, which registers
    its first cost before the second is refused, comes last."""
    folder = tmp_path_factory.mktemp("broken")
    paths = {}
    for case, (text, _) in BROKEN.items():
        paths[case] = folder / f"{case.replace('-', '_')}.py"
        paths[case].write_text(text)
    (folder / "bad.py").write_text(COSTS.replace("def stage_numpy", "def stage"))
    paths["missing"], paths["no-stage-numpy"] = folder / "missing.py", folder / "bad.py"
    res = cli_batch(*[("--plugin", paths[c], "validate", SCENARIO) for c in BROKEN],
                    ("--plugin", paths["missing"], "list"), ("--plugin", paths["no-stage-numpy"], "list"))
    return {c: (paths[c], r) for c, r in zip(paths, res)}


@pytest.mark.parametrize("case", list(BROKEN))
def test_a_broken_plugin_file_is_refused_with_one_line(broken, case):
    path, res = broken[case]
    line = one_line(res)
    assert line.startswith(f"error: plugin {path}: "), line
    assert BROKEN[case][1] in line, line


def test_a_plugin_path_that_is_not_a_python_file_is_one_line(broken):
    line = one_line(broken["missing"][1])
    assert "not a .py file" in line


# --------------------------------------------------------------------------- nested unions


def _pulse_delta(t, x):
    """Δ of vanderpol_bryson.yaml written out by hand: affine_state [[0, 0], [0.05, 0]] x plus
    the plugin's pulse [0, 0.5]·exp(−((t − 0.5)/0.2)²)."""
    return np.array([0.0, 0.05 * x[0] + 0.5 * np.exp(-(((t - 0.5) / 0.2) ** 2))])


def test_a_plugin_cost_and_disturbance_nest_in_the_builtin_unions_and_run(by_file):
    log = _nested_log(by_file["nested"])
    t, x = log.series("/truth/x", "x")
    _, d = log.series("/truth/delta", "delta")
    assert np.allclose(d, [_pulse_delta(ti, xi) for ti, xi in zip(t, x)], rtol=1e-12, atol=1e-14)
    assert d[:, 1].max() > 0.4  # the pulse (nested in plus:) really acted
    # bryson with x_scale [1, 1], u_scale [3] is Q = diag(1, 1), R = 1/9: the same run as those weights
    _, x_q = _nested_log(by_file["same"]).series("/truth/x", "x")
    assert np.allclose(x, x_q, rtol=0, atol=1e-7)
    _, x_o = _nested_log(by_file["other"]).series("/truth/x", "x")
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
    listed, ran = cli_batch(("list",), _nested_run_args(tmp_path / "runs"), env=env)
    assert "bryson" in listed.stdout and "pulse" in listed.stdout
    log = _nested_log(ran)
    t, x = log.series("/truth/x", "x")
    _, d = log.series("/truth/delta", "delta")
    assert np.allclose(d, [_pulse_delta(ti, xi) for ti, xi in zip(t, x)], rtol=1e-12, atol=1e-14)


def test_without_the_plugin_a_nested_pulse_is_an_unknown_type(bare):
    res = bare["nested"]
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


USERS = {"soft": "lampc", "odd": "none"}  # a plugin cost: the controllers that accept it
CRANE = ROOT / "scenarios" / "crane_lampc.yaml"


@pytest.fixture(scope="module")
def costs(tmp_path_factory):
    """``--plugin costs.py`` (COSTS): a scenario giving nmpc each cost, and crane_lampc with
    soft in place of flow_norm, run; then crane_lampc as shipped (flow_norm, a built-in),
    run: in one interpreter."""
    folder = tmp_path_factory.mktemp("costs")
    plugin = folder / "costs.py"
    plugin.write_text(COSTS)
    paths = {}
    for tag in USERS:
        paths[tag] = folder / f"{tag}.yaml"
        paths[tag].write_text(SCENARIO.read_text().replace("plant:\n  type: vanderpol\n  x0: [1.5, 0.0]",
                                                           "plant:\n  type: double_integrator\n  x0: [0.5, 0.0]")
                              .replace("{type: quadratic, Q: [1, 1], R: [0.1]}", f"{{type: {tag}}}"))
    soft = folder / "soft_crane.yaml"
    soft.write_text(CRANE.read_text().replace("type: flow_norm ", "type: soft "))
    run = ("--duration", "1.0", "--rerun", "off", "-q", "--out", folder / "runs")
    res = cli_batch(*[("--plugin", plugin, "validate", paths[t]) for t in USERS],
                    ("--plugin", plugin, "run", soft, *run), ("run", CRANE, *run))
    return {**{t: (paths[t], r) for t, r in zip(USERS, res)}, "soft_run": res[2], "flow_norm_run": res[3]}


@pytest.mark.parametrize("tag", list(USERS))
def test_a_plugin_cost_a_controller_cannot_use_is_one_line_naming_who_can(costs, tag):
    path, res = costs[tag]
    line = one_line(res)
    assert line.startswith(f"{path}:13:16: controller.cost.type: the plugin cost '{tag}' cannot be used by nmpc: "
                           "it takes a cost that is a QuadraticCostConfig"), line
    assert line.endswith(f"controllers that accept '{tag}': {USERS[tag]}"), line


def test_a_plugin_cost_without_stage_numpy_is_refused(broken):
    line = one_line(broken["no-stage-numpy"][1])
    assert "OddCostConfig fails the cost contract: no stage_numpy(x, u, plant)" in line, line


def test_a_plugin_cost_of_lampcs_kind_runs_in_lampc(costs):
    """soft subclasses FlowNormCostConfig unchanged: lampc takes it, and the run equals flow_norm's."""
    runs = []
    for res in (costs["soft_run"], costs["flow_norm_run"]):
        assert res.returncode == 0, res.stderr
        runs.append(read_mcap(Path(res.stdout.strip().splitlines()[-1]) / "log.mcap").series("/truth/x", "x")[1])
    assert runs[0].shape == runs[1].shape and np.array_equal(runs[0], runs[1])
