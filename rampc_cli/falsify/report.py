"""What a falsification leaves: ``falsify.json`` (the class, every candidate, the best
objective per generation), ``falsify.png`` (that curve) and the worst case as a runnable
scenario file: ``counterexample.yaml`` when something broke, else ``closest.yaml`` (the
candidate nearest to breaking). The file is the resolved scenario of the candidate's run
(the original, its ``--set``s and the candidate's disturbance, noise and ``x0``
substituted), so ``rampc run FILE`` reproduces the run exactly."""

from __future__ import annotations

import json
import math
from pathlib import Path

REPORT_FILE = "falsify.json"
PLOT_FILE = "falsify.png"


def _finite(v):
    return v if isinstance(v, (int, float)) and math.isfinite(v) else (None if v is None else str(v))


def _clean(obj):
    if isinstance(obj, dict):
        return {k: _clean(v) for k, v in obj.items()}
    if isinstance(obj, list):
        return [_clean(v) for v in obj]
    if isinstance(obj, float):
        return _finite(obj)
    return obj


def write_scenario_file(result, scenario_path: str) -> Path | None:
    """The best candidate's resolved scenario with a header saying what it shows."""
    best = result.best
    src = Path(best["run_dir"]) / "scenario.yaml"
    if not src.is_file():
        return None
    score = best["score"]
    name = "counterexample.yaml" if result.broken else "closest.yaml"
    what = "; ".join(score["broken"]) if result.broken else \
        f"nothing broke; the closest: {score['worst']} = {score['objective']:.4g}"
    head = [f"# rampc falsify {scenario_path}: candidate c{best['index']:04d} of {len(result.candidates)}",
            f"# {what}",
            f"# reproduce: rampc run {result.path / name}",
            "# the candidate (inside the class the scenario declares):",
            *[f"#   {line}" for line in result.cls.get("lines", [])]]
    path = result.path / name
    path.write_text("\n".join(head) + "\n" + src.read_text(encoding="utf-8"), encoding="utf-8")
    return path


def write_plot(result) -> Path:
    """Best objective per generation and best so far; 0 is the line below which it broke."""
    from rampc_cli.analysis.plotting import pyplot

    plt = pyplot()
    g = result.generations
    fig, ax = plt.subplots(figsize=(6.4, 3.6))
    xs = [r["evaluated"] for r in g]
    inside = [(i + 1, c["score"]["objective"]) for i, c in enumerate(result.candidates)
              if c["score"]["status"] != "outside"]
    outside = len(result.candidates) - len(inside)
    if inside:
        ax.plot([i for i, _ in inside], [max(v, -1e3) for _, v in inside], ".", color="0.6",
                label="each candidate")
    ax.plot(xs, [max(min(r["best"], 1e3), -1e3) for r in g], "o-", label="best of the generation")
    ax.plot(xs, [max(r["best_so_far"], -1e3) for r in g], "s--", label="best so far")
    ax.axhline(0.0, color="red", lw=1, label="broken below 0")
    ax.set_xlabel("candidates run")
    ax.set_ylabel("objective (smallest robustness)")
    note = f"; {outside} outside the class (refused at x0), not shown" if outside else ""
    ax.set_title(f"rampc falsify: {result.path.name}{note}", fontsize=10)
    ax.legend(fontsize=8)
    fig.tight_layout()
    out = result.path / PLOT_FILE
    fig.savefig(out, dpi=110)
    plt.close(fig)
    return out


def write_report(result, scn, scenario_path, sets, seed, budget, executor, spec_text) -> None:
    """``falsify.json``, the plot and the scenario file (sets ``result.scenario_file``)."""
    result.scenario_file = write_scenario_file(result, str(scenario_path))
    write_plot(result)
    data = {"scenario": str(scenario_path), "name": scn.name, "sets": sets, "search_seed": seed,
            "budget": budget, "executor": executor, "spec": spec_text, "optimiser": "CMA-ES (cma)",
            "class": result.cls, "broken": result.broken,
            "scenario_file": str(result.scenario_file) if result.scenario_file else None,
            "best": result.best, "generations": result.generations,
            "candidates": result.candidates, "wall_time_s": round(result.wall_time, 3),
            "candidates_per_minute": round(60.0 * len(result.candidates) / result.wall_time, 3)
            if result.wall_time > 0 else None}
    (result.path / REPORT_FILE).write_text(json.dumps(_clean(data), indent=1, ensure_ascii=False),
                                           encoding="utf-8")
