"""A sweep's metric against its grid values, one line per grid axis (``rampc sweep --plot``)."""

from __future__ import annotations

from pathlib import Path

import numpy as np

from rampc_cli.sweep.summary import aggregate, load_sweep, verified


def plot_sweep(path: Path, out: Path, metric: str = "total_cost") -> Path:
    """One gridded parameter: ``metric`` against it with a mean ± std band and min/max.
    Otherwise: the spread of each true state over the seeds (mean ± std, min–max) per
    grid point, read from the points' MCAP logs."""
    from rampc_cli.analysis.plotting import pyplot

    plt = pyplot()

    state = load_sweep(path)
    state["points"] = verified(state["points"])
    grid = state["definition"].get("grid", [])
    groups = aggregate(state["points"])
    if len(grid) == 1:
        param = grid[0][0]
        try:
            xs = np.array([float(g["grid"][param]) for g in groups])
            labels = None
        except ValueError:
            xs, labels = np.arange(len(groups)), [g["grid"][param] for g in groups]
        stat = [g["metrics"].get(metric) for g in groups]
        keep = [i for i, s in enumerate(stat) if s]
        if not keep:
            raise ValueError(f"no completed point has the metric {metric!r}")
        x = xs[keep]
        mean = np.array([stat[i]["mean"] for i in keep])
        std = np.array([stat[i]["std"] for i in keep])
        lo = np.array([stat[i]["min"] for i in keep])
        hi = np.array([stat[i]["max"] for i in keep])
        fig, ax = plt.subplots(figsize=(7, 4))
        ax.fill_between(x, lo, hi, alpha=0.15, label="min–max over seeds")
        ax.fill_between(x, mean - std, mean + std, alpha=0.3, label="mean ± std")
        ax.plot(x, mean, "o-", label="mean")
        if labels:
            ax.set_xticks(x, [labels[i] for i in keep])
        ax.set_xlabel(param)
        ax.set_ylabel(metric)
        ax.grid(True, alpha=0.3)
        ax.legend(fontsize="small")
        ax.set_title(f"{path.name}: {metric} vs {param} ({len(state['definition']['seeds'])} seeds)")
    else:
        from rampc_cli.record.salvage import read_log

        fig, axes = None, None
        for g in groups:
            recs = [r for r in state["points"] if r["status"] == "completed"
                    and (", ".join(f"{k}={v}" for k, v in r["grid"].items()) or "(base)") == g["key"]]
            trajs, t_ref = [], None
            for r in recs:
                t, x = read_log(Path(r["run_dir"]) / "log.mcap").series("/truth/x", "x")
                if t_ref is None:
                    t_ref = t
                if len(t) == len(t_ref):
                    trajs.append(x)
            if not trajs:
                continue
            X = np.stack(trajs)  # (seeds, k, n)
            if fig is None:
                fig, axes = plt.subplots(X.shape[2], 1, figsize=(8, 2.4 * X.shape[2]), sharex=True,
                                         squeeze=False)
            for i in range(X.shape[2]):
                ax = axes[i, 0]
                m, s = X[:, :, i].mean(0), X[:, :, i].std(0)
                line, = ax.plot(t_ref, m, label=f"{g['key']} (n={len(trajs)})")
                ax.fill_between(t_ref, m - s, m + s, color=line.get_color(), alpha=0.3)
                ax.fill_between(t_ref, X[:, :, i].min(0), X[:, :, i].max(0), color=line.get_color(),
                                alpha=0.1)
                ax.set_ylabel(f"x{i + 1}")
                ax.grid(True, alpha=0.3)
        if fig is None:
            raise ValueError("no completed point to plot")
        axes[0, 0].legend(fontsize="small")
        axes[-1, 0].set_xlabel("t [s]")
        fig.suptitle(f"{path.name}: true state over seeds (mean, ±std, min–max)", fontsize="medium")
    fig.tight_layout()
    fig.savefig(out, dpi=120)
    plt.close(fig)
    return Path(out)
