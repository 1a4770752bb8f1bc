"""Computation delay on the aircraft (issue 25): cost and largest violation with τ = 0.5 δ,
without and with ``delay_compensation: predict``, against the same run without delay — all
in one invocation (seed 0, the shipped scenarios, `backend.compute_delay: {type: fixed}`).

Columns, from each run's ``metrics.json`` (computed from its MCAP):

- ``cost``: ``total_cost`` ``∫ℓ(x, u) dt`` on the dense true trajectory, the input piecewise
  constant (held input before each switch at ``t_k + τ``), and its ratio to the delay-free run;
- ``max viol``: the largest ``max_violation.*`` (state on the dense truth, applied input);
- ``dev``: the largest ``|x(t_k) − x_free(t_k)|`` against the delay-free run, at the samples
  (dominated by the first period, where both delayed runs hold u = 0 over ``[0, τ]`` while
  the input saturates: ``tests/backends/test_delay.py`` measures what ``predict`` recovers
  against the delay-free loop started from ``x(τ)``);
- ``misses``: ``deadline_misses``.

A second table repeats it without the disturbance (``disturbance: none``): there the
nominal prediction is exact and shows what ``predict`` can recover; under the shipped
Δ = [1, 1] sin(0.4πt) the prediction error is dominated by the unmodelled Δ.

A third table: crane_lampc (self-triggered) with a fixed τ: solves, the median and shortest
interval between samples, cost, violation and misses, without delay, with τ and no
compensation (next sample at ``t_k + Δt_0*``) and with ``predict`` (solve from ``x̂(t_k + τ)``,
next sample at ``t_k + τ + Δt_0*``: the computation time is accounted for).

    python benchmarks/bench_delay.py [--scenarios aircraft_nmpc aircraft_ampc] [--ratio 0.5] [--crane-tau 0.05]
"""

from __future__ import annotations

import argparse
import sys
from pathlib import Path

import numpy as np
import yaml

ROOT = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(ROOT))

from rampc_cli.record.mcap_read import read_mcap  # noqa: E402
from rampc_cli.runner import execute  # noqa: E402
from rampc_cli.scenario import Scenario  # noqa: E402


def run(data: dict, out: Path, delay: dict, compensation: str, disturbance: bool):
    d = {**data, "backend": {**data.get("backend", {"type": "sim"}), "compute_delay": delay},
         "controller": {**data["controller"], "delay_compensation": compensation}}
    if not disturbance:
        d["disturbance"] = {"type": "none"}
    res = execute(Scenario.model_validate(d), out, rerun="off", logger="inline", warn=lambda msg: None)
    if res.status != "completed":
        raise SystemExit(f"{data['name']}: {res.status}: {res.error}")
    x = np.asarray(read_mcap(res.run_dir.path / "log.mcap").series("/truth/x", "x")[1])
    return res.metrics, x


def table(names: list[str], ratio: float, out: Path, disturbance: bool) -> list[str]:
    lines = ["| scenario | delay | compensation | cost | cost / no delay | max viol | dev | misses |",
             "|---|---|---|---|---|---|---|---|"]
    for name in names:
        data = yaml.safe_load((ROOT / "scenarios" / f"{name}.yaml").read_text())
        period = data["controller"]["period"]
        tau = ratio * period
        base, x0 = run(data, out, {"type": "none"}, "none", disturbance)
        rows = [("none", "none", base, x0)]
        for comp in ("none", "predict"):
            m, x = run(data, out, {"type": "fixed", "tau": tau}, comp, disturbance)
            rows.append((f"τ = {tau:g} s", comp, m, x))
        for delay, comp, m, x in rows:
            viol = max((v for k, v in m.items() if k.startswith("max_violation.")), default=0.0)
            dev = float(np.abs(x - x0).max())
            lines.append(f"| {name} | {delay} | {comp} | {m['total_cost']:.4f} | "
                         f"{m['total_cost'] / base['total_cost']:.4f} | {viol:.3g} | {dev:.3g} | "
                         f"{m.get('deadline_misses', 0)} |")
    return lines


def crane_table(tau: float, out: Path) -> list[str]:
    """crane_lampc: intervals and solves without delay, with ``τ`` and no compensation (the
    next sample at ``t_k + Δt_0*``), and with ``predict`` (solve from ``x̂(t_k + τ)``, next
    sample at ``t_k + τ + Δt_0*``)."""
    data = yaml.safe_load((ROOT / "scenarios" / "crane_lampc.yaml").read_text())
    lines = ["| delay | compensation | solves | interval median / min (s) | cost | total_cost.flow_norm | max viol | misses |",
             "|---|---|---|---|---|---|---|---|"]
    for delay, comp in (({"type": "none"}, "none"), ({"type": "fixed", "tau": tau}, "none"),
                        ({"type": "fixed", "tau": tau}, "predict")):
        d = {**data, "backend": {**data.get("backend", {"type": "sim"}), "compute_delay": delay},
             "controller": {**data["controller"], "delay_compensation": comp}}
        res = execute(Scenario.model_validate(d), out, rerun="off", logger="inline", warn=lambda msg: None)
        log = read_mcap(res.run_dir.path / "log.mcap")
        dt = np.diff([m["t"] for m in log.messages["/controller/solve_time"]])  # the last, cut at the end, left out
        m = res.metrics
        viol = max((v for k, v in m.items() if k.startswith("max_violation.")), default=0.0)
        label = "none" if delay["type"] == "none" else f"τ = {tau:g} s"
        lines.append(f"| {label} | {comp} | {m['updates']} | {np.median(dt):.4f} / {dt.min():.4f} | "
                     f"{m.get('total_cost', float('nan')):.4f} | {m.get('total_cost.flow_norm', float('nan')):.4f} | "
                     f"{viol:.3g} | {m.get('deadline_misses', 0)} |")
    return lines


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--scenarios", nargs="+", default=["aircraft_nmpc", "aircraft_ampc"])
    ap.add_argument("--ratio", type=float, default=0.5, help="τ/δ")
    ap.add_argument("--out", type=Path, default=Path("/tmp/bench_delay"))
    ap.add_argument("--crane-tau", type=float, default=0.05, help="τ (s) for crane_lampc; 0: skip it")
    args = ap.parse_args()
    for disturbance in (True, False):
        print(f"\n### τ = {args.ratio:g} δ, {'shipped disturbance' if disturbance else 'no disturbance'}\n")
        print("\n".join(table(args.scenarios, args.ratio, args.out, disturbance)))
    if args.crane_tau > 0:
        print(f"\n### crane_lampc, τ = {args.crane_tau:g} s (Δt_0* ∈ [0.065, 0.166] s)\n")
        print("\n".join(crane_table(args.crane_tau, args.out)))


if __name__ == "__main__":
    main()
