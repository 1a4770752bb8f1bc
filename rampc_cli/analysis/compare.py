"""``rampc compare``: metrics side by side and overlay plots, read from each run's MCAP.

Runs are labelled by what differs between their resolved scenarios (:func:`labels`): a
component whose ``type`` differs is named by its type (``ampc`` vs ``nmpc``; the fields
that come with the type are not listed), any other differing field as ``path=value``
(``seed=3``, ``controller.horizon=0.5``). Overlays need runs of one plant with the same
state and input dimensions (:func:`overlay_problem`); the table then still shows the
metrics the runs share. The state and input plots draw each run's constraint box.
"""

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
        if manifest.get("ending", manifest.get("status")) != manifest.get("status"):
            status += f"/{manifest['ending']}"
        try:
            metrics = compute_metrics(log) if log.messages else {}
        except Exception:  # noqa: BLE001 - a damaged log: no metrics, the note says why
            metrics = {}
        if log.note:
            status += f" ({log.note})"
        runs.append(LoadedRun(d, str(log.scenario.get("name", d.parent.name)), log, metrics, status))
    for r, label in zip(runs, labels([r.log.scenario for r in runs])):
        r.label = label
    return runs


IGNORED = ("name", "description", "logging")  # never what an experiment varies


def flatten(d, prefix: str = "") -> dict[str, object]:
    """``{"controller.horizon": 1.5, …}`` of a nested mapping (lists are values)."""
    out: dict[str, object] = {}
    for k, v in d.items():
        key = f"{prefix}{k}"
        if isinstance(v, dict):
            out.update(flatten(v, key + "."))
        else:
            out[key] = v
    return out


def differences(scenarios: list[dict]) -> list[str]:
    """The dotted paths whose values differ between the scenarios, in scenario order, with
    the fields under a component whose ``type`` differs left out (they come with it)."""
    flat = [flatten({k: v for k, v in s.items() if k not in IGNORED}) for s in scenarios]
    keys = list(dict.fromkeys(k for f in flat for k in f))
    diff = [k for k in keys if len({json.dumps(f[k], sort_keys=True) if k in f else "<absent>"
                                    for f in flat}) > 1]
    typed = [k[: -len("type")] for k in diff if k == "type" or k.endswith(".type")]
    return [k for k in diff
            if not any(k.startswith(p) and k != p + "type" for p in typed)]


def _value_text(v) -> str:
    text = json.dumps(v, ensure_ascii=False) if not isinstance(v, str) else v
    return text if len(text) <= 24 else text[:23] + "…"


def labels(scenarios: list[dict], most: int = 3) -> list[str]:
    """A short label per run from what differs between the scenarios (module docstring);
    runs of the same scenario are numbered (``aircraft_nmpc #2``)."""
    names = [s.get("name", "run") for s in scenarios]
    diff = differences(scenarios)
    if not diff:
        return names if len(set(names)) == len(names) else [f"{n} #{i + 1}" for i, n in enumerate(names)]
    if len(diff) > most and len(set(names)) == len(names):
        return names  # many differences: the scenario names say it better
    out = []
    for s in scenarios:
        f = flatten(s)
        parts = []
        for k in diff[:most]:
            v = f.get(k, "—")
            parts.append(_value_text(v) if k == "type" or k.endswith(".type") else f"{k}={_value_text(v)}")
        out.append(", ".join(parts) + (" …" if len(diff) > most else ""))
    if len(set(out)) < len(out):
        out = [f"{lab} #{i + 1}" for i, lab in enumerate(out)]
    return out


def _dims(r: LoadedRun) -> tuple[str, int, int]:
    _, y = r.log.series("/truth/x", "x")
    _, u = r.log.series("/plant/u", "u")
    return (r.log.scenario.get("plant", {}).get("type", "?"), y.shape[1] if y.ndim == 2 else 0,
            u.shape[1] if u.ndim == 2 else 0)


def overlay_problem(runs: list[LoadedRun]) -> str | None:
    """Why the runs cannot share state and input axes (different plants or dimensions),
    or None."""
    dims = [_dims(r) for r in runs]
    if len(set(dims)) == 1:
        return None
    what = "; ".join(f"{r.label}: {p} (n={n}, m={m})" for r, (p, n, m) in zip(runs, dims))
    kind = "plants" if len({d[0] for d in dims}) > 1 else "state or input dimensions"
    return (f"cannot overlay runs of different {kind} ({what}): their states share no axes. "
            f"Plot each with `rampc figure states RUN`; the table shows the metrics they share")


def metric_keys(runs: list[LoadedRun]) -> list[str]:
    """Every metric of any run; only the shared ones when the runs' plants differ (a state
    metric such as ``rms.x1`` of an aircraft and of a crane are different quantities)."""
    keys: list[str] = []
    for r in runs:
        keys += [k for k in r.metrics if k not in keys]
    if overlay_problem(runs):
        keys = [k for k in keys if all(k in r.metrics for r in runs)]
        per_state = ("rms.", "max_violation.", "rms_tracking.")
        keys = [k for k in keys if not k.startswith(per_state)]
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
        diff = differences([r.log.scenario for r in runs])
        return json.dumps({"differences": diff, "runs": [
            {"label": r.label, "path": str(r.path), "status": r.status,
             "differs": {k: flatten(r.log.scenario).get(k) for k in diff},
             "metrics": r.metrics} for r in runs]}, indent=2)
    header, rows = table_rows(runs)
    if form == "markdown":
        lines = ["| " + " | ".join(header) + " |", "|" + "---|" * len(header)]
        lines += ["| " + " | ".join(r) + " |" for r in rows]
        return "\n".join(lines)
    widths = [max(len(str(c)) for c in col) for col in zip(header, *rows)]
    line = lambda cells: "  ".join(str(c).ljust(w) for c, w in zip(cells, widths)).rstrip()  # noqa: E731
    return "\n".join([line(header), line(["-" * w for w in widths])] + [line(r) for r in rows])


def _bounds(scn: dict):
    """``((x_lower, x_upper), (u_lower, u_upper))`` of the scenario's plant, or None."""
    try:
        from rampc_cli.analysis.metrics import _plant

        _, plant = _plant(scn)
    except Exception:  # noqa: BLE001 - bounds are a nicety of the plot; the data stays
        return None
    return (plant.X.lower, plant.X.upper), (plant.U.lower, plant.U.upper)


def plot(runs: list[LoadedRun], path: Path) -> Path:
    """States (dense truth) and inputs (held) of every run on one time axis, with each run's
    constraint bounds (dotted); raises ValueError for runs of different plants."""
    problem = overlay_problem(runs)
    if problem:
        raise ValueError(problem)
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
    drawn: set = set()
    for r in runs:
        box = _bounds(r.log.scenario)
        if box is None:
            continue
        for row, (lo, hi) in enumerate(list(zip(*box[0])) + list(zip(*box[1]))):
            for v in (lo, hi):
                if row < len(axes) and np.isfinite(v) and (row, float(v)) not in drawn:
                    drawn.add((row, float(v)))
                    axes[row].axhline(v, color="0.35", ls=":", lw=1,
                                      label="constraint" if row == 0 and len(drawn) == 1 else None)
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
