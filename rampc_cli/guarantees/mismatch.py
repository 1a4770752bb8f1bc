"""The model is not the plant: where the backend's plant differs from the controller's model
(the backend config's ``model_mismatch`` says how; ``""``: the backend integrates the model
plus the scenario's Δ), the difference is part of the uncertainty, and no constant certified
on the model covers it.

The check then adds ``model–plant mismatch``: ``not covered`` (heuristic). A simulated
backend (``mismatch_samplable``) is run open loop from x0 for a few held inputs in U and the
interval mismatch ``δ_k = (x_{k+1} − x_k − T u_k)/T`` (what σ estimates; the backend's
``info["delta"]``) is compared with the budget the scenario gives for it (the controller's
``f_max``, and ``l_x`` against ``‖δ_{k+1} − δ_k‖ / max_j ‖x_{k+1}(j) − x_k(j)‖`` on the dense
paths): sampled, so a lower estimate — below it the budget is ``wrong``, above it
``unproven``; never ``holds``. A backend that does not declare ``model_mismatch`` (a plugin)
is treated as differing."""

from __future__ import annotations

import numpy as np


def fmt(v: float) -> str:
    return f"{v:.4g}"  # as guarantees.common.fmt (not imported: check.py imports this module)

SEQUENCES, CYCLES, SEED = 4, 10, 0  # open-loop input sequences × held intervals, their seed


def sample_mismatch(scn, plant, T: float, norm) -> tuple[float, float, int]:
    """``(max ‖δ_k‖, max ‖δ_{k+1} − δ_k‖ / max_j ‖x_{k+1}(j) − x_k(j)‖, intervals)`` over
    :data:`SEQUENCES` open-loop runs of :data:`CYCLES` inputs uniform in U (deterministic)."""
    from rampc_cli.backends.disturbances import build_disturbance

    rng = np.random.default_rng(SEED)
    worst, slope, count = 0.0, 0.0, 0
    for _ in range(SEQUENCES):
        backend = scn.backend.build(plant, build_disturbance(scn.disturbance, plant.n), scn.plant.x0)
        try:
            _, info = backend.reset(SEED)
            prev = None
            for k in range(CYCLES):
                u = rng.uniform(plant.U.lower, plant.U.upper)
                _, info = backend.advance(u, (k + 1) * T)
                d = np.asarray(info["delta"], float)
                seg = np.asarray(info["segment"][1], float)
                worst, count = max(worst, float(np.linalg.norm(d, norm))), count + 1
                if prev is not None:
                    dx = float(np.max(np.linalg.norm(seg - prev[1], norm, axis=1)))
                    if dx > 0:
                        slope = max(slope, float(np.linalg.norm(d - prev[0], norm)) / dx)
                prev = (d, seg)
        finally:
            backend.close()
    return worst, slope, count


def mismatch_item(scn, c) -> None:
    """Add ``model–plant mismatch`` to the check ``c`` when the backend's plant is not the
    controller's model (module docstring)."""
    what = getattr(type(scn.backend), "model_mismatch", None)
    if what == "":
        return
    name = f"model–plant mismatch (backend {scn.backend.type})"
    what = what or "the backend does not declare that it integrates the controller's model"
    cfg = scn.controller
    if not getattr(type(scn.backend), "mismatch_samplable", False):
        c.add("assumptions", name, "", what,
              "not covered: the theorem's constants are the model's; the plant's difference from it "
              "is neither bounded nor sampled", True, "not covered: model–plant mismatch", how="not checked")
        return
    plant = scn.plant.build()
    T = float(getattr(cfg, "T", getattr(cfg, "period", 0.0)) or scn.duration / CYCLES)
    norm = np.inf if getattr(cfg, "norm", "2") == "inf" else 2
    try:
        worst, slope, k = sample_mismatch(scn, plant, T, norm)
    except Exception as exc:  # noqa: BLE001 - a backend that cannot be run open loop: not sampled
        c.add("assumptions", name, "", f"{what}; open-loop sampling failed ({type(exc).__name__}: {exc})",
              "not covered: the plant's difference from the model is neither bounded nor sampled", True,
              "not covered: model–plant mismatch", how="not checked")
        return
    f_max, l_x = getattr(cfg, "f_max", None), getattr(cfg, "l_x", None)
    if f_max is None and l_x is not None and "f_max" not in plant.constants:
        f_max = l_x * float(np.max(np.linalg.norm(np.c_[plant.X.lower, plant.X.upper].T, norm, axis=1)))
    nm = "‖·‖∞" if norm == np.inf else "‖·‖₂"
    src = (f"{what}; {k} open-loop intervals of T = {fmt(T)} s from x0, inputs uniform in U "
           f"(sampled: lower estimates)")
    value = f"max {nm} δ_k = {fmt(worst)}, max ‖δ_{{k+1}} − δ_k‖/‖x_{{k+1}} − x_k‖ = {fmt(slope)}"
    below = [f"{sym} = {fmt(v)} < the sampled {fmt(seen)}" for sym, v, seen in
             (("f_max", f_max, worst), ("l_x", l_x, slope)) if v is not None and v < seen]
    budget = ", ".join(f"{s} = {fmt(v)}" for s, v in (("f_max", f_max), ("l_x", l_x)) if v is not None)
    if below:
        verdict = (f"wrong (the scenario's budget for the mismatch is below what the plant shows: "
                   f"{'; '.join(below)}; the constants certified above are the model's)")
        short = f"model–plant mismatch: {'; '.join(below)} (sampled on backend {scn.backend.type})"
    else:
        verdict = (f"not covered: model–plant mismatch only sampled (within {budget or 'no budget'}; "
                   "the constants certified above are the model's)")
        short = "not covered: model–plant mismatch (only sampled)"
    c.add("assumptions", name, value, src, verdict, True, short, how="sampled")
