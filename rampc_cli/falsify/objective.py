"""The score of one candidate's run: a robustness per criterion, negative when broken, and
the objective CMA-ES minimises (the smallest of them).

- ``state margin``: ``min_t min_i min(x_i − lo_i, hi_i − x_i) / half-width_i`` of ``X`` on the
  dense true trajectory (``/truth/segment``): below 0 exactly when ``state_excursion`` fires;
- ``input excursion``: minus how far the applied input leaves ``U`` (``/plant/u``), only when it
  does (an input on the boundary of ``U`` is admissible and common: saturation);
- ``monitor <name>``: ``1 − worst_ratio`` of every run-time monitor with a positive bound
  (:mod:`rampc_cli.guarantees.monitors`; broken when its ``violations`` count is positive);
- ``fallbacks``: minus the updates after the first whose solve failed (recursive feasibility
  lost; a first problem infeasible at ``x0`` is outside what the theorem assumes, as below);
- ``spec``: the robustness of the user's STL specification (:mod:`rampc_cli.falsify.stl`).

A run refused at validation, or whose first problem has no solution (an ``x0`` from which
the tightened problem is infeasible: outside what the theorem assumes), scores
:data:`OUTSIDE` and breaks nothing.
"""

from __future__ import annotations

import math
from dataclasses import asdict, dataclass, field
from pathlib import Path

import numpy as np

OUTSIDE = 10.0  # the objective of a candidate refused at validation
EXCURSIONS = ("state_excursion", "input_excursion")


@dataclass
class Score:
    """``objective`` (< 0: broken), the ``terms``, what broke (``broken``), the ``worst`` term."""

    objective: float
    terms: dict[str, float] = field(default_factory=dict)
    broken: list[str] = field(default_factory=list)
    worst: str = ""
    status: str = "completed"
    error: str | None = None

    def as_dict(self) -> dict:
        return asdict(self)


def margin(z, lower, upper) -> float:
    """The smallest normalised distance of the samples ``z`` (k, dim) to the box boundary
    (negative outside); ``inf`` when no coordinate is bounded."""
    z = np.atleast_2d(np.asarray(z, float))
    lo, hi = np.asarray(lower, float), np.asarray(upper, float)
    ok = np.isfinite(lo) & np.isfinite(hi) & (hi > lo)
    if not ok.any() or z.size == 0:
        return math.inf
    half = (hi[ok] - lo[ok]) / 2.0
    zz = z[:, ok]
    return float(np.min(np.minimum(zz - lo[ok], hi[ok] - zz) / half))


def held(t_u, u, t):
    """The input held between updates (zero-order hold of ``u`` at ``t_u``) at the times ``t``."""
    idx = np.clip(np.searchsorted(t_u, t, side="right") - 1, 0, len(t_u) - 1)
    return np.asarray(u)[idx]


def score_run(result: dict, run_dir, plant, spec=None) -> Score:
    """Score one point's ``result`` (what the executor returned) from its metrics and its
    MCAP in ``run_dir``; ``plant`` gives ``X``, ``U`` and the signal names."""
    status, error = result.get("status"), result.get("error")
    if status != "completed":
        if error and error.startswith("ScenarioError"):
            return Score(OUTSIDE, status="outside", error=error, worst="refused at validation")
        return Score(-math.inf, {"run": -math.inf}, [f"the run {status}: {error}"], "run", status, error)
    from rampc_cli.analysis.metrics import OK_PATHS, RELAXED_PATHS
    from rampc_cli.record.mcap_read import read_mcap

    m = result.get("metrics", {})
    log = read_mcap(Path(run_dir) / "log.mcap")
    failed = [p not in OK_PATHS | RELAXED_PATHS for p in log.field("/controller/status", "path")]
    if failed and failed[0]:
        return Score(OUTSIDE, status="outside", worst="no solution at x0 (initial feasibility)",
                     error="the first problem has no solution at x0")
    t, x = log.trajectory()
    t_u, u = log.series("/plant/u", "u")
    terms = {"state margin": margin(x, plant.X.lower, plant.X.upper)}
    u_out = float(np.max(plant.U.violation(u))) if len(u) else 0.0
    if u_out > 0:
        terms["input excursion"] = -u_out
    broken = []
    for key, value in sorted(m.items()):
        if not (key.startswith("monitors.") and key.endswith(".violations")):
            continue
        name = key.split(".")[1]
        worst = float(m.get(f"monitors.{name}.worst_ratio", 0.0))
        if value:
            what = f"by {worst:.4g}" if name in EXCURSIONS else f"worst ratio {worst:.4g}"
            broken.append(f"monitor {name} ×{value} ({what})")
        if name not in EXCURSIONS:
            terms[f"monitor {name}"] = 1.0 - worst
    lost = sum(failed)
    if lost:
        first = log.times.get("/controller/status", [0.0] * len(failed))[failed.index(True)]
        terms["fallbacks"] = -float(lost)
        broken.append(f"{lost} updates had no solution (first at t = {first:.4g} s): recursive "
                      "feasibility lost")
    if spec is not None:
        signals = {name: x[:, i] for i, name in enumerate(plant.state_names)}
        if len(t_u):
            uu = held(t_u, np.atleast_2d(u.T).T if u.ndim == 1 else u, t)
            signals.update({name: uu[:, j] for j, name in enumerate(plant.input_names)})
        rho = spec.robustness(t, signals)
        terms["spec"] = rho
        if rho < 0:
            broken.append(f"spec {spec.text!r} violated (robustness {rho:.4g})")
    finite = {k: v for k, v in terms.items() if not math.isnan(v)}
    worst = min(finite, key=finite.get) if finite else ""
    objective = finite[worst] if worst else math.inf
    return Score(objective, terms, broken, worst)
