"""The comparison table of issue 15: ampc, minmax, tube, multistage and nmpc on the aircraft
cases (a) sinusoid, (b) state-dependent, (c) tracking, and (d) the nonlinear poly2 (tube:
linear plants only) — one run each (seed 0), markdown.

Columns, all from each run's ``log.mcap`` / ``metrics.json``:

- RMS x1 (cases a, b) or the RMS tracking error of x1 (case c), on the dense true trajectory;
- the largest violation of X on the dense true trajectory (max over the states);
- the share of updates solved without relaxation: an update counts as relaxed when its
  ``/controller/status.path`` is not an exact solve (``qp``/``nlp``/``explicit``/``online``:
  ``soft``, ``shifted_fallback``, ``unsolved_clipped``…), or ``status.relaxed`` is true
  (tube, multistage), or ``/controller/minmax.violation > 10⁻⁶`` (ampc, minmax: a softened
  node constraint was violated);
- total cost ``∫ℓ dt`` on the true trajectory; solve time median / p95 (ms, this machine,
  from the same runs; ``benchmarks/bench_baselines.py`` repeats them without logging).

    python benchmarks/baselines_table.py [--out runs/baselines]
"""

from __future__ import annotations

import argparse
import sys
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(ROOT))
sys.path.insert(0, str(ROOT / "benchmarks"))

from bench_baselines import CASE_NAMES, CASES, METHODS, load  # noqa: E402

from rampc_cli.record.mcap_read import read_mcap  # noqa: E402
from rampc_cli.runner import execute  # noqa: E402

EXACT = {"qp", "nlp", "explicit", "online"}


def unrelaxed_share(log) -> float:
    status = log.messages.get("/controller/status", [])
    viol = {m["step"]: m.get("violation", 0.0) for m in log.messages.get("/controller/minmax", [])}
    ok = sum(1 for m in status if m.get("path") in EXACT and not m.get("relaxed", False)
             and viol.get(m["step"], 0.0) <= 1e-6)
    return ok / len(status) if status else float("nan")


def row(case: str, method: str, name: str, out: Path) -> str:
    res = execute(load(name), out, rerun="off", logger="inline", warn=lambda msg: None)
    if res.status != "completed":
        raise SystemExit(f"{name}: {res.status}: {res.error}")
    m = res.metrics
    log = read_mcap(res.run_dir.path / "log.mcap")
    rms = m["rms_tracking.x1"] if case == "c" else m["rms.x1"]
    viol = max(v for k, v in m.items() if k.startswith("max_violation.x"))
    return (f"| {CASE_NAMES[case]} | {method} | `{name}` | {rms:.3f} | {viol:.3f} | "
            f"{100 * unrelaxed_share(log):.0f} % | {m['total_cost']:.3f} | "
            f"{m['solve_time_ms.median']:.3f} / {m['solve_time_ms.p95']:.3f} |")


def main(argv=None):
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--out", default="runs/baselines", type=Path)
    ap.add_argument("--cases", default="a,b,c,d")
    args = ap.parse_args(argv)
    print("| case | method | scenario | RMS x1 (c: x1 − 2) | max violation of X | updates "
          "without relaxation | total cost ∫ℓ dt | solve time median / p95 [ms] |")
    print("|---|---|---|---|---|---|---|---|")
    for case in args.cases.split(","):
        for method in METHODS:
            if method in CASES[case]:
                print(row(case, method, CASES[case][method], args.out), flush=True)
            else:
                print(f"| {CASE_NAMES[case]} | {method} | — | n/a: linear plants only | | | | |")


if __name__ == "__main__":
    main()
