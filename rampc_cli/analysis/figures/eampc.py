"""``rampc figure``: the EAMPC figures of Yang (2021) from a run's MCAP (Figs 4.4–4.6, 5.2–5.3).

- ``rampc figure sigma RUN --out f.png``: the estimate ``σ_k`` (held over each period)
  against the true drift ``f(x(t))`` along the dense true trajectory and at the samples
  (Fig 4.6 / 5.3). ``f`` is recomputed here from ``/truth/x`` and ``/truth/segment`` with
  the plant rebuilt from the scenario stored in the MCAP, so the controller never had to
  see the truth. Also prints ``max_k ‖f(x_k) − σ_k‖`` per component and in the scenario's
  norm, next to Lemma 1's bound at ``t = t_k``, ``φ(0) = l_x (f_max + max_U‖Bu‖) Γ T``.
- ``rampc figure states RUN --out f.png``: states and inputs (Fig 4.4 / 4.5 / 5.2).
- ``rampc figure partition SCENARIO --out f.png``: a 2-D slice of the explicit partition
  (regions coloured, infeasible parameters white) in two components of ``θ = (x, σ)``,
  the others fixed (``--fix``); built or loaded from the cache like a run does. Prints the
  complexity report: regions per block, coverage of the declared box, worst-case
  operations, build time, and (``--run RUN``) the share of that run's updates served
  explicitly.
"""

from __future__ import annotations

from pathlib import Path

import numpy as np


def _plant_of(scn: dict):
    from rampc_cli.registry import catalogue

    return catalogue("plants")[scn["plant"]["type"]].model_validate(scn["plant"]).build()


def _drift(plant):
    if getattr(plant, "drift", None) is not None:
        return lambda x: np.asarray(plant.drift(x), float).reshape(-1)
    zero = np.zeros(plant.m)
    return lambda x: plant.f_numpy(x, zero)


def sigma_data(log) -> dict:
    """σ_k, f(x_k) at the samples and f(x(t)) on the dense truth, from a run log."""
    scn = log.scenario
    plant = _plant_of(scn)
    f = _drift(plant)
    ts, sig = log.series("/estimator/sigma", "sigma")
    tx, x = log.series("/truth/x", "x")
    if not sig.size:
        raise ValueError("the run has no /estimator/sigma (not an EAMPC run?)")
    fk = np.array([f(xi) for xi in x[: len(ts)]])
    t_d, x_d = log.trajectory()
    f_d = np.array([f(xi) for xi in x_d])
    return {"plant": plant, "t": ts, "sigma": sig, "f_k": fk, "t_dense": t_d, "f_dense": f_d,
            "scenario": scn}


def lemma1_phi0(scn: dict, plant) -> tuple[float, str] | None:
    """``φ(0)`` of (4.13) from the scenario's controller constants, and the norm."""
    from rampc_cli.controllers.eampc import EampcConfig, EampcController, migrate_legacy
    from rampc_cli.registry import catalogue

    c = scn.get("controller", {})
    if catalogue("controllers").get(c.get("type")) is not EampcConfig:
        return None
    cfg = EampcConfig.model_validate({**migrate_legacy(c), "solver": "online"})
    ctrl = EampcController(cfg, plant)
    return ctrl.tight.phi(0.0), cfg.norm


