"""Figures 3.3–3.5 of Yang (2021) from a LAMPC run's MCAP, and the numbers behind them.

``lampc_figure RUN [--out DIR]`` writes, into ``DIR`` (default: the run directory):

- ``fig3_3_states.png`` — the true states (dense) with the noisy samples ``x̄(t_k)`` as
  dots, and the applied input with its bounds ``|u| ≤ u_max`` (Fig 3.3);
- ``fig3_4_value.png`` — ``V(x̄(t_k))``, the optimal cost at each sample (``/lampc/value``),
  linear and logarithmic, with the time where it stops decreasing (Fig 3.4);
- ``fig3_5_intervals.png`` — the inter-sample intervals ``Δt_0*`` chosen by the
  self-trigger (3.6) with the floor ``log(1+δ)/L_f`` and ``log(1+ρ)/L_f``, and the horizon
  lengths ``T_k`` (Fig 3.5);

and prints the summary of :func:`lampc_summary`.

"Stops decreasing" (:func:`value_plateau`): the floor is the median of ``V`` over the last
quarter of the samples (the run is assumed to end at rest, where noise keeps ``V`` from
going lower); ``V`` stops decreasing at the first sample where it reaches that floor.
Reported: that time, the floor, the 5–95 % range of ``V`` from then on, and the share of
samples before it at which ``V`` decreased.
"""

from __future__ import annotations

from pathlib import Path

import numpy as np

from rampc_cli.analysis.plotting import axis_label, lay_out, units_of


def _series(log, topic: str, key: str) -> tuple[np.ndarray, np.ndarray]:
    if topic not in log.messages:
        raise ValueError(f"the run has no {topic} (not a lampc run?)")
    return log.series(topic, key)


