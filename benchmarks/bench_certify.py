"""Benchmark of the certified plant constants (issue 22 item 3): per built-in plant and
constant, the certified upper bound, the rigorous lower bound, the gap reached and the wall
time of one certificate (interval branch and bound, ``rampc_cli.solvers.certified``; target
gap 5 %, budget 10 s each).

Constants: ``l_x``, ``l_u`` = sup ‖∂f/∂x‖, sup ‖∂f/∂u‖ over X × U (2.3) (``L_f`` (3.13) is
``l_x`` in the 2-norm), ``f_max`` = sup ‖f‖ over X × U, and for a control-affine plant the
drift's ``l_x``, ``f_max`` over X (4.6), (4.7) — in the 2-norm and the ∞-norm.

    python benchmarks/bench_certify.py [--plants twolink,poly2] [--gap 0.05] [--budget 10]
"""

from __future__ import annotations

import argparse
import sys
import time
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(ROOT))

from rampc_cli.registry import PLANTS  # noqa: E402
from rampc_cli.solvers.certified import certify_constant  # noqa: E402


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--plants", default="", help="comma-separated plant types (default: all)")
    ap.add_argument("--gap", type=float, default=0.05)
    ap.add_argument("--budget", type=float, default=10.0)
    a = ap.parse_args()
    types = {cfg.model_fields["type"].default: cfg for cfg in PLANTS}
    chosen = [p for p in a.plants.split(",") if p] or sorted(types)
    print(f"{'plant':18} {'constant':22} {'norm':4} {'upper':>12} {'lower':>12} {'gap':>9} {'time s':>7}  note")
    worst = 0.0
    for name in chosen:
        plant = types[name].example().build()
        jobs = [(f"{w} (X × U)", plant.f, plant.U, w) for w in ("l_x", "l_u", "f_max")]
        if getattr(plant, "drift", None) is not None:
            jobs += [(f"{w} drift (X)", plant.drift, None, w) for w in ("l_x", "f_max")]
        for label, f, U, what in jobs:
            for norm in ("2", "inf"):
                t = time.perf_counter()
                c = certify_constant(f, plant.X, U, what, norm, rel_gap=a.gap, budget=a.budget)
                dt = time.perf_counter() - t
                worst = max(worst, dt)
                gap = "0" if c.gap == 0 else f"{100 * c.gap:.3g} %"
                print(f"{name:18} {label:22} {norm:4} {c.upper:12.6g} {c.lower:12.6g} {gap:>9} {dt:7.2f}  "
                      f"{'; '.join(c.notes) or ('' if c.converged else 'gap not reached')}")
    print(f"slowest certificate: {worst:.2f} s (target ≤ 10 s each)")


if __name__ == "__main__":
    main()
