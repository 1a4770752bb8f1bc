"""DYNAMIXEL Protocol 2.0, the servo-bus emulator, and the ``dynamixel`` backend.

Independent truth first: CRCs worked by hand (docs/ecosystem.md §3) and a packet printed by
ROBOTIS staff; then the *real* DYNAMIXEL SDK talking to the emulator on a pty; then the
backend (through the SDK) against the emulator: an armed run, each injected fault, the
refusal without ``--armed``, the Bus Watchdog after a SIGKILL.
"""

from __future__ import annotations

import json
import os
import signal
import subprocess
import sys
import time
from pathlib import Path

import numpy as np
import pytest

from conftest import SCENARIOS, rampc_cmd
from rampc_cli.dxl import protocol as dxl
from rampc_cli.dxl.emulator import ServoBusEmulator
from rampc_cli.dxl.faults import parse_faults

try:
    import dynamixel_sdk as sdk
except ImportError:  # the 'hardware' extra: the protocol tests still run without it
    sdk = None
needs_sdk = pytest.mark.skipif(sdk is None, reason="dynamixel-sdk (the 'hardware' extra) is not installed")

HW_SCENARIO = SCENARIOS / "pincherx_reach_hw.yaml"


def _armed_cli() -> tuple[list[str], dict]:
    """How a test arms `rampc run`: the --armed flag, with no RAMPC_ARMED inherited."""
    env = {k: v for k, v in os.environ.items() if k != "RAMPC_ARMED"}
    return ["--armed"], env


# --- Protocol 2.0 against hand-worked checksums --------------------------------------------

def test_crc_matches_the_hand_worked_vectors():
    # ping ID 1: FF FF FD 00 01 03 00 01 -> CRC 0x4E19, sent as 19 4E (docs/ecosystem.md §3)
    assert dxl.crc16(bytes.fromhex("FFFFFD0001030001")) == 0x4E19
    assert dxl.instruction_packet(1, dxl.PING) == bytes.fromhex("FFFFFD0001030001194E")
    # forum packet: write Profile Velocity 170 to ID 3, trailing CRC bytes FF 21
    body = bytes.fromhex("FFFFFD00030900037000AA000000")
    assert dxl.crc16(body) == 0x21FF
    assert dxl.instruction_packet(3, dxl.WRITE, dxl.write_params(112, (170).to_bytes(4, "little"))) \
        == body + bytes.fromhex("FF21")
    # torque on ID 1 and on broadcast, as printed by ROBOTIS staff (forum post 2408140)
    assert dxl.instruction_packet(1, dxl.WRITE, dxl.write_params(64, b"\x01")).hex(" ") \
        == "ff ff fd 00 01 06 00 03 40 00 01 db 66"
    assert dxl.instruction_packet(0xFE, dxl.WRITE, dxl.write_params(64, b"\x01")).hex(" ") \
        == "ff ff fd 00 fe 06 00 03 40 00 01 2b 96"


@needs_sdk
def test_crc_agrees_with_the_sdk_table():
    ph = sdk.PacketHandler(2.0)
    rng = np.random.default_rng(0)
    for _ in range(200):
        block = rng.integers(0, 256, int(rng.integers(1, 60))).tolist()
        assert dxl.crc16(block) == ph.updateCRC(0, block, len(block))


def test_byte_stuffing_round_trip_with_ff_ff_fd_in_params():
    params = dxl.write_params(20, bytes.fromhex("FFFFFDFF"))
    stuffed = dxl.stuff(bytes([dxl.WRITE]) + params)
    assert b"\xff\xff\xfd\xfd\xff" in stuffed
    assert dxl.unstuff(stuffed) == bytes([dxl.WRITE]) + params
    for raw in (b"\xff\xff\xfd", b"\xff\xff\xfd\xfd", b"\xff\xff\xfd\xff\xff\xfd", b"\xfd\xff\xff\xfd\xfd"):
        assert dxl.unstuff(dxl.stuff(raw)) == raw
    pkt = dxl.status_packet(7, 0, bytes.fromhex("FFFFFD00"))
    assert pkt.count(b"\xff\xff\xfd") == 2 and b"\xff\xff\xfd\xfd\x00" in pkt  # header + stuffed
    parsed = dxl.parse_packet(pkt)
    assert (parsed.id, parsed.error, parsed.params, parsed.crc_ok) == (7, 0, bytes.fromhex("FFFFFD00"), True)


def test_deframer_resyncs_and_flags_bad_crc():
    good = dxl.instruction_packet(1, dxl.READ, dxl.read_params(132, 4))
    bad = bytearray(dxl.instruction_packet(2, dxl.PING))
    bad[-1] ^= 0xFF
    d = dxl.Deframer()
    out = d.feed(b"\x00\x12\xff" + good[:5])
    assert out == []
    out = d.feed(good[5:] + bytes(bad) + dxl.status_packet(3, dxl.ERR_ACCESS))
    assert [(p.id, p.inst, p.crc_ok) for p in out] == [(1, dxl.READ, True), (2, dxl.PING, False),
                                                      (3, dxl.STATUS, True)]
    assert dxl.parse_read(out[0].params) == (132, 4) and out[2].error == dxl.ERR_ACCESS
    assert dxl.describe_error(0x87) == "access error, hardware alert (read Hardware Error Status, address 70)"


