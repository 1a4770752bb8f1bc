"""Commands that never compute import no heavy library (issue 13, item 4).

``rampc --help``, ``list``, ``validate``, ``show`` and ``schema`` must not import CasADi,
Rerun or matplotlib: checked on ``sys.modules`` of a fresh interpreter after the command
ran (the timing itself is in benchmarks/bench_startup.py).
"""

import json
import subprocess
import sys

import pytest
import yaml

from conftest import SCENARIOS

HEAVY = ("casadi", "rerun", "matplotlib")
PROBE = """
import json, sys
sys.argv = ["rampc", *json.loads(sys.argv[1])]
from rampc_cli.cli import main
try:
    main()
except SystemExit as e:
    code = e.code
else:
    code = 0
print("PROBE" + json.dumps({"code": code, "modules": sorted({m.split(".")[0] for m in sys.modules})}))
"""
_PROBED: dict[tuple, dict] = {}  # a command is probed once; the tests watching it read the same result


def probe(*args, watch=HEAVY) -> dict:
    """``rampc ARGS`` in a fresh interpreter: its exit code and which of ``watch`` (top-level
    package names) it imported."""
    key = tuple(map(str, args))
    if key not in _PROBED:
        out = subprocess.run([sys.executable, "-c", PROBE, json.dumps(list(key))],
                             capture_output=True, text=True, timeout=120)
        line = [ln for ln in out.stdout.splitlines() if ln.startswith("PROBE")]
        assert line, out.stderr
        _PROBED[key] = json.loads(line[-1][5:])
    r = _PROBED[key]
    return {"code": r["code"], "heavy": sorted(set(r["modules"]) & set(watch))}


@pytest.fixture(scope="module")
def probed_run(tmp_path_factory):
    """``rampc run crane_lampc`` (a flow-norm cost, which needs f) in the probe: what it
    imported, and its run directory (which ``show`` then reads)."""
    out = tmp_path_factory.mktemp("su")
    r = probe("run", SCENARIOS / "crane_lampc.yaml", "--duration", "0.5", "--rerun", "off", "-q", "--out", out)
    assert r["code"] == 0, r
    return r, next(p.parent for p in out.rglob("manifest.json"))


VALIDATE = ("validate", *sorted(p for p in SCENARIOS.glob("*.yaml")
                               # tube scenarios are left out: validating one computes its
                               # tube (mRPI set, tightened sets) on the built plant, CasADi included;
                               # so are ode plants (ode_*, cstr_*): validation evaluates their
                               # expressions at x0 (the NaN check), which CasADi does
                               if "_tube" not in p.name and not p.name.startswith(("ode_", "cstr_"))))


@pytest.mark.parametrize("args", [("--help",), ("list",), ("schema",), ("run", "--help"), VALIDATE],
                         ids=["help", "list", "schema", "run-help", "validate"])
def test_light_commands_import_no_heavy_library(args):
    r = probe(*args)
    assert r["code"] == 0 and r["heavy"] == [], r


def test_help_imports_no_config_layer():
    """``rampc --help`` loads click and the command table only: not NumPy, pydantic or the
    config classes (``rampc check`` imports the scenario layer when it runs, not before)."""
    r = probe("--help", watch=("numpy", "pydantic", "scipy"))
    assert r["code"] == 0 and r["heavy"] == [], r
    r = probe(*VALIDATE, watch=("numpy", "pydantic"))
    assert r["heavy"] == ["numpy", "pydantic"], r  # the probe sees them when they load


def test_show_imports_no_heavy_library(probed_run):
    r = probe("show", probed_run[1])
    assert r["code"] == 0 and r["heavy"] == [], r


def test_the_probe_sees_a_heavy_import(probed_run):
    """The check can fail: ``run`` builds a plant, so CasADi is imported."""
    data = yaml.safe_load((SCENARIOS / "crane_lampc.yaml").read_text())
    r = probed_run[0]
    assert data["plant"]["type"] == "crane" and r["code"] == 0 and "casadi" in r["heavy"], r


def test_a_run_without_rerun_never_imports_rerun(probed_run):
    """``--rerun off``: neither the runner nor its logger process loads Rerun (~0.3 s)."""
    r = probed_run[0]
    assert r["code"] == 0 and "rerun" not in r["heavy"], r


def test_process_age_is_the_age_of_the_process():
    """Measured from outside, the child's age at its first line is no more than the wall
    time since the parent spawned it (psutil's create_time, with the boot time rounded
    down to a second, failed this by up to 1 s), and it is positive."""
    import time

    code = "from rampc_cli.runner import process_age; print(process_age())"
    for _ in range(3):
        t0 = time.perf_counter()
        out = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, timeout=120)
        outside = time.perf_counter() - t0
        age = float(out.stdout.strip())
        assert 0 < age <= outside + 0.011, (age, outside)  # + one clock tick of /proc's resolution


def test_a_logger_started_but_never_opened_exits_quietly():
    """The runner starts the logger process early; a run that fails before opening it
    leaves no process and raises nothing."""
    from rampc_cli.record.logger import LoggerClient

    client = LoggerClient([("mcap", {"path": "/nonexistent/never.mcap"})])
    client.start()
    proc = client.proc
    client.close()
    assert proc.returncode is not None and client.proc is None
