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
from rampc_cli.runner import execute
from rampc_cli.scenario import Scenario

HEAVY = ("casadi", "rerun", "matplotlib")
PROBE = """
import json, sys
watch = set(json.loads(sys.argv[2]))
sys.argv = ["rampc", *json.loads(sys.argv[1])]
from rampc_cli.cli import main
try:
    main()
except SystemExit as e:
    code = e.code
else:
    code = 0
heavy = sorted({m.split(".")[0] for m in sys.modules} & watch)
print("PROBE" + json.dumps({"code": code, "heavy": heavy}))
"""


def probe(*args, watch=HEAVY) -> dict:
    out = subprocess.run([sys.executable, "-c", PROBE, json.dumps([str(a) for a in args]), json.dumps(watch)],
                         capture_output=True, text=True, timeout=120)
    line = [ln for ln in out.stdout.splitlines() if ln.startswith("PROBE")]
    assert line, out.stderr
    return json.loads(line[-1][5:])


@pytest.fixture(scope="module")
def run_dir(tmp_path_factory):
    data = yaml.safe_load((SCENARIOS / "crane_lampc.yaml").read_text())  # a flow-norm cost needs f
    out = execute(Scenario.model_validate({**data, "duration": 0.5}), tmp_path_factory.mktemp("su"), rerun="off")
    assert out.status == "completed", out.error
    return out.run_dir.path


@pytest.mark.parametrize("args", [("--help",), ("list",), ("schema",), ("run", "--help"),
                                  # tube scenarios are left out: validating one computes its
                                  # tube (mRPI set, tightened sets) on the built plant, CasADi included;
                                  # so are ode plants (ode_*, cstr_*): validation evaluates their
                                  # expressions at x0 (the NaN check), which CasADi does
                                  ("validate", *sorted(p for p in SCENARIOS.glob("*.yaml")
                                                       if "_tube" not in p.name
                                                       and not p.name.startswith(("ode_", "cstr_"))))])
def test_light_commands_import_no_heavy_library(args):
    r = probe(*args)
    assert r["code"] == 0 and r["heavy"] == [], r


def test_help_imports_no_config_layer():
    """``rampc --help`` loads click and the command table only: not NumPy, pydantic or the
    config classes (``rampc check`` imports the scenario layer when it runs, not before)."""
    r = probe("--help", watch=("numpy", "pydantic", "scipy"))
    assert r["code"] == 0 and r["heavy"] == [], r
    r = probe("validate", SCENARIOS / "aircraft_nmpc.yaml", watch=("numpy", "pydantic"))
    assert r["heavy"] == ["numpy", "pydantic"], r  # the probe sees them when they load


def test_show_imports_no_heavy_library(run_dir):
    r = probe("show", run_dir)
    assert r["code"] == 0 and r["heavy"] == [], r


def test_the_probe_sees_a_heavy_import(run_dir):
    """The check can fail: ``run`` builds a plant, so CasADi is imported."""
    data = yaml.safe_load((SCENARIOS / "crane_lampc.yaml").read_text())
    r = probe("run", SCENARIOS / "crane_lampc.yaml", "--duration", "0.2", "--rerun", "off", "-q",
              "--out", run_dir.parent / "probe")
    assert data["plant"]["type"] == "crane" and r["code"] == 0 and "casadi" in r["heavy"], r


def test_a_run_without_rerun_never_imports_rerun(tmp_path):
    """``--rerun off``: neither the runner nor its logger process loads Rerun (~0.3 s)."""
    r = probe("run", SCENARIOS / "aircraft_nmpc.yaml", "--duration", "0.3", "--rerun", "off", "-q",
              "--out", tmp_path)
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