def test_sync_params_round_trip():
    p = dxl.sync_write_params(116, 4, {1: b"\x00\x08\x00\x00", 4: b"\xff\x0f\x00\x00"})
    assert dxl.parse_sync_write(p) == (116, 4, {1: b"\x00\x08\x00\x00", 4: b"\xff\x0f\x00\x00"})
    assert dxl.parse_sync_read(dxl.sync_read_params(132, 4, [1, 2, 5])) == (132, 4, [1, 2, 5])


def test_fault_specs_parse_and_reject_typos():
    f = parse_faults("drop:id=3,p=0.2; vanish:id=2+4,after=25 ;late:delay_ms=40,count=2", seed=1)
    assert [x.kind for x in f] == ["drop", "vanish", "late"]
    assert f[1].ids == frozenset({2, 4}) and f[1].count == 1 and f[2].ids is None
    with pytest.raises(ValueError, match="unknown fault"):
        parse_faults("dorp:id=1")
    with pytest.raises(ValueError, match="unknown key"):
        parse_faults("drop:idd=1")


# --- the real SDK against the emulator ------------------------------------------------------

SDK_LATENCY_MS = 250  # the SDK's LATENCY_TIMER (16 ms: a read times out after ~34 ms) in the
# tests that call the SDK directly: the emulator's thread on a loaded machine may take longer
# to answer than a servo; a reply that is due comes within this margin, a missing one is
# still reported as a timeout (after ~0.5 s instead of ~34 ms)


@pytest.fixture
def bus(monkeypatch):
    """``(emulator, port, packet handler)``: the real SDK on the emulator's pty."""
    monkeypatch.setattr(sdk.port_handler, "LATENCY_TIMER", SDK_LATENCY_MS)
    emu = ServoBusEmulator()
    port_path = emu.start()
    port = sdk.PortHandler(port_path)
    assert port.openPort() and port.setBaudRate(1_000_000)
    yield emu, port, sdk.PacketHandler(2.0)
    port.closePort()
    emu.close()


@needs_sdk
def test_sdk_ping_broadcast_ping_and_absent_servo(bus):
    emu, port, ph = bus
    assert ph.ping(port, 1) == (1060, sdk.COMM_SUCCESS, 0)
    found, comm = ph.broadcastPing(port)
    assert comm == sdk.COMM_SUCCESS and found == {i: [1060, 52] for i in range(1, 6)}
    _, comm, _ = ph.read4ByteTxRx(port, 9, 132)
    assert comm == sdk.COMM_RX_TIMEOUT  # how long the SDK waits: benchmarks/bench_dynamixel.py


@needs_sdk
def test_sdk_read_write_and_eeprom_access_error(bus):
    emu, port, ph = bus
    assert ph.read1ByteTxRx(port, 2, 11) == (3, sdk.COMM_SUCCESS, 0)  # position mode
    assert ph.read4ByteTxRx(port, 3, 48)[0] == 3094  # px100.yaml Max Position Limit of the elbow
    # a value whose bytes are FF FF FD FF: the status packet back is byte-stuffed
    assert ph.write4ByteTxRx(port, 5, 20, -131073 & 0xFFFFFFFF) == (sdk.COMM_SUCCESS, 0)
    assert ph.read4ByteTxRx(port, 5, 20) == (0xFFFDFFFF, sdk.COMM_SUCCESS, 0)
    assert ph.write4ByteTxRx(port, 5, 20, 0) == (sdk.COMM_SUCCESS, 0)
    assert ph.write1ByteTxRx(port, 1, 64, 1) == (sdk.COMM_SUCCESS, 0)
    comm, err = ph.write1ByteTxRx(port, 1, 11, 4)  # EEPROM with torque on
    assert comm == sdk.COMM_SUCCESS and err == dxl.ERR_ACCESS
    assert "not available" in ph.getRxPacketError(err)
    assert ph.write4ByteTxRx(port, 1, 132, 5)[1] == dxl.ERR_ACCESS  # read-only
    assert ph.write1ByteTxRx(port, 1, 11, 4)[1] == dxl.ERR_ACCESS
    assert ph.write1ByteTxRx(port, 1, 64, 0) == (sdk.COMM_SUCCESS, 0)
    assert ph.write1ByteTxRx(port, 1, 11, 4) == (sdk.COMM_SUCCESS, 0)  # torque off: allowed
    assert ph.write4ByteTxRx(port, 2, 116, 100)[1] == dxl.ERR_DATA_LIMIT  # below Min Position Limit 784


@needs_sdk
def test_sdk_sync_write_moves_servos_and_sync_read_sees_it(bus):
    emu, port, ph = bus
    for i in range(1, 6):
        assert ph.write1ByteTxRx(port, i, 64, 1) == (sdk.COMM_SUCCESS, 0)
    gsw = sdk.GroupSyncWrite(port, ph, 116, 4)
    gsr = sdk.GroupSyncRead(port, ph, 132, 4)
    for i in range(1, 6):
        gsw.addParam(i, list((2000 + 10 * i).to_bytes(4, "little")))
        gsr.addParam(i)
    assert gsw.txPacket() == sdk.COMM_SUCCESS
    goals, seen = [2010, 2020, 2030, 2040, 2050], None
    deadline = time.monotonic() + 60.0  # under 1 s on an idle machine; a margin for a loaded one
    while seen != goals and time.monotonic() < deadline:
        time.sleep(0.1)
        if gsr.txRxPacket() == sdk.COMM_SUCCESS:  # a loaded machine may starve a reply: retry
            seen = [gsr.getData(i, 132, 4) for i in range(1, 6)]
    assert seen == goals
    assert ph.read1ByteTxRx(port, 3, 122)[0] == 0  # not moving any more