def plot_sigma(log, out: Path) -> tuple[Path, str]:
    from rampc_cli.analysis.plotting import axis_label, lay_out, per_second, pyplot, units_of

    plt = pyplot()

    d = sigma_data(log)
    n = d["sigma"].shape[1]
    names = d["plant"].state_names
    units = [per_second(u) for u in units_of(log, "/truth/x", "x", n)]
    t_end = float(d["t_dense"][-1]) if len(d["t_dense"]) else float(d["t"][-1])  # a stop rule ends early
    fig, axes = plt.subplots(n, 1, figsize=(9, 2.2 * n), sharex=True, squeeze=False)
    for i, ax in enumerate(axes[:, 0]):
        ax.plot(d["t_dense"], d["f_dense"][:, i], "-", lw=1.2, label="f(x(t)) (truth)")
        ax.step(np.append(d["t"], t_end), np.append(d["sigma"][:, i], d["sigma"][-1, i]), "--",
                where="post", lw=1.2, label="σ_k (estimate)")
        ax.plot(d["t"], d["f_k"][:, i], ".", ms=3, label="f(x_k)")
        ax.set_ylabel(axis_label(f"f, σ ({names[i]})", units[i]))
        ax.grid(True, alpha=0.3)
    axes[-1, 0].set_xlabel("t [s]")
    lay_out(fig, f"{d['scenario'].get('name')}: σ_k vs f(x) (Yang 2021 Fig 4.6 / 5.3)",
            *axes[0, 0].get_legend_handles_labels())
    out = Path(out)
    fig.savefig(out, dpi=120)
    plt.close(fig)
    err = np.abs(d["f_k"] - d["sigma"])
    lines = [f"max_k |f_i(x_k) − σ_k,i| = {np.round(err.max(axis=0), 5).tolist()}"]
    phi = lemma1_phi0(d["scenario"], d["plant"])
    if phi is not None:
        bound, norm = phi
        e = err.max(axis=1) if norm == "inf" else np.linalg.norm(err, axis=1)
        k = int(e[1:].argmax()) + 1 if len(e) > 1 else 0
        lines.append(f"max_k ‖f(x_k) − σ_k‖_{norm} = {e[1:].max() if len(e) > 1 else 0:.5g} "
                     f"(at t = {d['t'][k]:.3f} s); Lemma 1 bound φ(0) = {bound:.5g}")
    return out, "\n".join(lines)


def parse_fix(fix: str, d: int) -> np.ndarray:
    vals = np.zeros(d)
    if fix:
        parts = [float(v) for v in fix.split(",")]
        if len(parts) != d:
            raise ValueError(f"--fix needs {d} comma-separated numbers (θ = (x, σ))")
        vals[:] = parts
    return vals


def default_axes(c: dict, n: int) -> tuple[int, int]:
    """The slice ``figure partition`` draws by default: the two parameters of the block with
    the most regions (its own x_i–σ_i plane), else (x1, σ1) of an unsplit θ = (x, σ)."""
    blocks = [b for b in c["blocks"] if len(b["theta"]) >= 2]
    if blocks:
        best = max(blocks, key=lambda b: b["n_regions"])
        return int(best["theta"][0]), int(best["theta"][1])
    return 0, n


def plot_partition(scn, out: Path, axes: tuple[int, int] | None = None, fix: str = "", grid: int = 300,
                   explicit_share: float | None = None) -> tuple[Path, str]:
    """A 2-D slice of the explicit partition of an EAMPC scenario ``scn`` (a :class:`Scenario`)
    in the components ``axes`` of θ = (x, σ) (default :func:`default_axes`), the others
    fixed at ``fix`` (default 0) and stated on the figure; returns the PNG and the
    complexity report."""
    from rampc_cli.analysis.plotting import axis_label, lay_out, pyplot

    plt = pyplot()
    from matplotlib.colors import ListedColormap

    from rampc_cli.controllers.eampc import EampcConfig

    if not isinstance(scn.controller, EampcConfig):
        raise ValueError("not an EAMPC scenario")
    plant = scn.plant.build()
    cfg = scn.controller.model_copy(update={"solver": "explicit"})
    ctrl = cfg.build(plant)
    part = ctrl.partition
    c = ctrl.complexity()
    i0, i1 = axes if axes is not None else default_axes(c, plant.n)
    if not (0 <= i0 < part.d and 0 <= i1 < part.d) or i0 == i1:
        raise ValueError(f"--axes {i0},{i1}: give two different components of θ = (x, σ), "
                         f"0..{part.d - 1}")
    base = parse_fix(fix, part.d)
    g0 = np.linspace(part.theta_lo[i0], part.theta_hi[i0], grid)
    g1 = np.linspace(part.theta_lo[i1], part.theta_hi[i1], grid)
    G0, G1 = np.meshgrid(g0, g1)
    Th = np.tile(base, (G0.size, 1))
    Th[:, i0], Th[:, i1] = G0.ravel(), G1.ravel()
    reg = part.locate_batch(Th).reshape(G0.shape).astype(float)
    shown = np.unique(reg[reg >= 0])
    remap = {r: j for j, r in enumerate(shown)}
    img = np.where(reg >= 0, np.vectorize(lambda r: remap.get(r, -1))(reg), np.nan)
    fig, ax = plt.subplots(figsize=(6.5, 5.5))
    tab = plt.get_cmap("tab20").colors  # distinct neighbours; cycles past 20 regions
    cmap = ListedColormap([tab[j % 20] for j in range(max(len(shown), 1))]).with_extremes(bad="white")
    ax.pcolormesh(G0, G1, np.ma.masked_invalid(img), cmap=cmap, shading="auto")
    k = np.nan_to_num(img, nan=-1)  # region boundaries, so thin regions show too
    edge = np.zeros(k.shape, bool)
    edge[1:, :] |= (k[1:, :] != k[:-1, :]) & (k[1:, :] >= 0) & (k[:-1, :] >= 0)
    edge[:, 1:] |= (k[:, 1:] != k[:, :-1]) & (k[:, 1:] >= 0) & (k[:, :-1] >= 0)
    ax.pcolormesh(G0, G1, np.ma.masked_where(~edge, edge.astype(float)), cmap="gray_r",
                  vmin=0, vmax=2.5, shading="auto")
    names, units = theta_names(plant)
    ax.set_xlabel(axis_label(names[i0], units[i0]))
    ax.set_ylabel(axis_label(names[i1], units[i1]))
    fixed = [f"{names[j]} = {base[j]:g}" + (f" [{units[j]}]" if units[j] else "")
             for j in range(part.d) if j not in (i0, i1)]
    block = next((j for j, b in enumerate(c["blocks"]) if {i0, i1} <= set(b["theta"])), None)
    where = f" (block {block}'s own parameters)" if block is not None and len(c["blocks"]) > 1 else ""
    lay_out(fig, f"{scn.name}: explicit law on ({names[i0]}, {names[i1]}){where}, {len(shown)} "
            f"regions in this slice ({c['n_regions']} stored in {len(c['blocks']) or 1} block(s), "
            f"{'complete' if c['complete'] else 'incomplete'}); white: infeasible\n"
            + ("fixed: " + ", ".join(fixed) if fixed else "no other parameters"))
    fig.savefig(out, dpi=120)
    plt.close(fig)
    return Path(out), complexity_report(c, explicit_share)


