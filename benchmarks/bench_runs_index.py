"""The run index over 10 000 synthetic runs: a query cold (index built from the manifests),
warm (nothing changed), and after 100 manifests changed, against reading every manifest and
metrics file directly (the baseline, same run).

    python benchmarks/bench_runs_index.py [--runs 10000] [--repeats 5]
"""

from __future__ import annotations

import argparse
import json
import statistics
import tempfile
import time
from pathlib import Path

from rampc_cli.record.index import INDEX_FILE, RunIndex, row_of


def make_runs(root: Path, n: int) -> list[Path]:
    runs = []
    for i in range(n):
        d = root / f"scn{i % 20:02d}" / f"20261219T{i:06d}Z-{i:06x}"
        d.mkdir(parents=True)
        manifest = {"status": "completed", "ending": "completed", "scenario": f"scn{i % 20:02d}",
                    "created": f"2026-12-19T{i:09d}", "plant": "aircraft", "seed": i,
                    "controller": ("nmpc", "ampc", "minmax")[i % 3], "backend": "sim",
                    "name": f"run{i}", "tags": ["even" if i % 2 == 0 else "odd"],
                    "check": {"guaranteed": i % 5 == 0, "verdict": "x"},
                    "versions": {"python": "3.11"}, "command": "rampc run …"}
        (d / "manifest.json").write_text(json.dumps(manifest))
        metrics = {"total_cost": (i * 7919) % 1000 / 100.0, "updates": 100, "fallbacks": 0,
                   **{f"rms.x{j}": 0.1 * j for j in range(4)}}
        (d / "metrics.json").write_text(json.dumps(metrics))
        runs.append(d)
    return runs


def timed(fn) -> float:
    t = time.perf_counter()
    fn()
    return time.perf_counter() - t


def main() -> None:
    ap = argparse.ArgumentParser()
    ap.add_argument("--runs", type=int, default=10_000)
    ap.add_argument("--repeats", type=int, default=5)
    a = ap.parse_args()
    where = ["controller=ampc", "total_cost<5", "tags=odd"]
    with tempfile.TemporaryDirectory() as tmp:
        root = Path(tmp) / "runs"
        runs = make_runs(root, a.runs)
        index = RunIndex(root)
        cold, warm, touched, direct = [], [], [], []
        for r in range(a.repeats):
            (root / INDEX_FILE).unlink(missing_ok=True)
            cold.append(timed(lambda: index.query(where)))
            warm.append(timed(lambda: index.query(where)))
            for d in runs[r * 100:(r + 1) * 100]:
                mf = d / "manifest.json"
                m = json.loads(mf.read_text())
                m["note"] = f"touched {r}"
                mf.write_text(json.dumps(m))
            touched.append(timed(lambda: index.query(where)))
            direct.append(timed(lambda: [row_of(d) for d in sorted(root.glob("*/*"))]))
        hits = len(index.query(where))
    med = statistics.median
    print(f"{a.runs} runs, query {where} → {hits} rows; medians of {a.repeats}:")
    print(f"  read every manifest + metrics directly (baseline): {med(direct):.3f} s")
    print(f"  index cold (built from the manifests):            {med(cold):.3f} s  ({med(cold) / med(direct):.2f}× baseline)")
    print(f"  index warm (nothing changed):                      {med(warm):.3f} s  ({med(warm) / med(direct):.3f}× baseline)")
    print(f"  index after 100 manifests changed:                 {med(touched):.3f} s  ({med(touched) / med(direct):.3f}× baseline)")


if __name__ == "__main__":
    main()