@needs_sdk
def test_a_late_reply_does_not_hold_up_the_instructions_behind_it():
    """A real servo executes what it receives on arrival; only its status packet is late.
    (The emulator used to sleep through each late reply before reading the next packet, so
    a torque-off sent after a burst of late replies took effect seconds later.) Order, not
    time: every instruction has taken effect before the first late reply is out."""
    with ServoBusEmulator(faults=f"late:delay_ms={LATE_MS}") as emu:
        port = sdk.PortHandler(emu.port)
        assert port.openPort() and port.setBaudRate(1_000_000)
        ph = sdk.PacketHandler(2.0)
        for i in range(1, 6):
            assert ph.write1ByteTxOnly(port, i, 64, 1) == sdk.COMM_SUCCESS  # torque on, replies late
        assert _wait(lambda: all(emu.torque(i) == 1 for i in range(1, 6)), WAIT)
        assert port.getBytesAvailable() == 0  # all five took effect; no reply is out yet
        assert _wait(lambda: port.getBytesAvailable() >= 5 * 11, WAIT)  # then all five arrive
        assert [e.kind for e in emu.events].count("fault late") == 5
        port.closePort()


LATE_MS = 4000  # a late reply's delay: far longer than the emulator takes for 5 packets under load
WAIT = 60.0  # s a condition may take on a loaded machine (_wait returns as soon as it holds)


def _wait(pred, timeout: float) -> bool:
    """Whether ``pred()`` holds within ``timeout`` s (polled every 10 ms)."""
    end = time.monotonic() + timeout
    while time.monotonic() < end:
        if pred():
            return True
        time.sleep(0.01)
    return pred()


# --- the backend against the emulator ---------------------------------------------------------

def _events(run_dir: Path) -> list[tuple[str, str]]:
    from rampc_cli.record.mcap_read import read_mcap

    log = read_mcap(run_dir / "log.mcap")
    return [(m["level"], m["message"]) for m in log.messages.get("/controller/event", [])]


def _run(port: str, tmp_path: Path, *, armed: bool = True, duration: float = 1.5, sets=()):
    from rampc_cli.runner import execute
    from rampc_cli.scenario import load_scenario

    scn = load_scenario(str(HW_SCENARIO), [f"backend.port={port}", *sets], duration=duration)
    old = os.environ.pop("RAMPC_ARMED", None)
    if armed:
        os.environ["RAMPC_ARMED"] = "1"
    try:
        return execute(scn, tmp_path, rerun="off", logger="inline")
    finally:
        os.environ.pop("RAMPC_ARMED", None)
        if old is not None:
            os.environ["RAMPC_ARMED"] = old


@needs_sdk
def test_emulate_command_prints_the_port_first_and_serves_until_ctrl_c(monkeypatch):
    monkeypatch.setattr(sdk.port_handler, "LATENCY_TIMER", SDK_LATENCY_MS)
    proc = subprocess.Popen([sys.executable, "-m", "rampc_cli.cli.emulate", "pincherx", "--seed", "3",
                             "--faults", "drop:id=2,after=1,count=1"],
                            stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True)
    try:
        path = proc.stdout.readline().strip()
        assert path.startswith("/dev/pts/"), path
        port = sdk.PortHandler(path)
        assert port.openPort()
        ph = sdk.PacketHandler(2.0)
        assert ph.ping(port, 2)[1] == sdk.COMM_SUCCESS  # packet 1
        assert ph.ping(port, 2)[1] == sdk.COMM_RX_TIMEOUT  # packet 2: the dropped reply
        assert ph.ping(port, 2)[1] == sdk.COMM_SUCCESS
        port.closePort()
    finally:
        proc.send_signal(signal.SIGINT)
        _, err = proc.communicate(timeout=60)
    assert proc.returncode == 0, err
    assert "faults injected: drop ×1" in err and "fault: drop on ID 2" in err


# --- the backend against the emulator (the real SDK in between) -------------------------------
#
# Packets each servo sees before the first cycle, with the emulator already at plant.q0:
# ping 1, six reads (mode, drive mode, hardware error, homing offset, max/min position
# limit), the start-up sync read 1, six writes (watchdog clear, profile acceleration and
# velocity, goal, torque, watchdog arm), the move to the start pose (one sync write + one
# sync read) = 16. Cycle k then is a sync write (17 + 2k) and a sync read (18 + 2k).
STARTUP_PACKETS = 16


def _q0(extra=(0.0,)):
    from rampc_cli.scenario import load_scenario

    return list(load_scenario(str(HW_SCENARIO)).plant.q0) + list(extra)


@pytest.fixture
def arm_at_q0():
    emus = []

    def make(faults=None):
        emu = ServoBusEmulator(q0=_q0(), faults=faults, seed=0)
        emus.append(emu)
        return emu, emu.start()

    yield make
    for emu in emus:
        emu.close()


# the backend is under test here, not the explicit law nor the 3 s move back to rest
FAST = ["controller.solver=online", "backend.on_exit=torque_off"]


