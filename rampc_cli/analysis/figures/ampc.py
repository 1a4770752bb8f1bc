"""``rampc figure``: figures of Yang (2021) Chapter 2 drawn from a run's MCAP.

- ``rampc figure uncertainty RUN --at 3 --out fig.png`` (Fig 2.5): at the re-plan ``t_k``
  nearest ``--at``, the radius ``φ(x_k, t − t_k)`` of ``Ŵ_k(t)`` (2.15) over the horizon
  (dense, recomputed from the logged ``/controller/bounds`` and ``‖x_k‖``, with the logged
  grid values as markers), the radius of the outer ball of ``W_k(t)`` (2.16) actually used
  on each δ-interval (steps), and ``θ`` (the radius of Ω, horizontal line).

The state/input overlays of Figs 2.3, 2.4 and 2.6 are ``rampc compare RUN RUN --plot f.png``.
"""

from __future__ import annotations

from pathlib import Path

import numpy as np


def uncertainty_at(log, at: float) -> dict:
    """The ``/controller/uncertainty`` message of the re-plan nearest ``at`` (+ bounds)."""
    msgs = log.messages.get("/controller/uncertainty", [])
    if not msgs:
        raise ValueError("the run has no /controller/uncertainty (not an ampc/minmax run?)")
    times = np.asarray(log.times["/controller/uncertainty"], float)
    k = int(np.argmin(np.abs(times - at)))
    bounds = (log.messages.get("/controller/bounds") or [{}])[0]
    return {"t_k": float(times[k]), **msgs[k], "bounds": bounds}


def plot_uncertainty(log, at: float, out: Path) -> tuple[Path, str]:
    from rampc_cli.analysis.plotting import axis_label, per_second, pyplot, units_of

    plt = pyplot()

    from rampc_cli.controllers.uncertainty import Bounds

    u = uncertainty_at(log, at)
    grid = np.asarray(u["t"], float)
    t_k, theta = u["t_k"], float(u["theta"])
    radius = np.asarray(u["radius"], float)
    what = np.asarray(u["what_radius"], float)
    fig, ax = plt.subplots(figsize=(7, 4))
    summary = f"t_k = {t_k:g} s: θ = {theta:.4g}"
    b = u["bounds"]
    if "gamma" in b and np.isfinite(what).all() and what[0] < theta:
        bounds = Bounds.from_dict(b)
        td = np.linspace(grid[0], grid[-1], 400)
        phi = bounds.phi(float(u["xk_norm"]), td - t_k)
        ax.plot(td, phi, "-", color="C0", label=r"radius of $\hat{\mathcal{W}}_k(t)$: $\varphi(x_k, t-t_k)$")
        ax.plot(grid, what, "o", color="C0", ms=3)
        if np.any(phi >= theta):
            reach = f"reaches θ after {td[np.argmax(phi >= theta)] - t_k:.3g} s"
        else:
            reach = f"stays below θ over the horizon (φ(x_k, T) = {phi[-1]:.4g})"
        summary += (f", φ(x_k, 0) = γ = {what[0]:.4g}, φ {reach} "
                    f"(‖x_k‖ = {float(u['xk_norm']):.4g})")
    else:
        summary += " (Ŵ_k = Ω at this re-plan: no adaptive information)"
    ax.step(np.append(grid[:-1], grid[-1]), np.append(radius, radius[-1]), where="post",
            color="C1", label=r"outer ball of $\mathcal{W}_k(t)$ per interval")
    ax.axhline(theta, color="k", ls="--", lw=1, label=r"$\theta$ (radius of $\Omega$)")
    ax.set_xlabel("t [s]")
    n_x = len(log.signals.get("/truth/x", {}).get("x", {}).get("names") or [1])
    rates = list(dict.fromkeys(per_second(v) for v in units_of(log, "/truth/x", "x", n_x)))
    ax.set_ylabel(axis_label("radius", ", ".join(rates)))
    ax.set_ylim(0, max(theta, radius.max()) * 1.6)
    ax.set_xlim(grid[0], grid[-1])
    ax.grid(True, alpha=0.3)
    ax.legend(loc="upper left", fontsize="small")
    ax.set_title(f"{log.scenario.get('name')}: predicted uncertainty sets at t_k = {t_k:g} s "
                 "(Yang 2021, Fig 2.5)",
                 fontsize="medium")
    fig.tight_layout()
    out = Path(out)
    fig.savefig(out, dpi=120)
    plt.close(fig)
    return out, summary
