"""`rampc probe SCENARIO`: the read-only bus check against the pty servo-bus emulator
(the real DYNAMIXEL SDK in between), with no run directory; hardware errors printed once."""

from __future__ import annotations

import json
import os
import subprocess

import pytest

from conftest import SCENARIOS, rampc_cmd, rampc_in_process
from rampc_cli.dxl.emulator import ServoBusEmulator

pytestmark = pytest.mark.hardware
sdk = pytest.importorskip("dynamixel_sdk", reason="dynamixel-sdk (the 'hardware' extra) is not installed")
HW = SCENARIOS / "pincherx_reach_hw.yaml"


def _probe(port, *extra, cwd):
    return rampc_in_process("probe", "pincherx_reach_hw", "--set", f"backend.port={port}",
                            "--set", "backend.retries=10", *extra, cwd=cwd)


def test_probe_reports_each_servo_as_the_bus_holds_it_and_writes_nothing(tmp_path):
    with ServoBusEmulator() as emu:
        servo = {s.id: s for s in emu.servos}
        servo[2].set("Present Input Voltage", 117)  # the registers the report must show
        servo[2].set("Present Temperature", 41)
        proc = _probe(emu.port, cwd=tmp_path)
        as_json = _probe(emu.port, "--format", "json", cwd=tmp_path)
        assert not [e for e in emu.events if e.kind.startswith("torque")]
        assert all(emu.torque(i) == 0 for i in range(1, 6))
    assert proc.returncode == 0, proc.stderr
    lines = proc.stdout.splitlines()
    servo_lines = [line for line in lines if line.strip().startswith("servo ")]
    assert len(servo_lines) == 5
    assert all("model 1060 (XL430-W250)" in line and "torque off" in line for line in servo_lines)
    assert "11.7 V" in servo_lines[1] and "41 °C" in servo_lines[1] and "12.0 V" in servo_lines[0]
    assert lines[-1].startswith("ready:")
    report = json.loads(as_json.stdout)
    assert report["ok"] is True and [s["id"] for s in report["servos"]] == [1, 2, 3, 4, 5]
    assert report["servos"][1]["voltage"] == 11.7 and report["servos"][1]["temperature"] == 41
    assert list(tmp_path.iterdir()) == []  # no run directory, no runs/ folder


def test_probe_names_a_silent_servo_once_and_exits_1(tmp_path):
    with ServoBusEmulator(faults="vanish:id=3") as emu:
        proc = _probe(emu.port, cwd=tmp_path)
    assert proc.returncode == 1
    assert "servo 3 elbow: no answer" in proc.stdout
    problems = [line for line in proc.stderr.splitlines() if "no answer from servo(s) 3" in line]
    assert len(problems) == 1, proc.stderr
    assert proc.stdout.splitlines()[-1].startswith("not ready:")
    assert list(tmp_path.iterdir()) == []


def test_probe_of_a_simulated_scenario_is_an_argument_error(tmp_path):
    proc = rampc_in_process("probe", "pincherx_reach", cwd=tmp_path)
    assert proc.returncode == 2 and len(proc.stderr.strip().splitlines()) == 1
    assert "pincherx_reach_hw" in proc.stderr and "Usage" not in proc.stderr


@pytest.mark.slow
def test_a_hardware_error_of_an_armed_run_is_printed_once(tmp_path):
    """A servo missing at start (an armed run): the cause appears on exactly one line of the
    run's output (it used to be in the events digest and in the error line)."""
    env = {**{k: v for k, v in os.environ.items() if k != "RAMPC_ARMED"}}
    with ServoBusEmulator(faults="vanish:id=3") as emu:
        proc = subprocess.run(rampc_cmd("run", HW, "--armed", "--set", f"backend.port={emu.port}",
                                        "--set", "backend.retries=2", "--rerun", "off",
                                        "--out", tmp_path, "--duration", "1"),
                              capture_output=True, text=True, timeout=300, env=env)
    assert proc.returncode == 1
    out = (proc.stdout + proc.stderr).splitlines()
    assert len([line for line in out if "no answer from servo(s) 3" in line]) == 1, out