def test_backend_pure_safety_goal_limits_step_and_workspace():
    from rampc_cli.backends.dynamixel import safe_goal
    from rampc_cli.plants.pincherx.kinematics import PincherArm

    arm = PincherArm()
    lo, hi = arm.q_lower, arm.q_upper
    ws_lo, ws_hi = np.array([-300.0, -300.0, 54.45]), np.array([300.0, 300.0, 389.45])
    q = np.array([0.0, -0.5, 0.5, 0.5])
    q_safe, notes = safe_goal(q, q + [0.0, 0.0, 5.0, 0.0], lo, hi, 0.3, arm.fk, ws_lo, ws_hi)
    assert q_safe[2] <= hi[2] + 1e-12 and np.max(np.abs(q_safe - q)) <= 0.3 + 1e-12
    assert any("joint limit" in n for n in notes) and any("step limit" in n for n in notes)
    # a step that would put the gripper below the table is cut at the box
    q_down = np.array([0.0, 0.9, 0.9, 0.0])
    q_safe, notes = safe_goal(q, q_down, lo, hi, 1.0, arm.fk, ws_lo, ws_hi)
    assert arm.fk(q_safe)[2] >= 54.45 - 1e-6 and any("workspace" in n for n in notes)
    assert safe_goal(q, [np.nan] * 4, lo, hi, 0.3, arm.fk, ws_lo, ws_hi)[0].tolist() == q.tolist()


@needs_sdk
def test_run_without_armed_is_refused_before_the_bus_with_no_run_directory(tmp_path):
    """`rampc run` of a hardware scenario without --armed: exit 2, one line naming the fix
    (and `rampc probe`), no run directory, not one packet on the bus."""
    with ServoBusEmulator() as emu:
        env = {k: v for k, v in os.environ.items() if k != "RAMPC_ARMED"}
        proc = subprocess.run(rampc_cmd("run", HW_SCENARIO, "--set", f"backend.port={emu.port}",
                                        "--rerun", "off", "--out", tmp_path, "--duration", "1.5"),
                              capture_output=True, text=True, timeout=120, env=env)
        assert sum(emu.seen.values()) == 0  # the bus was never touched
    assert proc.returncode == 2, proc.stderr
    lines = proc.stderr.strip().splitlines()
    assert len(lines) == 1 and "--armed" in lines[0] and "rampc probe" in lines[0], lines
    assert proc.stdout == "" and list(tmp_path.iterdir()) == []


@needs_sdk
def test_the_backend_alone_still_refuses_to_enable_torque_without_arming(tmp_path):
    """The API path (no CLI): the backend's own read-only check, then NotArmedError."""
    with ServoBusEmulator() as emu:
        outcome = _run(emu.port, tmp_path, armed=False)
        assert not [e for e in emu.events if e.kind.startswith("torque")]
        assert all(emu.torque(i) == 0 for i in range(1, 6))
    assert outcome.status == "failed" and "refusing to move the arm without --armed" in outcome.error
    manifest = json.loads(outcome.run_dir.manifest_path.read_text())
    assert manifest["hardware"]["exit"] == "torque was never enabled (nothing moved)"


@pytest.mark.slow
@needs_sdk
def test_armed_run_through_the_cli_completes_and_leaves_torque_off(tmp_path):
    flag, env = _armed_cli()
    with ServoBusEmulator() as emu:  # the sleep pose, as the arm powers up: it moves to q0 first
        # retries=10: on a loaded 2-core machine the emulator thread can miss the SDK's 34 ms
        # reply window a few times in a row (an honest failure now, no longer hidden)
        proc = subprocess.run(rampc_cmd("run", HW_SCENARIO, *flag, "--set", f"backend.port={emu.port}",
                                        "--set", "backend.retries=10", "--rerun", "off", "--out", tmp_path, "--duration", "1.5"),
                              capture_output=True, text=True, timeout=120, env=env)
        assert proc.returncode == 0, proc.stderr
        assert all(emu.torque(i) == 0 for i in range(1, 6))  # on_exit: rest, then torque off
        q_end = [emu.register(i, 132) for i in range(1, 5)]
    from rampc_cli.dxl.servo import rad_to_ticks
    from rampc_cli.plants.pincherx.kinematics import SLEEP_POSE

    assert np.allclose(q_end, [rad_to_ticks(q) for q in SLEEP_POSE], atol=3)  # back at rest
    assert "rampc: arm: moved to the sleep pose" in proc.stderr  # once, on stderr
    assert proc.stderr.count("rampc: arm:") == 1
    assert "torque off confirmed on ID(s) 1,2,3,4,5" in proc.stderr
    run_dir = Path(proc.stdout.strip().splitlines()[-1])
    assert json.loads((run_dir / "manifest.json").read_text())["status"] == "completed"
    events = [m for _, m in _events(run_dir)]
    assert any("moved to the start pose" in m for m in events)
    latencies = [m for m in events if "loop latency" in m]
    assert len(latencies) == 2  # one per cycle
    from rampc_cli.record.mcap_read import read_mcap

    log = read_mcap(run_dir / "log.mcap")
    timing = log.messages["/hardware/timing"]
    assert len(timing) == 2  # the figures themselves: benchmarks/bench_dynamixel.py
    # latency = read + compute + (IK and safety) + write: its parts never exceed it
    assert all(m["latency"] >= m["read"] + m["compute"] + m["write"] - 1e-9 > 0 for m in timing)
    assert len(log.messages["/arm/joints"]) == 3 and "/arm/target" in log.messages


