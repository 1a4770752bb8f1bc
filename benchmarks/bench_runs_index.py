"""The run index over 10 000 synthetic runs: a query cold (index built from the manifests),
warm (nothing changed), and after 100 manifests changed, against reading every manifest and
metrics file directly (the baseline, same run). Then a sweep's way of indexing its points
(``RunIndex.add``): ``--points`` points one transaction per point against one per batch of
``sweep.table.BATCH_POINTS`` (the sweep's way).

    python benchmarks/bench_runs_index.py [--runs 10000] [--repeats 5] [--points 1000]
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
    ap.add_argument("--points", type=int, default=1000)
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
    if a.points:
        batches(a.points, a.repeats)


def batches(n: int, repeats: int) -> None:
    """A sweep's points into the index: one transaction per point vs per batch."""
    from rampc_cli.sweep.table import BATCH_POINTS

    with tempfile.TemporaryDirectory() as tmp:
        root = Path(tmp) / "runs"
        points = make_runs(root, n)
        per_point, per_batch = [], []
        for _ in range(repeats):
            (root / INDEX_FILE).unlink(missing_ok=True)
            index = RunIndex(root)
            per_point.append(timed(lambda index=index: [index.add([d]) for d in points]))
            (root / INDEX_FILE).unlink(missing_ok=True)
            index = RunIndex(root)
            per_batch.append(timed(lambda index=index: [index.add(points[i:i + BATCH_POINTS])
                                                        for i in range(0, n, BATCH_POINTS)]))
    med = statistics.median
    print(f"{n} sweep points into the index, medians of {repeats}:")
    print(f"  one transaction per point (baseline):              {med(per_point):.3f} s")
    print(f"  {f'one per batch of {BATCH_POINTS} (the sweep' + chr(39) + 's way):':<50}{med(per_batch):.3f} s  "
          f"({med(per_batch) / med(per_point):.3f}× baseline)")


if __name__ == "__main__":
    main()
