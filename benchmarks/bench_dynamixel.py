"""Benchmark of the hardware path against the servo-bus emulator (the real DYNAMIXEL SDK
on a pty): the figures that were timing asserts in tests/backends/test_dynamixel.py.

Reports medians over repeats (machines here are small and noisy):
- one sync read of the five Present Positions (the bus alone) — the baseline;
- the SDK's wait for a servo that is absent (a unicast read of ID 9; ~34 ms by its
  packet timeout), as a ratio against the sync read;
- the ``dynamixel`` backend's per-cycle loop latency (sync read → goals written) in a
  3-cycle armed run of scenarios/pincherx_reach_hw.yaml, median / p95 / max, and as a
  ratio against the sync read;
- the safe stop: torque off on five servos confirmed one by one (``SafeStop.make_safe``).

    python benchmarks/bench_dynamixel.py [--repeats 5]
"""

from __future__ import annotations

import argparse
import json
import os
import statistics
import sys
import tempfile
import time
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(ROOT))

import dynamixel_sdk as sdk  # noqa: E402

from rampc_cli.dxl.emulator import ServoBusEmulator  # noqa: E402
from rampc_cli.record.mcap_read import read_mcap  # noqa: E402
from rampc_cli.runner import execute  # noqa: E402
from rampc_cli.scenario import load_scenario  # noqa: E402

HW = ROOT / "scenarios" / "pincherx_reach_hw.yaml"


def bus_figures(repeats: int) -> dict:
    with ServoBusEmulator() as emu:
        port = sdk.PortHandler(emu.port)
        port.openPort()
        port.setBaudRate(1_000_000)
        ph = sdk.PacketHandler(2.0)
        g = sdk.GroupSyncRead(port, ph, 132, 4)
        for i in range(1, 6):
            g.addParam(i)
        sync, absent = [], []
        for _ in range(max(20, 10 * repeats)):
            t = time.perf_counter()
            assert g.txRxPacket() == sdk.COMM_SUCCESS
            sync.append(time.perf_counter() - t)
        for _ in range(repeats):
            t = time.perf_counter()
            assert ph.read4ByteTxRx(port, 9, 132)[1] == sdk.COMM_RX_TIMEOUT
            absent.append(time.perf_counter() - t)
        port.closePort()
    return {"sync_read_ms": 1e3 * statistics.median(sync), "absent_servo_ms": 1e3 * statistics.median(absent)}


def run_figures(repeats: int) -> dict:
    lat, stop = [], []
    q0 = list(load_scenario(str(HW)).plant.q0) + [0.0]
    os.environ["RAMPC_ARMED"] = "1"
    try:
        for _ in range(repeats):
            with ServoBusEmulator(q0=q0) as emu, tempfile.TemporaryDirectory() as tmp:
                scn = load_scenario(str(HW), [f"backend.port={emu.port}", "controller.solver=online",
                                              "backend.on_exit=torque_off"], duration=2.25)
                out = execute(scn, Path(tmp), rerun="off", logger="inline")
                assert out.status == "completed", out.error
                lat += [m["latency"] for m in read_mcap(out.run_dir.path / "log.mcap").messages["/hardware/timing"]]
            # the safe stop alone, on a fresh bus with torque on
            with ServoBusEmulator(q0=q0) as emu:
                scn = load_scenario(str(HW), [f"backend.port={emu.port}", "backend.move_to_start=false"])
                backend = scn.backend.build(scn.plant.build(), None, scn.plant.x0)
                backend.reset(0)
                t = time.perf_counter()
                backend.safe_stop.make_safe("torque_off")
                stop.append(time.perf_counter() - t)
                backend.safe_stop.done = True
                backend.close()
    finally:
        os.environ.pop("RAMPC_ARMED", None)
    lat.sort()
    return {"cycles": len(lat), "latency_median_ms": 1e3 * statistics.median(lat),
            "latency_p95_ms": 1e3 * lat[min(len(lat) - 1, int(0.95 * len(lat)))],
            "latency_max_ms": 1e3 * lat[-1], "safe_stop_ms": 1e3 * statistics.median(stop)}


def main():
    ap = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    ap.add_argument("--repeats", type=int, default=5)
    args = ap.parse_args()
    bus = bus_figures(args.repeats)
    run = run_figures(args.repeats)
    out = {**bus, **run,
           "absent_over_sync_read": bus["absent_servo_ms"] / bus["sync_read_ms"],
           "latency_over_sync_read": run["latency_median_ms"] / bus["sync_read_ms"]}
    print(json.dumps({k: round(v, 3) if isinstance(v, float) else v for k, v in out.items()}, indent=2))


if __name__ == "__main__":
    main()