def _run_cli(port: str, tmp_path: Path, *, duration: float, sets=()):
    """`rampc run --armed` in its own process, as a user runs it (the emulator thread then
    never waits for this process's interpreter lock: its replies keep their timing)."""
    flag, env = _armed_cli()
    proc = subprocess.run(rampc_cmd("run", HW_SCENARIO, *flag, "--set", f"backend.port={port}",
                                    *[a for s in sets for a in ("--set", s)], "--rerun", "off",
                                    "--out", tmp_path, "--duration", str(duration)),
                          capture_output=True, text=True, timeout=180, env=env)
    return proc, Path(proc.stdout.strip().splitlines()[-1])


def _hardware_record(run_dir: Path) -> dict:
    """What a run left: manifest, /controller/event, /hardware/safe_stop, /hardware/fault."""
    from rampc_cli.record.mcap_read import read_mcap

    log = read_mcap(run_dir / "log.mcap")
    return {"manifest": json.loads((run_dir / "manifest.json").read_text()),
            "events": [(m["level"], m["message"]) for m in log.messages.get("/controller/event", [])],
            "safe_stop": log.messages.get("/hardware/safe_stop", []),
            "fault": [m["message"] for m in log.messages.get("/hardware/fault", [])]}


# fault × outcome: (fault spec, extra --set, manifest status, text in the error or an event,
# per-servo torque rampc recorded (-1: no reply)). A survived fault is a retry warning (its
# number can grow by one when a loaded machine starves the emulator thread). The cases run
# with RETRIES (ROOMY): on a loaded 2-core machine the emulator thread can miss the SDK's 34 ms
# reply window a few times in a row, in start-up too (an honest failure, before the fault
# fires); except the late replies of 300 ms, which only the default 3 retries (4 reads of
# ~34 ms) never wait out.
# Each servo sees 16 packets before the first cycle, 2 per cycle: after=17 fires in cycle 1
# (its sync read); the run has that one cycle (FAULT_RUN_S), so with on_exit=rest the packets
# from 19 on are the move back to rest, two a step: after=26 fires in its 5th step.
FAULT_RUN_S = 0.75  # one cycle of T = 0.75 s: every fault fires in it or in the move after it
SURVIVED_RUN_S = 1.5  # a survived fault: a second cycle, whose update logs the retry warning
RETRIES = 10
SPENT = f"failed {RETRIES + 1} times"  # a fault that lasts: every retry spent
ROOMY = [*FAST, f"backend.retries={RETRIES}"]
REST = ["controller.solver=online", "backend.on_exit=rest", f"backend.retries={RETRIES}"]
FAULT_TABLE = [
    ("drop:id=3,after=17,count=2", ROOMY, "completed", "sync read succeeded on retry", [0] * 5),
    ("crc:id=2,after=17,count=1", ROOMY, "completed", "sync read succeeded on retry", [0] * 5),
    ("late:id=1,delay_ms=60,after=17,count=1", ROOMY, "completed", "sync read succeeded on retry", [0] * 5),
    ("drop:id=3,after=17", ROOMY, "failed", f"sync read of present positions {SPENT}", [0, 0, -1, 0, 0]),
    ("crc:id=2,after=17", ROOMY, "failed", f"sync read of present positions {SPENT}", [0, -1, 0, 0, 0]),
    ("late:delay_ms=300,after=17", FAST, "aborted_safe", "sync read of present positions failed 4 times", [0] * 5),
    ("vanish:id=4,after=17", ROOMY, "failed", f"sync read of present positions {SPENT}", [0, 0, 0, -1, 0]),
    ("overload:id=2,after=17", ROOMY, "aborted_safe", "hardware error: servo 2: overload error", [0] * 5),
    ("vanish:id=4,after=26", REST, "failed", "moving back to the sleep pose failed", [0, 0, 0, -1, 0]),
    ("overload:id=2,after=26", REST, "aborted_safe", "moving back to the sleep pose failed", [0] * 5),
]


@needs_sdk
@pytest.mark.parametrize("fault, sets, status, expect, torque", FAULT_TABLE,
                         ids=[f"{f}-{'rest' if s is REST else 'off'}" for f, s, *_ in FAULT_TABLE])
