"""Benchmark: the run-time monitors' cost per loop step (issue 23), on
scenarios/pincherx_reach.yaml (pincherx_sim, EAMPC) and scenarios/poly2_eampc.yaml (sim).

Per scenario, interleaved repeats of the closed loop (no sink) in three variants, medians of
the wall time per step:
- ``monitors``: as shipped (the backend's true rate ``segment_xdot`` and every monitor);
- ``no monitors``: :class:`~rampc_cli.guarantees.monitors.Monitors` inactive (the backend still
  computes ``segment_xdot``);
- ``bare``: no monitors and no ``segment_xdot`` (the backend's rate computation replaced by
  zeros): the loop before issue 23.
Also the mean time inside ``Monitors.update`` in the loop, and each monitor's ``update`` timed
directly (:func:`direct`: each step's inputs replayed, medians; the robust figure on a loaded
machine). Ratios are against ``bare`` from this run.

    python benchmarks/bench_monitors.py [--repeats 15]
"""

from __future__ import annotations

import argparse
import statistics
import sys
import time
from pathlib import Path

import numpy as np

ROOT = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(ROOT))

from rampc_cli.guarantees import monitors as mon  # noqa: E402
from rampc_cli.record.sink import NullSink  # noqa: E402
from rampc_cli.runner import StopFlag, build, closed_loop  # noqa: E402
from rampc_cli.runner import loop as loop_mod  # noqa: E402
from rampc_cli.scenario import load_scenario  # noqa: E402


class Quiet(mon.Monitors):
    def __init__(self, scn, plant, controller):
        super().__init__(scn, plant, controller)
        self.items = []


class Timed(mon.Monitors):
    spent: list = []

    def update(self, *a, **k):
        t0 = time.perf_counter()
        out = super().update(*a, **k)
        Timed.spent.append(time.perf_counter() - t0)
        return out


def no_rates(backend):
    inner = getattr(backend, "inner", backend)
    if hasattr(inner, "_xdot"):
        inner._xdot = lambda: np.zeros(3)
    if hasattr(inner, "rates"):
        inner.rates = lambda ts, xs, u: np.zeros_like(xs)


def once(scn, variant: str) -> float:
    comp = build(scn)
    if variant == "bare":
        no_rates(comp.backend)
    loop_mod.Monitors = {"monitors": Timed, "no monitors": Quiet, "bare": Quiet}[variant]
    t0 = time.perf_counter()
    steps = closed_loop(scn, comp, NullSink(), StopFlag())
    return (time.perf_counter() - t0) / steps


def direct(scn, reps: int = 200) -> dict:
    """Median µs per step of each monitor's ``update`` and of ``Monitors.update`` (each step's
    inputs replayed ``reps`` times)."""
    comp = build(scn)
    ctrl, be = comp.controller, comp.backend
    ctrl.reset(scn.seed)
    y, info = be.reset(scn.seed)
    monitors = mon.Monitors(scn, comp.plant, ctrl)
    per: dict[str, list] = {type(m).__name__: [] for m in monitors.items}
    per["Monitors.update"] = []
    t = 0.0
    while t < scn.duration - 1e-9 and not info.get("done"):
        cmd = ctrl.step(t, y)
        before, y0 = info, y
        t_next = min(cmd.t_next, scn.duration)
        y, info = be.advance(cmd.u, until=t_next)
        for m in monitors.items:
            t0 = time.perf_counter()
            for _ in range(reps):
                m.update(t, t_next, cmd, before, info, lambda *a: None)
            per[type(m).__name__].append((time.perf_counter() - t0) / reps)
        t0 = time.perf_counter()
        for _ in range(reps):
            monitors.update(t, t_next, cmd, before, info, y0, y)
        per["Monitors.update"].append((time.perf_counter() - t0) / reps)
        t = t_next
    return {k: statistics.median(v) * 1e6 for k, v in per.items()}


def main() -> None:
    ap = argparse.ArgumentParser()
    ap.add_argument("--repeats", type=int, default=15)
    args = ap.parse_args()
    for name, dur in (("pincherx_reach", None), ("poly2_eampc", 2.0)):
        scn = load_scenario(str(ROOT / "scenarios" / f"{name}.yaml"), duration=dur)
        once(scn, "monitors")  # warm: the explicit law's cache, imports
        times = {v: [] for v in ("monitors", "no monitors", "bare")}
        Timed.spent = []
        for _ in range(args.repeats):
            for v in times:
                times[v].append(once(scn, v))
        med = {v: statistics.median(ts) * 1e3 for v, ts in times.items()}
        inside = sum(Timed.spent) / len(Timed.spent) * 1e3
        print(f"{name}: per step ms (median of {args.repeats}): "
              + ", ".join(f"{v} {m:.3f}" for v, m in med.items())
              + f"; Monitors.update alone {inside:.3f} ms (mean); ratio monitors/bare "
              f"{med['monitors'] / med['bare']:.3f}, no monitors/bare {med['no monitors'] / med['bare']:.3f}")
        d = direct(scn)
        print("  direct, µs per step (median): " + ", ".join(f"{k} {v:.1f}" for k, v in d.items())
              + f"; Monitors.update / bare step {d['Monitors.update'] / 1e3 / med['bare']:.4f}")
    loop_mod.Monitors = mon.Monitors


if __name__ == "__main__":
    main()