def value_plateau(t: np.ndarray, V: np.ndarray) -> dict:
    """Where ``V`` stops decreasing (module docstring)."""
    t, V = np.asarray(t, float), np.asarray(V, float)
    floor = float(np.median(V[-max(1, len(V) // 4):]))
    k = int(np.argmax(V <= floor))
    after = V[k:]
    dec = np.diff(V[: k + 1]) <= 0
    return {"t": float(t[k]), "k": k, "V0": float(V[0]), "V_floor": floor,
            "V_p5_after": float(np.percentile(after, 5)), "V_p95_after": float(np.percentile(after, 95)),
            "share_decreasing_before": float(dec.mean()) if dec.size else 1.0}


def lampc_summary(log) -> dict:
    """Numbers behind Figs 3.3–3.5: V plateau, intervals, horizons, samples, final state."""
    tV, V = _series(log, "/lampc/value", "V")
    _, dt0 = _series(log, "/lampc/interval", "dt0")
    _, T = _series(log, "/lampc/horizon", "T")
    steps = [np.asarray(d, float) for d in log.field("/lampc/steps", "dt")]
    tight = (log.messages.get("/lampc/tightening") or [{}])[0]
    t, x = log.trajectory()
    out = {
        "samples": int(len(V)),
        "dt0_min": float(dt0.min()), "dt0_median": float(np.median(dt0)), "dt0_max": float(dt0.max()),
        "dt_all_min": float(min(s.min() for s in steps)) if steps else float("nan"),
        "dt_floor": float(tight.get("dt_min", float("nan"))),
        "T_min": float(T.min()), "T_median": float(np.median(T)), "T_max": float(T.max()),
        "final_state_norm": float(np.linalg.norm(x[-1])) if len(x) else float("nan"),
        "value": value_plateau(tV, V),
    }
    if len(x):
        nx = np.linalg.norm(x, axis=1)
        tail = t >= out["value"]["t"]
        out["state_norm_max_after_floor"] = float(nx[tail].max()) if tail.any() else float("nan")
    return out


def _mpl():
    from rampc_cli.analysis.plotting import pyplot

    return pyplot()


def plot_states(log, out: Path) -> Path:
    plt = _mpl()
    sig = log.signals
    names = sig.get("/truth/x", {}).get("x", {}).get("names") or []
    units = (sig.get("/truth/x", {}).get("x", {}).get("unit") or "").split(",")
    t, x = log.trajectory()
    ty, y = log.series("/plant/y", "y")
    tu, u = log.series("/plant/u", "u")
    n = x.shape[1]
    fig, axes = plt.subplots(n + 1, 1, figsize=(8, 1.9 * (n + 1)), sharex=True)
    for i in range(n):
        ax = axes[i]
        ax.plot(t, x[:, i], "-", color="C0", lw=1.2, label="x (true)")
        ax.plot(ty, y[:, i], ".", color="C1", ms=2.5, label=r"$\bar{x}(t_k)$ (sampled, noisy)")
        name = names[i] if i < len(names) else f"x{i + 1}"
        unit = units[i] if i < len(units) else ""
        ax.set_ylabel(axis_label(name, unit))
        ax.axhline(0, color="k", lw=0.5)
        ax.grid(True, alpha=0.3)
    t_end = float(t[-1]) if len(t) else float(tu[-1])
    ax = axes[n]
    ax.step(np.append(tu, t_end), np.append(u[:, 0], u[-1, 0]), where="post", color="C2", lw=1.0)
    u_max = log.scenario.get("plant", {}).get("u_max")
    if u_max:
        for s in (-1, 1):
            ax.axhline(s * u_max[0], color="r", ls="--", lw=0.8)
    u_name = (log.signals.get("/plant/u", {}).get("u", {}).get("names") or ["u"])[0]
    ax.set_ylabel(axis_label(u_name, units_of(log, "/plant/u", "u", 1)[0]))
    ax.set_xlabel("t [s]")
    ax.grid(True, alpha=0.3)
    lay_out(fig, f"{log.scenario.get('name')}: state and input under LAMPC (Yang 2021, Fig 3.3)",
            *axes[0].get_legend_handles_labels(), fontsize=10)
    fig.savefig(out, dpi=120)
    plt.close(fig)
    return out


def plot_value(log, out: Path) -> Path:
    plt = _mpl()
    tV, V = _series(log, "/lampc/value", "V")
    p = value_plateau(tV, V)
    fig, axes = plt.subplots(2, 1, figsize=(8, 5.5), sharex=True)
    for ax, scale in zip(axes, ("linear", "log")):
        ax.plot(tV, V, ".-", color="C0", ms=3, lw=0.8, label=r"$V(\bar{x}(t_k))$")
        ax.axvline(p["t"], color="C3", ls="--", lw=1,
                   label=f"reaches its floor: t = {p['t']:.2f} s")
        ax.axhline(p["V_floor"], color="C2", ls=":", lw=1,
                   label=f"floor (median, last quarter) = {p['V_floor']:.3g}")
        ax.set_yscale(scale)
        ax.set_ylabel(axis_label("V" + (" (log)" if scale == "log" else ""), "1"))
        ax.grid(True, alpha=0.3, which="both")
    axes[0].legend(loc="upper right", fontsize="small")
    axes[1].set_xlabel(r"$t_k$ [s]")
    fig.suptitle(f"{log.scenario.get('name')}: " r"optimal value $V(\bar{x}(t_k))$ at the samples "
                 "(Yang 2021, Fig 3.4)",
                 fontsize="medium")
    fig.tight_layout()
    fig.savefig(out, dpi=120)
    plt.close(fig)
    return out


def plot_intervals(log, out: Path) -> Path:
    plt = _mpl()
    tk, dt0 = _series(log, "/lampc/interval", "dt0")
    _, T = _series(log, "/lampc/horizon", "T")
    tight = (log.messages.get("/lampc/tightening") or [{}])[0]
    ctrl = log.scenario.get("controller", {})
    fig, axes = plt.subplots(2, 1, figsize=(8, 5.5), sharex=True)
    ax = axes[0]
    ax.stem(tk, dt0, basefmt=" ", markerfmt=".", linefmt="C0-")
    L_f = tight.get("L_f")
    if L_f:
        if "rho" in ctrl:
            ax.axhline(np.log1p(ctrl["rho"]) / L_f, color="C2", ls=":", lw=1,
                       label=r"$\log(1+\rho)/L_f$ (smallest with this cost)")
        ax.axhline(tight["dt_min"], color="r", ls="--", lw=1, label=r"$\log(1+\delta)/L_f$ (Zeno floor)")
        ax.legend(loc="upper right", fontsize="small")
    ax.set_ylabel(r"$t_{k+1}-t_k$ [s]")
    ax.set_ylim(bottom=0)
    ax.grid(True, alpha=0.3)
    ax = axes[1]
    ax.plot(tk, T, ".-", color="C1", ms=3, lw=0.8)
    ax.set_ylabel(r"horizon $T_k$ [s]")
    ax.set_ylim(bottom=0)
    ax.set_xlabel(r"$t_k$ [s]")
    ax.grid(True, alpha=0.3)
    fig.suptitle(f"{log.scenario.get('name')}: self-triggered inter-sample intervals and horizons "
                 "(Yang 2021, Fig 3.5)",
                 fontsize="medium")
    fig.tight_layout()
    fig.savefig(out, dpi=120)
    plt.close(fig)
    return out


def write_figures(run: Path | str, out_dir: Path | str | None = None) -> tuple[list[Path], dict]:
    from rampc_cli.analysis.compare import resolve_run
    from rampc_cli.record.salvage import DamagedFile, read_log

    run_dir = resolve_run(run)
    log = read_log(run_dir / "log.mcap")  # the salvaging reader, as `rampc show`
    if log.note and not log.messages:
        raise DamagedFile(f"{run_dir / 'log.mcap'}: {log.note}")
    out_dir = Path(out_dir) if out_dir is not None else run_dir
    out_dir.mkdir(parents=True, exist_ok=True)
    summary = lampc_summary(log)
    paths = [plot_states(log, out_dir / "fig3_3_states.png"),
             plot_value(log, out_dir / "fig3_4_value.png"),
             plot_intervals(log, out_dir / "fig3_5_intervals.png")]
    return paths, summary


def format_summary(s: dict) -> str:
    v = s["value"]
    return "\n".join([
        f"samples: {s['samples']}; final ‖x‖ = {s['final_state_norm']:.4g}",
        f"inter-sample Δt_0: min {s['dt0_min']:.4g} s, median {s['dt0_median']:.4g} s, "
        f"max {s['dt0_max']:.4g} s (all Δt_i ≥ {s['dt_all_min']:.4g} s; floor log(1+δ)/L_f = "
        f"{s['dt_floor']:.4g} s)",
        f"horizon T_k: min {s['T_min']:.4g} s, median {s['T_median']:.4g} s, max {s['T_max']:.4g} s",
        f"V(x̄(t_k)): {v['V0']:.4g} at t_0, stops decreasing at t = {v['t']:.3g} s (sample {v['k']}); "
        f"floor (median of the last quarter) {v['V_floor']:.4g}, 5–95 % from then on "
        f"{v['V_p5_after']:.4g}–{v['V_p95_after']:.4g}; "
        f"V decreased at {v['share_decreasing_before']:.0%} of the samples before",
    ])