def test_each_injected_fault_ends_with_an_honest_status_record_and_torque_off(
        arm_at_q0, tmp_path, fault, sets, status, expect, torque):
    emu, port = arm_at_q0(fault)
    duration = SURVIVED_RUN_S if status == "completed" else FAULT_RUN_S
    proc, run_dir = _run_cli(port, tmp_path, duration=duration, sets=sets)
    assert [e.kind for e in emu.events if e.kind.startswith("fault")], f"the fault never fired: {proc.stderr}"
    assert all(emu.torque(i) == 0 for i in range(1, 6))  # torque off in the emulator, every case
    rec = _hardware_record(run_dir)
    m = rec["manifest"]
    assert m["status"] == status, m["error"]
    assert proc.returncode == (0 if status == "completed" else 1)
    (stop,) = rec["safe_stop"]  # the per-servo result of the torque-off attempt is in the MCAP
    assert stop["ids"] == [1, 2, 3, 4, 5] and stop["torque"] == torque
    assert stop["safe"] == (torque == [0] * 5) == m["hardware"]["safe"]
    assert {int(k): v["torque"] for k, v in m["hardware"]["servos"].items()} == {
        i: (None if t == -1 else t) for i, t in zip(range(1, 6), torque)}
    messages = [msg for _, msg in rec["events"]]
    if status == "completed":
        assert m["error"] is None and not rec["fault"] and m["ending"] == "completed"
        assert any(expect in msg for msg in messages), messages
        return
    assert m["ending"] == status and expect in m["error"]
    assert rec["fault"] and expect in rec["fault"][0]  # /hardware/fault
    assert any(lv == "error" and expect in msg for lv, msg in rec["events"])  # /controller/event
    if -1 in torque:  # honest: rampc could not see the torque state of the silent servo
        silent = ",".join(str(i) for i, t in zip(range(1, 6), torque) if t == -1)
        assert f"ID(s) {silent}: no reply to the torque check" in m["hardware"]["exit"]
        assert "lost power" not in m["hardware"]["exit"]
    else:
        assert "torque off confirmed on ID(s) 1,2,3,4,5" in m["hardware"]["exit"]
    if fault.startswith("overload"):
        assert m["hardware"]["servos"]["2"]["hw_error"] == 0x20


@pytest.mark.slow
@needs_sdk
def test_sigkill_of_the_controller_leaves_the_servos_stopped_by_the_bus_watchdog(arm_at_q0, tmp_path):
    emu, port = arm_at_q0()
    flag, env = _armed_cli()
    proc = subprocess.Popen(rampc_cmd("run", HW_SCENARIO, *flag, "--set", f"backend.port={port}",
                                      *[a for s in FAST for a in ("--set", s)],
                                      "--rerun", "off", "--out", tmp_path),
                            stdout=subprocess.DEVNULL, stderr=subprocess.DEVNULL,
                            env=env)
    try:
        deadline = time.monotonic() + 60
        while emu.seen.get(1, 0) < STARTUP_PACKETS + 2:  # one cycle in
            assert proc.poll() is None and time.monotonic() < deadline
            time.sleep(0.05)
        assert all(emu.torque(i) == 1 for i in range(1, 6))
        proc.send_signal(signal.SIGKILL)
        proc.wait(10)
        # watchdog_ms = 1000 in the scenario: Bus Watchdog Error on every servo
        assert _wait(lambda: all(emu.register(i, 98) == 0xFF for i in range(1, 6)), WAIT)
        assert all(emu.torque(i) == 1 for i in range(1, 6))  # stopped and holding
        before = [emu.register(i, 132) for i in range(1, 5)]
        time.sleep(0.2)
        assert [emu.register(i, 132) for i in range(1, 5)] == before
        assert any(e.kind == "bus watchdog" for e in emu.events)
    finally:
        if proc.poll() is None:
            proc.kill()


@needs_sdk
def test_ctrl_c_stops_after_the_cycle_and_leaves_torque_off(arm_at_q0, tmp_path):
    emu, port = arm_at_q0()
    flag, env = _armed_cli()
    proc = subprocess.Popen(rampc_cmd("run", HW_SCENARIO, *flag, "--set", f"backend.port={port}",
                                      *[a for s in FAST for a in ("--set", s)],
                                      "--rerun", "off", "--out", tmp_path),
                            stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True,
                            env=env)
    deadline = time.monotonic() + 60
    while emu.seen.get(1, 0) < STARTUP_PACKETS + 2:
        assert proc.poll() is None and time.monotonic() < deadline
        time.sleep(0.05)
    proc.send_signal(signal.SIGINT)
    out, err = proc.communicate(timeout=60)
    assert proc.returncode == 130, err
    assert all(emu.torque(i) == 0 for i in range(1, 6))
    run_dir = Path(out.strip().splitlines()[-1])
    assert json.loads((run_dir / "manifest.json").read_text())["status"] == "interrupted"


@needs_sdk
def test_a_servo_that_comes_back_rebooted_is_caught(arm_at_q0, tmp_path):
    emu, port = arm_at_q0("vanish:id=3,after=17,back_after=2")  # off the bus for 2 packets
    proc, run_dir = _run_cli(port, tmp_path, duration=FAULT_RUN_S, sets=FAST)
    assert any(e.kind == "back on the bus" for e in emu.events)
    m = json.loads((run_dir / "manifest.json").read_text())
    assert m["status"] == "aborted_safe" and "servo(s) 3 answer again but with torque off" in m["error"]
    assert all(emu.torque(i) == 0 for i in range(1, 6))


@needs_sdk
def test_a_tripped_bus_watchdog_is_detected_and_the_arm_stopped(arm_at_q0):
    """A controller silent for longer than watchdog_ms: the servos hold and refuse goals;
    the backend notices that the joints no longer follow, says why, and stops safely."""
    from rampc_cli.backends.dynamixel import HardwareError
    from rampc_cli.scenario import load_scenario

    emu, port = arm_at_q0()
    scn = load_scenario(str(HW_SCENARIO), [f"backend.port={port}", "backend.watchdog_ms=800"])
    plant = scn.plant.build()
    backend = scn.backend.build(plant, None, scn.plant.x0)
    os.environ["RAMPC_ARMED"] = "1"
    try:
        y, _ = backend.reset(0)
        # a stalled controller: the watchdog (800 ms) trips
        assert _wait(lambda: all(emu.register(i, 98) == 0xFF for i in range(1, 5)), WAIT)
        t = 0.0
        with pytest.raises(HardwareError, match="Bus Watchdog tripped") as exc:
            for _ in range(6):
                y, _ = backend.advance(-0.75 * np.sign(y) * 6.0, t + 0.75)  # toward the target
                t += 0.75
        assert "safe stop: torque off confirmed" in str(exc.value)
    finally:
        os.environ.pop("RAMPC_ARMED", None)
        backend.close()
    assert all(emu.torque(i) == 0 for i in range(1, 6))