def theta_names(plant) -> tuple[list[str], list[str]]:
    """Names and units of θ = (x, σ): ``x1 … xn`` in the state units, ``σ1 … σn`` in theirs
    per second (σ estimates f(x), a rate of the state; (4.11))."""
    from rampc_cli.analysis.plotting import per_second

    units = [str(u) for u in getattr(plant, "state_units", [""] * plant.n)]
    return ([*(f"x{i + 1}" for i in range(plant.n)), *(f"σ{i + 1}" for i in range(plant.n))],
            [*units, *(per_second(u) for u in units)])


def complexity_report(c: dict, explicit_share: float | None = None) -> str:
    """The honest summary of an explicit law (:meth:`EampcController.complexity`)."""
    lines = []
    for j, b in enumerate(c["blocks"]):
        lines.append(f"block {j}: θ{b['theta']}, {b['n_U']} decisions, {b['n_regions']} regions, "
                     f"coverage {b['coverage']:.4f}, {'complete' if b['complete'] else 'incomplete'}, "
                     f"built in {b['offline_time_s']:.2f} s")
    if c["free_parameters"]:
        lines.append(f"θ{c['free_parameters']} do not enter the law")
    box = c["feasible_share"] * c["coverage"]
    lines.append(f"regions: {c['n_regions']} stored (product partition {c['product_regions']}); "
                 f"feasible share of the declared box {c['feasible_share']:.3f} ± "
                 f"{c['feasible_share_stderr']:.3f}, law defined on {box:.1%} of the box "
                 f"(coverage of the feasible part {c['coverage']:.4f}, Monte Carlo, {c['samples']} samples)"
                 + ("" if c["complete"] else f"; INCOMPLETE: {c['reason']}"))
    ops = c["worst_case_ops"]
    lines.append(f"worst case per evaluation: {ops['multiply_adds']} multiply-adds + "
                 f"{ops['comparisons']} comparisons ({ops['rows']} rows); build time "
                 f"{c['offline_time_s']:.2f} s ({c['source']})")
    lines.append("share of updates served explicitly: "
                 + (f"{explicit_share:.1%} (in the run given)" if explicit_share is not None
                    else "n/a (give --run RUN for a run's share)"))
    return "\n".join(lines)
