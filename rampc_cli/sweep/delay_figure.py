"""``rampc figure delay SWEEP``: cost and largest violation against τ/δ, one line per
``delay_compensation`` (issue 25), from a sweep over ``backend.compute_delay.tau``::

    rampc sweep scenarios/aircraft_nmpc.yaml --set backend.compute_delay.type=fixed \\
        --grid backend.compute_delay.tau=0,0.025,0.05,0.075 \\
        --grid controller.delay_compensation=none,predict

Each point's value is the mean over its seeds (the aggregate of the points' own
MCAP-derived metrics, :func:`rampc_cli.sweep.summary.aggregate`); the bars span min–max.
``δ`` is the controller's ``period`` in the sweep's first completed point's resolved
scenario (for ``lampc``, with no period, the x axis is τ in s).
"""

from __future__ import annotations

from pathlib import Path

import numpy as np

from rampc_cli.sweep.summary import aggregate, load_sweep, verified

TAU = "backend.compute_delay.tau"
COMP = "controller.delay_compensation"


def _period(points: list[dict]) -> float | None:
    import yaml

    for p in points:
        if p.get("status") == "completed":
            try:
                scn = yaml.safe_load((Path(p["run_dir"]) / "scenario.yaml").read_text())
            except (OSError, yaml.YAMLError):
                continue
            period = (scn.get("controller") or {}).get("period")
            return float(period) if isinstance(period, (int, float)) and period > 0 else None
    return None


def delay_curves(path: Path) -> tuple[dict[str, dict[str, np.ndarray]], float | None]:
    """{compensation: {tau, cost (mean, min, max), violation (mean, min, max)}} and δ."""
    state = load_sweep(path)
    state["points"] = verified(state["points"])
    if not any(TAU in p.get("grid", {}) for p in state["points"]):
        raise ValueError(f"{path} is no sweep over {TAU} (grid it: --grid {TAU}=0,0.02,0.05)")
    curves: dict[str, list] = {}
    for g in aggregate(state["points"]):
        m = g["metrics"]
        if "total_cost" not in m:
            continue
        comp = str(g["grid"].get(COMP, "none"))
        viol = [v for k, v in m.items() if k.startswith("max_violation.")]
        curves.setdefault(comp, []).append((
            float(g["grid"][TAU]), m["total_cost"]["mean"], m["total_cost"]["min"], m["total_cost"]["max"],
            max((v["mean"] for v in viol), default=0.0), max((v["min"] for v in viol), default=0.0),
            max((v["max"] for v in viol), default=0.0)))
    if not curves:
        raise ValueError(f"{path}: no completed point with a total_cost")
    out = {}
    for comp, rows in curves.items():
        a = np.array(sorted(rows))
        out[comp] = {"tau": a[:, 0], "cost": a[:, 1:4], "violation": a[:, 4:7]}
    return out, _period(state["points"])


def plot_delay(path: Path, out: Path) -> tuple[Path, str]:
    from rampc_cli.analysis.plotting import pyplot

    curves, period = delay_curves(Path(path))
    plt = pyplot()
    fig, axes = plt.subplots(2, 1, figsize=(7, 6), sharex=True)
    lines = []
    for comp, c in sorted(curves.items()):
        x = c["tau"] / period if period else c["tau"]
        for ax, key, name in ((axes[0], "cost", "total cost ∫ℓ dt"), (axes[1], "violation", "largest violation")):
            v = c[key]
            ax.errorbar(x, v[:, 0], yerr=[v[:, 0] - v[:, 1], v[:, 2] - v[:, 0]], marker="o", capsize=3,
                        label=f"delay_compensation: {comp}")
            ax.set_ylabel(name)
            ax.grid(True, alpha=0.3)
        lines.append(f"{comp}: " + ", ".join(f"τ={t:g}: cost {cc:.4g}, viol {vv:.3g}"
                                             for t, cc, vv in zip(c["tau"], c["cost"][:, 0], c["violation"][:, 0])))
    axes[0].legend(fontsize="small")
    axes[1].set_xlabel("τ / δ" if period else "τ (s)")
    axes[0].set_title(f"{Path(path).name}: cost and violation against the computation delay")
    fig.tight_layout()
    out.parent.mkdir(parents=True, exist_ok=True)
    fig.savefig(out, dpi=120)
    plt.close(fig)
    return out, "\n".join(lines)