def test_missing_sdk_names_the_extra_to_install(monkeypatch):
    from rampc_cli.backends.dynamixel import HardwareError, load_sdk

    monkeypatch.setitem(sys.modules, "dynamixel_sdk", None)  # import fails as if not installed
    with pytest.raises(HardwareError, match=r"pip install 'rampc\[hardware\]'"):
        load_sdk()


@needs_sdk
def test_a_watchdog_trip_in_a_run_ends_aborted_safe_with_the_cause(arm_at_q0, tmp_path):
    """The host stalls (SIGSTOP) longer than watchdog_ms = 1000: the servos stop and refuse
    goals; after SIGCONT the run sees joints that do not follow, names the tripped Bus
    Watchdog, turns torque off and ends aborted_safe (exit 1)."""
    emu, port = arm_at_q0()
    flag, env = _armed_cli()
    proc = subprocess.Popen(rampc_cmd("run", HW_SCENARIO, *flag, "--set", f"backend.port={port}",
                                      *[a for s in FAST for a in ("--set", s)],
                                      "--rerun", "off", "--out", tmp_path),
                            stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True, env=env)
    try:
        deadline = time.monotonic() + 60
        while emu.seen.get(1, 0) < STARTUP_PACKETS + 3:  # cycle 1 written and read, cycle 2 written
            assert proc.poll() is None and time.monotonic() < deadline
            time.sleep(0.02)
        proc.send_signal(signal.SIGSTOP)
        assert _wait(lambda: all(emu.register(i, 98) == 0xFF for i in range(1, 6)), WAIT)  # tripped while stalled
        proc.send_signal(signal.SIGCONT)
        out, err = proc.communicate(timeout=60)
    finally:
        if proc.poll() is None:
            proc.kill()
    assert proc.returncode == 1, err
    assert all(emu.torque(i) == 0 for i in range(1, 6))
    rec = _hardware_record(Path(out.strip().splitlines()[-1]))
    m = rec["manifest"]
    assert m["status"] == m["ending"] == "aborted_safe" and "Bus Watchdog tripped" in m["error"]
    assert rec["fault"] and "Bus Watchdog tripped" in rec["fault"][0]
    assert rec["safe_stop"][0]["torque"] == [0] * 5


@needs_sdk
def test_armed_without_the_bus_watchdog_is_refused_unless_no_watchdog_is_given(arm_at_q0, tmp_path):
    emu, port = arm_at_q0()
    nowd = ["backend.watchdog_ms=null", *FAST]
    out = _run(port, tmp_path, duration=0.75, sets=nowd)  # armed, no --no-watchdog
    assert out.status == "failed" and "refusing an armed run with the Bus Watchdog off" in out.error
    assert "--no-watchdog" in out.error
    assert not [e for e in emu.events if e.kind.startswith("torque")]  # never enabled
    flag, env = _armed_cli()
    proc = subprocess.run(rampc_cmd("run", HW_SCENARIO, *flag, "--no-watchdog", "--set", f"backend.port={port}",
                                    *[a for s in nowd for a in ("--set", s)], "--rerun", "off",
                                    "--out", tmp_path, "--duration", "0.75"),
                          capture_output=True, text=True, timeout=120, env=env)
    assert proc.returncode == 0, proc.stderr
    assert all(emu.torque(i) == 0 for i in range(1, 6))
    assert all(emu.register(i, 98) == 0 for i in range(1, 6))  # the watchdog was never armed
    m = json.loads((Path(proc.stdout.strip().splitlines()[-1]) / "manifest.json").read_text())
    assert m["status"] == "completed" and m["hardware"]["no_watchdog"] is True
    assert m["hardware"]["watchdog_ms"] is None and "--no-watchdog" in m["command"]


@needs_sdk
def test_after_any_failure_the_arm_is_not_moved_and_torque_off_is_checked_per_servo(arm_at_q0):
    """What the runner does after an exception in the loop (a controller error, say):
    ``abort()`` — on_fault (torque off), never the move back to rest of on_exit."""
    from rampc_cli.runner import build, close_backend
    from rampc_cli.scenario import load_scenario

    emu, port = arm_at_q0()
    scn = load_scenario(str(HW_SCENARIO), [f"backend.port={port}", "backend.on_exit=rest"])
    comp = build(scn)  # the backend as the runner holds it (inside the noise wrapper)
    os.environ["RAMPC_ARMED"] = "1"
    try:
        comp.backend.reset(0)
        before = [emu.register(i, 132) for i in range(1, 5)]
        assert all(emu.torque(i) == 1 for i in range(1, 6))
    finally:
        os.environ.pop("RAMPC_ARMED", None)
        report = close_backend(comp.backend, failed=True)
    assert all(emu.torque(i) == 0 for i in range(1, 6))
    after = [emu.register(i, 132) for i in range(1, 5)]
    assert max(abs(a - b) for a, b in zip(after, before)) <= 2  # not taken to rest (ticks)
    assert report["stop_mode"] == "torque_off" and report["safe"] is True and report["fault"] is None
    assert [report["servos"][i]["torque"] for i in range(1, 6)] == [0] * 5
    assert report["exit"] == "torque off confirmed on ID(s) 1,2,3,4,5"


