"""A sweep's records: which points are done (their own manifests), the aggregate over seeds,
``sweep.json`` read back and shown."""

from __future__ import annotations

import json
from pathlib import Path

import numpy as np

from rampc_cli.record.salvage import DamagedFile, load_json_object
from rampc_cli.sweep.lock import live_status

SWEEP_FILE = "sweep.json"
SUMMARY_FILE = "summary.json"


def point_done(run_dir: Path) -> dict | None:
    """The result of a point that already completed (from its own files), else None."""
    try:
        manifest = load_json_object(run_dir / "manifest.json")
        if manifest.get("status") != "completed":
            return None
        metrics = load_json_object(run_dir / "metrics.json")
        if not metrics_complete(metrics):
            return None
        return {"status": "completed", "error": None, "metrics": metrics,
                "wall_time_s": manifest.get("wall_time_s")}
    except DamagedFile:
        return None


def metrics_complete(metrics) -> bool:
    """A completed run's metrics: an object of numbers (or nulls) with at least one update."""
    return (isinstance(metrics, dict) and isinstance(metrics.get("updates"), int)
            and metrics["updates"] >= 1 and all(
        v is None or (isinstance(v, (int, float)) and not isinstance(v, bool)) for v in metrics.values()))


def verified(records: list[dict]) -> list[dict]:
    """The records with ``completed`` kept only where the point's own manifest says
    completed and its metrics are complete (a point half-written by another process, or
    damaged since, is not aggregated: it counts as ``unverified``)."""
    out = []
    for rec in records:
        if rec.get("status") == "completed":
            done = point_done(Path(rec["run_dir"])) if isinstance(rec.get("run_dir"), str) else None
            if done is None:
                rec = {**rec, "status": "unverified",
                       "error": "its manifest does not say completed or its metrics are incomplete"}
            else:
                rec = {**rec, "metrics": done["metrics"]}
        out.append(rec)
    return out


def aggregate(records: list[dict]) -> list[dict]:
    """Per grid point: count, failures and mean/std/min/max of every metric over seeds."""
    groups: dict[str, list[dict]] = {}
    for rec in records:
        key = ", ".join(f"{k}={v}" for k, v in rec["grid"].items()) or "(base)"
        groups.setdefault(key, []).append(rec)
    out = []
    for key, recs in groups.items():
        ok = [r for r in recs if r["status"] == "completed"]
        stats = {}
        names = list(dict.fromkeys(k for r in ok for k in r["metrics"]))
        for k in names:
            vals = np.array([r["metrics"][k] for r in ok if isinstance(r["metrics"].get(k), (int, float))],
                            float)
            if vals.size:
                stats[k] = {"mean": float(vals.mean()), "std": float(vals.std(ddof=1)) if vals.size > 1 else 0.0,
                            "min": float(vals.min()), "max": float(vals.max())}
        out.append({"grid": recs[0]["grid"], "key": key, "points": len(recs), "completed": len(ok),
                    "failed": sum(r["status"] == "failed" for r in recs),
                    "seeds": [r["seed"] for r in ok], "metrics": stats})
    return out


def is_sweep(path: Path) -> bool:
    return (Path(path) / SWEEP_FILE).exists()


def load_sweep(path: Path) -> dict:
    """``sweep.json``, checked: :class:`DamagedFile` when it is not a sweep's state."""
    state = load_json_object(Path(path) / SWEEP_FILE)
    check_state(state, Path(path) / SWEEP_FILE)
    return state


def check_state(state: dict, where: Path) -> None:
    """The shape readers rely on: ``points`` a list of objects with ``grid`` (object),
    ``status`` (string), ``metrics`` (object), ``seed``, ``name``; ``definition.grid`` a list."""
    def bad(why: str):
        return DamagedFile(f"{where}: sweep.json is damaged ({why})")

    points = state.get("points")
    if not isinstance(points, list):
        raise bad("no list of points")
    for i, p in enumerate(points):
        if not (isinstance(p, dict) and isinstance(p.get("grid"), dict) and isinstance(p.get("status"), str)
                and isinstance(p.get("metrics", {}), dict) and "seed" in p and isinstance(p.get("name"), str)):
            raise bad(f"point {i} is not a point record")
        if not all(isinstance(k, str) and isinstance(v, str) for k, v in p["grid"].items()):
            raise bad(f"point {i} has a grid that is not text")
    definition = state.get("definition")
    if not isinstance(definition, dict) or not isinstance(definition.get("grid", []), list) \
            or not isinstance(definition.get("seeds", []), list):
        raise bad("its definition is not a sweep definition")


def render_summary(path: Path, form: str = "table") -> str:
    """The aggregate of a sweep, recomputed from its points' own MCAP-derived metrics."""
    from rampc_cli.analysis.compare import fmt

    state = load_sweep(path)
    state["status"] = live_status(path, state)
    state["points"] = verified(state["points"])
    groups = aggregate(state["points"])
    if form == "json":
        return json.dumps({"sweep": str(path), "status": state["status"], "groups": groups}, indent=2)
    header = ["grid point", "runs", "failed", "metric", "mean", "std", "min", "max"]
    rows = []
    for g in groups:
        first = True
        for k, s in g["metrics"].items():
            rows.append([g["key"] if first else "", str(g["completed"]) if first else "",
                         str(g["failed"]) if first else "", k, fmt(s["mean"]), fmt(s["std"]),
                         fmt(s["min"]), fmt(s["max"])])
            first = False
        if first:
            rows.append([g["key"], "0", str(g["failed"]), "—", "", "", "", ""])
    failures = [f"  {r['name']} ({', '.join(f'{k}={v}' for k, v in r['grid'].items())}, seed "
                f"{r['seed']}): {r['error']}" for r in state["points"] if r["status"] == "failed"]
    title = f"sweep {path} — {state['status']}, {len(state['points'])} points"
    if form == "markdown":
        lines = [title, "", "| " + " | ".join(header) + " |", "|" + "---|" * len(header)]
        lines += ["| " + " | ".join(r) + " |" for r in rows]
    else:
        widths = [max(len(c) for c in col) for col in zip(header, *rows)]
        fmt_row = lambda cells: "  ".join(c.ljust(w) for c, w in zip(cells, widths)).rstrip()  # noqa: E731
        lines = [title, fmt_row(header), fmt_row(["-" * w for w in widths])] + [fmt_row(r) for r in rows]
    if failures:
        lines += ["failed points:", *failures]
    return "\n".join(lines)


