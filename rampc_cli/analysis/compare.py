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
    name: str | None = None  # ``rampc run --name``


def resolve_run(arg: str | Path) -> Path:
    """A run directory, or its log.mcap / manifest.json; raises FileNotFoundError."""
    p = Path(arg)
    if p.is_file() and p.suffix in (".mcap", ".json"):
        p = p.parent
    if not (p / "log.mcap").exists():
        raise FileNotFoundError(f"{arg}: not a run directory (no log.mcap in it)")
    return p


def load_runs(args, given: list[str] | tuple[str, ...] = ()) -> list[LoadedRun]:
    """The runs ``args`` read from their logs, labelled by :func:`labels` or by ``given``
    (``compare --label``, one per run)."""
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
        runs.append(LoadedRun(d, str(log.scenario.get("name", d.parent.name)), log, metrics, status,
                              manifest.get("name") if isinstance(manifest.get("name"), str) else None))
    for r, label in zip(runs, list(given) or labels([r.log.scenario for r in runs])):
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
    return json.dumps(v, ensure_ascii=False) if not isinstance(v, str) else v


BARE_TYPES = ("type", "controller.type", "plant.type")  # named by the type alone: ``ampc``
MAX_LABEL = 32  # characters of a label that shows every differing key for every run


def short_keys(keys: list[str], flat: list[dict]) -> dict[str, str]:
    """Each key by its shortest dotted suffix that no other field of the scenarios ends
    with (``controller.horizon`` → ``horizon``, ``noise.type`` stays)."""
    every = {k for f in flat for k in f}
    out = {}
    for k in keys:
        parts = k.split(".")
        for n in range(1, len(parts) + 1):
            suffix = ".".join(parts[-n:])
            if not any(o != k and (o == suffix or o.endswith("." + suffix)) for o in every):
                break
        out[k] = suffix
    return out


def _texts(flat: list[dict], k: str) -> list[str]:
    """The values of ``k`` as label text; a long list or mapping by its number in order of
    appearance (``Q=#2``: the legend table has it in full), a string (a type) never."""
    texts = [_value_text(f.get(k, "—")) for f in flat]
    if any(len(t) > 16 and not isinstance(f.get(k), str) for t, f in zip(texts, flat)):
        order = list(dict.fromkeys(texts))
        texts = [f"#{order.index(t) + 1}" for t in texts]
    return texts


def labels(scenarios: list[dict], most: int = 3) -> list[str]:
    """A short unique label per run from what differs between the scenarios, never cut:
    every differing key of every run when that fits (``seed=3, horizon=0.5``), else, per
    run, only the keys where it departs from the most common value (``noise.type=gaussian``;
    the run with none is named by its scenario); identical scenarios are numbered
    (``aircraft_nmpc #2``). Keys by their shortest unambiguous suffix; a component's type
    alone for the controller (``ampc`` vs ``nmpc``)."""
    names = [s.get("name", "run") for s in scenarios]
    diff = differences(scenarios)
    if not diff:
        return names if len(set(names)) == len(names) else [f"{n} #{i + 1}" for i, n in enumerate(names)]
    if len(diff) > most and len(set(names)) == len(names):
        return names  # many differences: the scenario names say it better
    flat = [flatten(s) for s in scenarios]
    short = short_keys(diff, flat)
    texts = {k: _texts(flat, k) for k in diff}
    part = lambda k, i: texts[k][i] if k in BARE_TYPES else f"{short[k]}={texts[k][i]}"  # noqa: E731
    out = [", ".join(part(k, i) for k in diff) for i in range(len(flat))]
    if max(map(len, out)) > MAX_LABEL and len(flat) > 2:
        from collections import Counter

        mode = {k: Counter(texts[k]).most_common(1)[0][0] for k in diff}
        out = [", ".join(part(k, i) for k in diff if texts[k][i] != mode[k]) or names[i]
               for i in range(len(flat))]
    if len(set(out)) < len(out):
        out = [f"{lab} #{i + 1}" for i, lab in enumerate(out)]
    return out