@needs_sdk
def test_a_non_finite_input_is_a_fault_not_a_silent_hold(arm_at_q0):
    from rampc_cli.backends.dynamixel import HardwareError
    from rampc_cli.scenario import load_scenario

    emu, port = arm_at_q0()
    scn = load_scenario(str(HW_SCENARIO), [f"backend.port={port}"])
    backend = scn.backend.build(scn.plant.build(), None, scn.plant.x0)
    os.environ["RAMPC_ARMED"] = "1"
    try:
        backend.reset(0)
        with pytest.raises(HardwareError, match="non-finite input u") as exc:
            backend.advance(np.array([np.nan, 0.0, 0.0]), 0.75)
        assert "safe stop: torque off confirmed on ID(s) 1,2,3,4,5" in str(exc.value)
    finally:
        os.environ.pop("RAMPC_ARMED", None)
        report = backend.close()
    assert report["fault"].endswith("non-finite input u = [nan, 0.0, 0.0]") and report["safe"]
    assert all(emu.torque(i) == 0 for i in range(1, 6))


@needs_sdk
def test_a_second_ctrl_c_during_the_return_to_rest_turns_torque_off_at_once(arm_at_q0, tmp_path):
    """The README's promise: Ctrl-C stops after the cycle and the arm heads back to rest;
    a second Ctrl-C during that move turns torque off where the arm is. The run is still
    ``interrupted`` (the user's choice, not a fault), its record complete."""
    from rampc_cli.dxl.servo import rad_to_ticks
    from rampc_cli.plants.pincherx.kinematics import SLEEP_POSE

    emu, port = arm_at_q0()
    flag, env = _armed_cli()
    proc = subprocess.Popen(rampc_cmd("run", HW_SCENARIO, *flag, "--set", f"backend.port={port}",
                                      *[a for s in REST for a in ("--set", s)],
                                      "--rerun", "off", "--out", tmp_path),
                            stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True, env=env)
    try:
        assert _wait(lambda: emu.seen.get(1, 0) >= STARTUP_PACKETS + 2, 60)
        proc.send_signal(signal.SIGINT)
        n0 = emu.seen[1]
        assert _wait(lambda: emu.seen.get(1, 0) >= n0 + 2 + 8, 30)  # the cycle ended; 4 rest steps
        proc.send_signal(signal.SIGINT)
        out, err = proc.communicate(timeout=60)
    finally:
        if proc.poll() is None:
            proc.kill()
    assert proc.returncode == 130, err
    assert all(emu.torque(i) == 0 for i in range(1, 6))
    sleep = [rad_to_ticks(q) for q in SLEEP_POSE]
    assert max(abs(emu.register(i, 132) - sleep[i - 1]) for i in range(1, 5)) > 50  # stopped short
    m = json.loads((Path(out.strip().splitlines()[-1]) / "manifest.json").read_text())
    assert m["status"] == m["ending"] == "interrupted" and m["error"] is None
    assert m["hardware"]["exit"].startswith("return to the sleep pose aborted by SIGINT; torque off confirmed")
    assert m["hardware"]["safe"] is True and m["hardware"]["fault"] is None


@needs_sdk
def test_the_runner_logs_while_the_arm_moves_between_the_goal_write_and_the_deadline(arm_at_q0):
    """issue 13: the backend calls the runner's logging (``set_idle``) once per cycle, after
    the goals are on the servos and before the deadline, so neither the input just applied
    nor the next measurement waits on it. Order, counted on the bus, not time: at the call the
    goals of this cycle are on the servos, and exactly one packet (the deadline's sync read)
    comes after it."""
    from rampc_cli.dxl.servo import rad_to_ticks
    from rampc_cli.scenario import load_scenario

    emu, port = arm_at_q0()
    scn = load_scenario(str(HW_SCENARIO), [f"backend.port={port}"])
    plant = scn.plant.build()
    backend = scn.backend.build(plant, None, scn.plant.x0)
    calls, seen_before = [], []

    def idle():  # the goal write was sent before this call iff the servos show it meanwhile
        _wait(lambda: emu.seen[1] > seen_before[-1], WAIT)  # the emulator thread handles the
        calls.append((emu.seen[1], [emu.register(i, 116) for i in range(1, 5)]))  # sync write

    backend.set_idle(idle)
    os.environ["RAMPC_ARMED"] = "1"
    try:
        y, _ = backend.reset(0)
        t = 0.0
        for cycle in range(2):  # the first cycle, and one after an idle call
            seen_before.append(emu.seen[1])
            y, info = backend.advance(-0.2 * np.sign(y), t + 0.75)
            t += 0.75
            assert len(calls) == cycle + 1
            seen_at_idle, goals = calls[-1]
            assert goals == [rad_to_ticks(q) for q in info["q_goal"]]  # this cycle's goals
            assert seen_at_idle == seen_before[-1] + 1  # after the goal write …
            assert emu.seen[1] == seen_at_idle + 1  # … and before the deadline's read
    finally:
        os.environ.pop("RAMPC_ARMED", None)
        backend.close()
