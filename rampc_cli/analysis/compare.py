"""``rampc compare``: metrics side by side and overlay plots, read from each run's MCAP."""

from __future__ import annotations

import json
import math
from dataclasses import dataclass
from pathlib import Path

import numpy as np

from rampc_cli.analysis.metrics import compute_metrics
from rampc_cli.record.mcap_read import RunLog
from rampc_cli.record.salvage import read_log, try_json_object


@dataclass
class LoadedRun:
    path: Path  # the run directory
    label: str
    log: RunLog
    metrics: dict
    status: str


def resolve_run(arg: str | Path) -> Path:
    """A run directory, or its log.mcap / manifest.json; raises FileNotFoundError."""
    p = Path(arg)
    if p.is_file() and p.suffix in (".mcap", ".json"):
        p = p.parent
    if not (p / "log.mcap").exists():
        raise FileNotFoundError(f"{arg}: not a run directory (no log.mcap in it)")
    return p


def load_runs(args) -> list[LoadedRun]:
    runs = []
    for a in args:
        d = resolve_run(a)
        log = read_log(d / "log.mcap")
        manifest, problem = try_json_object(d / "manifest.json")
        status = str(manifest.get("status", "unknown" if not problem or "missing" in problem else "damaged manifest"))
        try:
            metrics = compute_metrics(log) if log.messages else {}
        except Exception:  # noqa: BLE001 - a damaged log: no metrics, the note says why
            metrics = {}
        if log.note:
            status += f" ({log.note})"
        runs.append(LoadedRun(d, str(log.scenario.get("name", d.parent.name)), log, metrics, status))
    names = [r.label for r in runs]
    for r in runs:
        if names.count(r.label) > 1:
            r.label = f"{r.label}@{r.path.name.split('-')[-1]}"
    return runs


def metric_keys(runs: list[LoadedRun]) -> list[str]:
    keys: list[str] = []
    for r in runs:
        keys += [k for k in r.metrics if k not in keys]
    return keys


def fmt(v) -> str:
    if v is None:
        return "—"
    if isinstance(v, int):
        return str(v)
    if isinstance(v, float):
        if v == 0:
            return "0"
        return f"{v:.4g}" if 1e-3 <= abs(v) < 1e5 else f"{v:.3e}"
    return str(v)


def table_rows(runs: list[LoadedRun]) -> tuple[list[str], list[list[str]]]:
    """Header and rows: metric, first run's value, then each other run with its change."""
    header = ["metric", runs[0].label]
    for r in runs[1:]:
        header += [r.label, "Δ vs first"]
    rows = [["status", runs[0].status] + sum(([r.status, ""] for r in runs[1:]), [])]
    base = runs[0].metrics
    for k in metric_keys(runs):
        row = [k, fmt(base.get(k))]
        for r in runs[1:]:
            v, b = r.metrics.get(k), base.get(k)
            row.append(fmt(v))
            if isinstance(v, (int, float)) and isinstance(b, (int, float)):
                d = v - b
                rel = f" ({d / abs(b):+.1%})" if b not in (0, 0.0) and math.isfinite(d / abs(b)) else ""
                row.append(f"{d:+.4g}{rel}")
            else:
                row.append("")
        rows.append(row)
    return header, rows


def render(runs: list[LoadedRun], form: str) -> str:
    if form == "json":
        return json.dumps({"runs": [{"label": r.label, "path": str(r.path), "status": r.status,
                                     "metrics": r.metrics} for r in runs]}, indent=2)
    header, rows = table_rows(runs)
    if form == "markdown":
        lines = ["| " + " | ".join(header) + " |", "|" + "---|" * len(header)]
        lines += ["| " + " | ".join(r) + " |" for r in rows]
        return "\n".join(lines)
    widths = [max(len(str(c)) for c in col) for col in zip(header, *rows)]
    line = lambda cells: "  ".join(str(c).ljust(w) for c, w in zip(cells, widths)).rstrip()  # noqa: E731
    return "\n".join([line(header), line(["-" * w for w in widths])] + [line(r) for r in rows])


def plot(runs: list[LoadedRun], path: Path) -> Path:
    """States (dense truth) and inputs (held) of every run on one time axis."""
    from rampc_cli.analysis.plotting import pyplot

    plt = pyplot()

    sig = runs[0].log.signals
    x_names = sig.get("/truth/x", {}).get("x", {}).get("names") or []
    u_names = sig.get("/plant/u", {}).get("u", {}).get("names") or []
    x_units = (sig.get("/truth/x", {}).get("x", {}).get("unit") or "").split(",")
    u_units = (sig.get("/plant/u", {}).get("u", {}).get("unit") or "").split(",")
    n, m = max(len(x_names), 1), max(len(u_names), 1)
    fig, axes = plt.subplots(n + m, 1, figsize=(9, 2.2 * (n + m)), sharex=True, squeeze=False)
    axes = axes[:, 0]
    styles = ["-", "--", "-.", ":"]
    for j, r in enumerate(runs):
        ls = styles[j % len(styles)]
        t, x = r.log.trajectory()
        tu, u = r.log.series("/plant/u", "u")
        for i in range(min(n, x.shape[1] if x.ndim == 2 else 0)):
            axes[i].plot(t, x[:, i], ls, label=r.label)
        if u.size:
            t_end = float(r.log.scenario.get("duration", tu[-1]))
            for i in range(min(m, u.shape[1])):
                axes[n + i].step(np.append(tu, t_end), np.append(u[:, i], u[-1, i]), ls,
                                 where="post", label=r.label)
    for i in range(n):
        name = x_names[i] if i < len(x_names) else f"x{i + 1}"
        unit = x_units[i] if i < len(x_units) and x_units[i] else ""
        axes[i].set_ylabel(f"{name} [{unit}]" if unit else name)
    for i in range(m):
        name = u_names[i] if i < len(u_names) else f"u{i + 1}"
        unit = u_units[i] if i < len(u_units) and u_units[i] else ""
        axes[n + i].set_ylabel(f"{name} [{unit}]" if unit else name)
    for ax in axes:
        ax.grid(True, alpha=0.3)
    axes[0].legend(loc="best", fontsize="small")
    axes[-1].set_xlabel("t [s]")
    fig.suptitle("rampc compare: " + " vs ".join(r.label for r in runs), fontsize="medium")
    fig.tight_layout()
    path = Path(path)
    fig.savefig(path, dpi=120)
    plt.close(fig)
    return path
