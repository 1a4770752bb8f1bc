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
