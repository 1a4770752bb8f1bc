"""Benchmark: LAMPC solve time per sample against the interval it plans for (issue 4).

On scenarios/crane_lampc.yaml (or ``--scenario``), for each of ``--repeats`` closed-loop
runs (seeds 0, 1, …; no sinks, so only the controller and the simulator run) it records,
per sample ``t_k``:

- the IPOPT solve time (``/controller/solve_time``) and the whole ``controller.step``
  wall time (warm start (3.11), solve, bookkeeping);
- the inter-sample interval ``Δt_0*`` the same solve produces (``t_{k+1} − t_k``).

A self-triggered controller must finish computing inside the interval it plans for, so it
reports the solve and step times (median, p95, max, in ms), the share of samples where
they fit inside ``Δt_0*``, and the worst ratio time/``Δt_0*`` (with where it happened;
the first, cold-started solve is reported apart). Wall times on a shared machine are noisy:
read medians.

    python benchmarks/bench_lampc.py [--repeats 3] [--scenario scenarios/crane_lampc.yaml]
"""

from __future__ import annotations

import argparse
import json
import sys
import time
from pathlib import Path

import numpy as np
import yaml

ROOT = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(ROOT))

from rampc_cli.record.sink import NullSink  # noqa: E402
from rampc_cli.runner import StopFlag, build, closed_loop  # noqa: E402
from rampc_cli.scenario import Scenario  # noqa: E402


def one_run(scn: Scenario) -> dict[str, np.ndarray]:
    comp = build(scn)
    rec = {"t": [], "solve": [], "step": [], "dt0": [], "path": []}
    step = comp.controller.step

    def timed_step(t, y):
        t0 = time.perf_counter()
        cmd = step(t, y)
        rec["step"].append(time.perf_counter() - t0)
        rec["t"].append(t)
        rec["solve"].append(cmd.info["/controller/solve_time"]["solve_time"])
        rec["dt0"].append(cmd.info["/lampc/interval"]["dt0"])
        rec["path"].append(cmd.info["/controller/status"]["path"])
        return cmd

    comp.controller.step = timed_step
    closed_loop(scn, comp, NullSink(), StopFlag())
    comp.backend.close()
    return {k: np.asarray(v) for k, v in rec.items()}


def stats_ms(x: np.ndarray) -> dict:
    return {"median": float(np.median(x) * 1e3), "p95": float(np.percentile(x, 95) * 1e3),
            "max": float(x.max() * 1e3)}


def fit(times: np.ndarray, dt0: np.ndarray, t: np.ndarray) -> dict:
    ratio = times / dt0
    k = int(np.argmax(ratio))
    return {"fits_share": float(np.mean(times < dt0)), "worst_ratio": float(ratio[k]),
            "worst_at_t": float(t[k]), "median_ratio": float(np.median(ratio))}


def main(argv=None) -> dict:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--repeats", type=int, default=3)
    ap.add_argument("--scenario", default=str(ROOT / "scenarios" / "crane_lampc.yaml"))
    ap.add_argument("--json", action="store_true", help="print the result as JSON only")
    args = ap.parse_args(argv)
    base = yaml.safe_load(Path(args.scenario).read_text())
    runs = [one_run(Scenario.model_validate({**base, "seed": s})) for s in range(args.repeats)]
    cold = np.array([r["solve"][0] for r in runs])
    warm = {k: np.concatenate([r[k][1:] for r in runs]) for k in runs[0]}
    allr = {k: np.concatenate([r[k] for r in runs]) for k in runs[0]}
    out = {
        "scenario": Path(args.scenario).name, "repeats": args.repeats,
        "samples_per_run": [int(len(r["t"])) for r in runs],
        "interval_ms": {**stats_ms(allr["dt0"]), "min": float(allr["dt0"].min() * 1e3)},
        "solve_ms": stats_ms(allr["solve"]), "step_ms": stats_ms(allr["step"]),
        "cold_first_solve_ms": [float(c * 1e3) for c in cold],
        "solve_fits_interval": fit(allr["solve"], allr["dt0"], allr["t"]),
        "step_fits_interval": fit(allr["step"], allr["dt0"], allr["t"]),
        "warm_only": {"solve_ms": stats_ms(warm["solve"]),
                      "solve_fits_interval": fit(warm["solve"], warm["dt0"], warm["t"]),
                      "step_fits_interval": fit(warm["step"], warm["dt0"], warm["t"])},
        "fallbacks": int(sum(p != "nlp" for p in allr["path"])),
    }
    if args.json:
        print(json.dumps(out, indent=2))
        return out
    s, sf, st = out["solve_ms"], out["solve_fits_interval"], out["step_fits_interval"]
    iv = out["interval_ms"]
    print(f"{out['scenario']}: {args.repeats} runs (seeds 0..{args.repeats - 1}), "
          f"{sum(out['samples_per_run'])} samples, {out['fallbacks']} fallbacks")
    print(f"  interval Δt_0*  : min {iv['min']:.1f} ms, median {iv['median']:.1f} ms, max {iv['max']:.1f} ms")
    print(f"  IPOPT solve     : median {s['median']:.2f} ms, p95 {s['p95']:.2f} ms, max {s['max']:.2f} ms")
    print(f"  controller.step : median {out['step_ms']['median']:.2f} ms, p95 {out['step_ms']['p95']:.2f} ms, "
          f"max {out['step_ms']['max']:.2f} ms")
    print(f"  solve < Δt_0*   : {sf['fits_share']:.1%} of samples; ratio median {sf['median_ratio']:.3f}, "
          f"worst {sf['worst_ratio']:.3f} (t_k = {sf['worst_at_t']:.3f} s)")
    print(f"  step  < Δt_0*   : {st['fits_share']:.1%} of samples; worst ratio {st['worst_ratio']:.3f} "
          f"(t_k = {st['worst_at_t']:.3f} s)")
    w = out["warm_only"]
    print(f"  without the cold first solve ({', '.join(f'{c:.1f}' for c in out['cold_first_solve_ms'])} ms): "
          f"solve max {w['solve_ms']['max']:.2f} ms, fits {w['solve_fits_interval']['fits_share']:.1%}, "
          f"worst ratio {w['solve_fits_interval']['worst_ratio']:.3f}")
    return out


if __name__ == "__main__":
    main()