def legend_rows(runs: list[LoadedRun]) -> tuple[list[str], list[list[str]]]:
    """The legend table: label, run (directory and ``@name``), scenario and every differing
    key with its full value (the label may show only some of them)."""
    diff = differences([r.log.scenario for r in runs])
    rows = []
    for r in runs:
        f = flatten(r.log.scenario)
        name = r.path.name + (f" (@{r.name})" if r.name else "")
        rows.append([r.label, name, str(r.log.scenario.get("name", "?")),
                     ", ".join(f"{k}={_value_text(f.get(k, '—'))}" for k in diff) or "—"])
    return ["label", "run", "scenario", "differs"], rows


def text_table(header: list[str], rows: list[list[str]], rule: bool = True) -> list[str]:
    """Columns padded to their widest cell, a rule under the header (the plain-text and the
    legend table)."""
    widths = [max(len(str(c)) for c in col) for col in zip(header, *rows)]
    line = lambda cells: "  ".join(str(c).ljust(w) for c, w in zip(cells, widths)).rstrip()  # noqa: E731
    return [line(header)] + ([line(["-" * w for w in widths])] if rule else []) + [line(r) for r in rows]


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
    """The metrics table (``table``, ``markdown``; then the legend table naming each label's
    run) or one JSON document."""
    if form == "json":
        diff = differences([r.log.scenario for r in runs])
        return json.dumps({"differences": diff, "runs": [
            {"label": r.label, "path": str(r.path), "name": r.name,
             "scenario": r.log.scenario.get("name"), "status": r.status,
             "differs": {k: flatten(r.log.scenario).get(k) for k in diff},
             "metrics": r.metrics} for r in runs]}, indent=2)
    header, rows = table_rows(runs)
    lh, lrows = legend_rows(runs)
    lrows = [[*row[:1], str(r.path), *row[2:]] for row, r in zip(lrows, runs)]
    if form == "markdown":
        lines = ["| " + " | ".join(header) + " |", "|" + "---|" * len(header)]
        lines += ["| " + " | ".join(r) + " |" for r in rows]
        lines += ["", "| " + " | ".join(lh) + " |", "|" + "---|" * len(lh)]
        lines += ["| " + " | ".join(r) + " |" for r in lrows]
        return "\n".join(lines)
    return "\n".join(text_table(header, rows) + ["", "runs:"]
                     + ["  " + line for line in text_table(lh, lrows, rule=False)])


def _bounds(scn: dict):
    """``((x_lower, x_upper), (u_lower, u_upper))`` of the scenario's plant, or None."""
    try:
        from rampc_cli.analysis.metrics import _plant

        _, plant = _plant(scn)
    except Exception:  # noqa: BLE001 - bounds are a nicety of the plot; the data stays
        return None
    return (plant.X.lower, plant.X.upper), (plant.U.lower, plant.U.upper)


def compare_title(runs: list[LoadedRun]) -> str:
    """``rampc compare: 8 runs of aircraft_nmpc differing in noise.type, seed``."""
    names = list(dict.fromkeys(str(r.log.scenario.get("name", "?")) for r in runs))
    diff = differences([r.log.scenario for r in runs])
    what = f"{len(runs)} run{'s' * (len(runs) != 1)} of {', '.join(names)}"
    return (f"rampc compare: {what}" + (f", differing in {', '.join(diff)}" if diff else "")
            + ": states and inputs")


def states_title(run: LoadedRun) -> str:
    """``figure states``: ``twolink_eampc (run 2026…): states and inputs with the
    constraint bounds (Yang 2021 Figs 4.4 / 4.5 / 5.2)``."""
    return (f"{run.log.scenario.get('name', '?')} (run {run.path.name}): states and inputs with "
            "the constraint bounds (Yang 2021 Figs 4.4 / 4.5 / 5.2)")


def _signal(sig: dict, topic: str, key: str) -> tuple[list[str], list[str]]:
    entry = sig.get(topic, {}).get(key, {})
    return list(entry.get("names") or []), (entry.get("unit") or "").split(",")


