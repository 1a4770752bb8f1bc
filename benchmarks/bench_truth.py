"""The simulator's truth per held interval: ``backend.method: exact`` (the closed-form
solution of a linear plant under an exosystem disturbance, rampc_cli/backends/exact.py)
against SciPy's DOP853 at the shipped tolerances, on aircraft_nmpc (sinusoidal Δ), in one
process: medians of repeated 200-interval sequences and their ratio, and the largest state
difference between the two over the sequence.

    python benchmarks/bench_truth.py [--repeats 7]
"""

from __future__ import annotations

import argparse
import os
import statistics
import sys
import time
from pathlib import Path

import numpy as np

ROOT = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(ROOT))

from rampc_cli.backends.disturbances import plant_disturbance  # noqa: E402
from rampc_cli.backends.sim import SimBackend  # noqa: E402
from rampc_cli.scenario import load_scenario  # noqa: E402

SCN = str(ROOT / "scenarios" / "aircraft_nmpc.yaml")


def sequence(method: str, intervals: int = 200):
    """``(seconds per interval, final states)`` of one sequence of held inputs."""
    scn = load_scenario(SCN, [f"backend.method={method}"])
    plant = scn.plant.build()
    backend = SimBackend(scn.backend, plant, plant_disturbance(scn.disturbance, plant), scn.plant.x0)
    backend.reset()
    backend.advance(np.zeros(1), 0.1)  # first use: imports, the propagator
    xs = []
    t0 = time.perf_counter()
    for k in range(1, intervals + 1):
        y, _ = backend.advance(np.array([0.5 * np.sin(k)]), (k + 1) * 0.1)
        xs.append(y)
    return (time.perf_counter() - t0) / intervals, np.array(xs)


def main():
    ap = argparse.ArgumentParser()
    ap.add_argument("--repeats", type=int, default=7)
    args = ap.parse_args()
    print(f"load average at start: {' '.join(f'{x:.2f}' for x in os.getloadavg())}")
    runs = {"exact": [], "DOP853": []}
    for _ in range(args.repeats):
        for m in runs:
            runs[m].append(sequence(m))
    med = {m: statistics.median(t for t, _ in r) for m, r in runs.items()}
    diff = float(np.max(np.abs(runs["exact"][0][1] - runs["DOP853"][0][1])))
    print(f"aircraft_nmpc, 200 held intervals of 0.1 s, medians of {args.repeats}:")
    print(f"  exact  {med['exact'] * 1e3:.3f} ms an interval")
    print(f"  DOP853 {med['DOP853'] * 1e3:.3f} ms an interval (rtol 1e-8, atol 1e-10)")
    print(f"  ratio exact/DOP853 {med['exact'] / med['DOP853']:.3f}; largest state difference {diff:.2e}")
    print(f"load average at end: {' '.join(f'{x:.2f}' for x in os.getloadavg())}")


if __name__ == "__main__":
    main()
