"""Benchmark of RerunSink start-up and shut-down in the modes that must not wait on a viewer.

The figures the test suite used to assert (tests/record/test_rerun_sink.py: "< 2 s"), measured
here instead: open + 10 steps of messages + close of a RerunSink writing an .rrd, as
medians over repeats, for

- ``save`` (the baseline: a file only),
- ``auto`` with no viewer listening (must fall back to the file without GrpcSink's 5 s
  connect wait, docs/ecosystem.md §1),
- ``spawn`` with no display (must warn and save without ``rr.spawn``'s ~11 s),

and each as a ratio against ``save`` in the same process.

    python benchmarks/bench_rerun_sink.py [--repeats 5]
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

from rampc_cli.record import rerun_sink  # noqa: E402
from rampc_cli.record.rerun_sink import RerunSink  # noqa: E402
from rampc_cli.record.sink import RunMeta, SignalInfo  # noqa: E402

URL = "rerun+http://127.0.0.1:9876/proxy"


def once(mode: str, tmp: Path) -> float:
    meta = RunMeta("bench", "bench", tmp, {}, signals={"/plant/y": {"y": SignalInfo(["x1", "x2"])}})
    sink = RerunSink(mode, tmp / f"{mode}.rrd", url=URL, warn=lambda msg: None)
    t0 = time.perf_counter()
    sink.open(meta)
    for k in range(10):
        sink.write("/plant/y", 0.01 * k, k, {"t": 0.01 * k, "step": k, "y": [1.0, 2.0]})
    sink.close()
    return time.perf_counter() - t0


def main() -> None:
    ap = argparse.ArgumentParser()
    ap.add_argument("--repeats", type=int, default=5)
    args = ap.parse_args()
    if rerun_sink.viewer_listening(URL):
        sys.exit("a Rerun viewer listens on :9876: close it (auto would stream to it)")
    os.environ.pop("DISPLAY", None)
    os.environ.pop("WAYLAND_DISPLAY", None)
    out = {}
    with tempfile.TemporaryDirectory() as d:
        for mode in ("save", "auto", "spawn"):
            times = [once(mode, Path(d)) for _ in range(args.repeats)]
            out[mode] = {"median_s": round(statistics.median(times), 4), "max_s": round(max(times), 4)}
    base = out["save"]["median_s"]
    for mode in ("auto", "spawn"):
        out[mode]["ratio_to_save"] = round(out[mode]["median_s"] / base, 2)
    print(json.dumps(out, indent=2))


if __name__ == "__main__":
    main()