def plot(runs: list[LoadedRun], path: Path, title: str | None = None) -> Path:
    """States (dense truth) and inputs (held) of every run on one time axis, with each run's
    constraint bounds (dotted), titled ``title`` (default :func:`compare_title`) and, for
    several runs, the legend table under the axes; raises ValueError for runs of
    different plants."""
    problem = overlay_problem(runs)
    if problem:
        raise ValueError(problem)
    from rampc_cli.analysis.plotting import axis_label, lay_out, pyplot

    plt = pyplot()

    sig = runs[0].log.signals
    x_names, x_units = _signal(sig, "/truth/x", "x")
    u_names, u_units = _signal(sig, "/plant/u", "u")
    n, m = max(len(x_names), 1), max(len(u_names), 1)
    fig, axes = plt.subplots(n + m, 1, figsize=(9, 1.9 * (n + m)), sharex=True, squeeze=False)
    axes = axes[:, 0]
    styles = ["-", "--", "-.", ":"]
    handles = []
    for j, r in enumerate(runs):
        style = {"ls": styles[(j // 10) % len(styles)], "color": f"C{j % 10}", "lw": 1.3}
        t, x = r.log.trajectory()
        tu, u = r.log.series("/plant/u", "u")
        for i in range(min(n, x.shape[1] if x.ndim == 2 else 0)):
            line, = axes[i].plot(t, x[:, i], label=r.label, **style)
            if i == 0:
                handles.append(line)
        if u.size:
            t_end = float(t[-1]) if len(t) else float(tu[-1])  # where the run ended (a stop rule: early)
            for i in range(min(m, u.shape[1])):
                axes[n + i].step(np.append(tu, t_end), np.append(u[:, i], u[-1, i]),
                                 where="post", label=r.label, **style)
    drawn: set = set()
    bound = None
    for r in runs:
        box = _bounds(r.log.scenario)
        if box is None:
            continue
        for row, (lo, hi) in enumerate(list(zip(*box[0])) + list(zip(*box[1]))):
            for v in (lo, hi):
                if row < len(axes) and np.isfinite(v) and (row, float(v)) not in drawn:
                    drawn.add((row, float(v)))
                    line = axes[row].axhline(v, color="0.35", ls=":", lw=1, label="constraint")
                    bound = bound or line
    for i in range(n):
        axes[i].set_ylabel(axis_label(x_names[i] if i < len(x_names) else f"x{i + 1}",
                                      x_units[i] if i < len(x_units) else ""))
    for i in range(m):
        axes[n + i].set_ylabel(axis_label(u_names[i] if i < len(u_names) else f"u{i + 1}",
                                          u_units[i] if i < len(u_units) else ""))
    for ax in axes:
        ax.grid(True, alpha=0.3)
    axes[-1].set_xlabel("t [s]")
    if len(runs) > 1:  # the legend is the table label → run, scenario, what differs
        head, texts = _legend_table(*legend_rows(runs))
        if bound is not None:
            handles, texts = handles + [bound], texts + ["constraint bound"]
        from matplotlib.lines import Line2D

        header = Line2D([], [], ls="none")  # the table's header row: no line sample
        lay_out(fig, title or compare_title(runs), [header, *handles], [head, *texts],
                monospace=True)
    else:
        lay_out(fig, title or compare_title(runs), [bound] if bound is not None else None,
                ["constraint bound"])
    path = Path(path)
    fig.savefig(path, dpi=120)
    plt.close(fig)
    return path


def _legend_table(header: list[str], rows: list[list[str]], wrap: int = 60) -> tuple[str, list[str]]:
    """The legend table as monospace text: its header line and one entry per row, the last
    column wrapped at ``wrap`` characters (continuation lines aligned under it), never cut."""
    import textwrap

    widths = [max(len(c) for c in col) for col in zip(header[:-1], *(r[:-1] for r in rows))]
    lead = lambda cells: "".join(c.ljust(w + 2) for c, w in zip(cells, widths))  # noqa: E731
    indent = " " * len(lead([""] * len(widths)))
    entries = []
    for r in rows:
        parts = textwrap.wrap(r[-1], wrap, break_on_hyphens=False) or [""]
        entries.append("\n".join([lead(r[:-1]) + parts[0]] + [indent + p for p in parts[1:]]))
    return lead(header[:-1]) + header[-1], entries
