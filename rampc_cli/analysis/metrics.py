"""Run metrics, computed from the MCAP record alone (so ``compare`` equals ``run``).

- ``total_cost``: ``∫ ℓ(x(t), u(t)) dt`` over the true dense trajectory (Simpson on each
  held interval, where ``u`` is constant), with the controller's stage cost (absent when
  the controller has no ``cost``);
- ``total_cost.<type>``: the same integral with each cost the plant names as its
  yardstick (``comparison_costs``, e.g. the crane's ``flow_norm``, with default
  parameters): one score for runs whose controllers minimise different costs;
- ``max_violation.<name>``: the largest amount by which each state (on the dense truth)
  and each applied input leaves the plant's own box ``X`` resp. ``U``
  (:meth:`rampc_cli.interfaces.Box.violation_per_coordinate`; 0 when the constraint holds);
- ``rms.<name>``: the time-RMS of each true state (and input) over the run;
- ``rms_tracking.<name>``: the time-RMS of ``x_i − x_ref,i`` for each state the cost
  weights (``Q_ii ≠ 0``), when the cost has a reference ``x_ref``;
- ``solve_time_ms``: median / p95 / max of the controller's solve times, and
  ``solve_time_s.total`` their sum (Table 4.2's "time");
- ``duration``: the simulated time actually run (the end of the last held interval: less
  than the scenario's when a stop rule, a signal or a failure ended the run);
- ``updates`` (controller steps), ``fallbacks`` (steps whose ``u`` did not come from a
  successful solve), ``final_state_norm``; for explicit controllers ``explicit_share`` (the
  share of updates served by the explicit law) and ``grown_regions``; ``relaxed``: updates
  that applied the optimum of the ℓ1-softened problem;
- ``monitors.<name>.violations``, ``.worst_ratio``: per run-time monitor
  (``/monitor/<name>``, :mod:`rampc_cli.guarantees.monitors`), the updates whose bound was broken and
  the largest ``value/bound``.
"""

from __future__ import annotations

import numpy as np
from scipy.integrate import simpson

from rampc_cli.interfaces import SolvePath
from rampc_cli.record.mcap_read import RunLog
from rampc_cli.registry import catalogue, cost_from_dict

OK_PATHS = frozenset(p for p in SolvePath if p.solved)  # logged as strings: they compare equal
RELAXED_PATHS = frozenset({SolvePath.SOFT})  # the ℓ1-softened optimum: relaxed, not a fallback


def _plant(scn: dict):
    """The scenario's plant config and model (costs such as ‖f(x, u)‖·(…) need it)."""
    from rampc_cli.registry import plant_from_dict

    cfg = plant_from_dict(scn["plant"])
    return cfg, cfg.build()


def _integrals(values: list[np.ndarray], times: list[np.ndarray]) -> np.ndarray:
    """Simpson's rule on each segment, ``[simpson(v, x=t) for v, t in zip(values, times)]``;
    segments of equal length go through one vectorised call (the same numbers, row by row)."""
    out = np.empty(len(values))
    by_len: dict[int, list[int]] = {}
    for i, t in enumerate(times):
        by_len.setdefault(len(t), []).append(i)
    for idx in by_len.values():
        out[idx] = simpson(np.stack([values[i] for i in idx]), x=np.stack([times[i] for i in idx]), axis=-1)
    return out


def compute_metrics(log: RunLog) -> dict:
    scn = log.scenario
    sig = log.signals
    x_names = sig.get("/truth/x", {}).get("x", {}).get("names") or []
    u_names = sig.get("/plant/u", {}).get("u", {}).get("names") or []
    cost_data = scn["controller"].get("cost")
    cost_cfg = cost_from_dict(cost_data) if cost_data is not None else None
    plant_cfg, plant = _plant(scn)
    segs = log.messages.get("/truth/segment", [])
    tu, u = log.series("/plant/u", "u")
    # the simulated time run (to 1 ns: a full run of 10 s ends at 9.99999999999998 in floats)
    out: dict = {"duration": round(float(segs[-1]["t"][-1]), 9) if segs else 0.0}

    common = {k: catalogue("costs")[k]() for k in getattr(plant_cfg, "comparison_costs", ())}
    common_total = dict.fromkeys(common, 0.0)
    total, t_all, x_all, u_all = 0.0, [], [], []
    delays = log.messages.get("/plant/delay")  # a computation delay: u is piecewise constant
    if delays:
        segs, u, tu = _delay_pieces(segs, delays)
    for seg, uk in zip(segs, u):
        ts, xs = np.asarray(seg["t"], float), np.asarray(seg["x"], float)
        if len(ts) < 2:
            continue
        t_all.append(ts)
        x_all.append(xs)
        u_all.append(np.repeat(uk[None, :], len(ts), 0))
    if t_all:  # every segment's stage cost in one call, integrated per segment
        X, U = np.concatenate(x_all), np.concatenate(u_all)
        cuts = np.cumsum([len(ts) for ts in t_all])[:-1]
        if cost_cfg is not None:
            for v in _integrals(np.split(cost_cfg.stage_numpy(X, U, plant), cuts), t_all):
                total += float(v)
        for k, c in common.items():
            for v in _integrals(np.split(c.stage_numpy(X, U, plant), cuts), t_all):
                common_total[k] += float(v)
    if cost_cfg is not None:
        out["total_cost"] = total
    for k, v in common_total.items():
        out[f"total_cost.{k}"] = v
    if x_all:
        t_cat, x_cat = np.concatenate(t_all), np.concatenate(x_all)
        span = t_cat[-1] - t_cat[0]
        names = x_names or [f"x{i + 1}" for i in range(x_cat.shape[1])]
        for i, name in enumerate(names):
            ms = sum(float(v) for v in _integrals([xs[:, i] ** 2 for xs in x_all], t_all))
            out[f"rms.{name}"] = float(np.sqrt(ms / span)) if span > 0 else 0.0
        x_ref = getattr(cost_cfg, "x_ref", None)  # a quadratic cost's reference
        if x_ref is not None and span > 0:
            Q = np.atleast_2d(np.asarray(cost_cfg.Q, float))
            q = np.diag(Q) if Q.shape[0] == Q.shape[1] == len(names) else Q.reshape(-1)
            for i, name in enumerate(names):
                if q[i] != 0:
                    ms = sum(float(v) for v in _integrals([(xs[:, i] - x_ref[i]) ** 2 for xs in x_all],
                                                          t_all))
                    out[f"rms_tracking.{name}"] = float(np.sqrt(ms / span))
        out["final_state_norm"] = float(np.linalg.norm(x_cat[-1]))
        viol = plant.X.violation_per_coordinate(x_cat).max(axis=0)
        for name, v in zip(names, viol):
            out[f"max_violation.{name}"] = float(v)
    if u.size:
        names = u_names or [f"u{i + 1}" for i in range(u.shape[1])]
        t_end = float(segs[-1]["t"][-1]) if segs else float(scn.get("duration", tu[-1]))
        dt = np.diff(np.append(tu, t_end))  # each input held until the next (or the run's end)
        span = dt.sum()
        for i, name in enumerate(names):
            out[f"rms.{name}"] = float(np.sqrt(np.sum(u[:, i] ** 2 * dt) / span)) if span > 0 else 0.0
        viol = plant.U.violation_per_coordinate(u).max(axis=0)
        for name, v in zip(names, viol):
            out[f"max_violation.{name}"] = float(v)
    _, st = log.series("/controller/solve_time", "solve_time")
    if st.size:
        out["solve_time_ms.median"] = float(np.median(st) * 1e3)
        out["solve_time_ms.p95"] = float(np.percentile(st, 95) * 1e3)
        out["solve_time_ms.max"] = float(st.max() * 1e3)
        out["solve_time_s.total"] = float(st.sum())
    if delays:
        out.update(delay_metrics(delays))
    paths = log.field("/controller/status", "path")
    out["updates"] = len(paths)
    out["fallbacks"] = sum(1 for p in paths if p not in OK_PATHS | RELAXED_PATHS)
    out["relaxed"] = sum(1 for p in paths if p in RELAXED_PATHS)
    if "explicit" in paths or "/controller/region" in log.messages:  # an explicit law (EAMPC)
        out["explicit_share"] = paths.count("explicit") / len(paths) if paths else 0.0
        out["grown_regions"] = sum(1 for m in log.messages.get("/controller/status", []) if m.get("region") == "grown")
    out.update(monitor_metrics(log))
    return out


def _delay_pieces(segs: list[dict], delays: list[dict]):
    """The segments cut at the input switches of ``/plant/delay`` (``t_switch``; the switch
    time is in a segment twice, end of one piece and start of the next), each piece with its
    constant input: ``(pieces, u (p, m), t_start (p,))``. ``/truth/segment`` and
    ``/plant/delay`` are written once per period, in the same order."""
    pieces, us, starts = [], [], []
    for seg, d in zip(segs, delays):
        ts, xs = np.asarray(seg["t"], float), np.asarray(seg["x"], float)
        switch = list(d.get("t_switch") or [])
        u_p = [np.asarray(v, float) for v in d.get("u_pieces") or []]
        cuts = [0]
        for s in switch[1:]:
            i = int(np.searchsorted(ts, s, side="left"))  # the first of the two samples at s
            cuts.append(min(i + 1, len(ts)))  # the next piece starts at the second
        cuts.append(len(ts))
        for j in range(len(cuts) - 1):
            pieces.append({"t": ts[cuts[j]:cuts[j + 1]], "x": xs[cuts[j]:cuts[j + 1]]})
            us.append(u_p[min(j, len(u_p) - 1)])
            starts.append(switch[min(j, len(switch) - 1)])
    m = us[0].size if us else 0
    return pieces, np.array(us, float).reshape(len(us), m), np.array(starts, float)


def delay_metrics(delays: list[dict]) -> dict:
    """``deadline_misses``, ``skipped_updates`` and ``compute_delay_ms`` median / p95 / max
    of the computation times τ_k (``/plant/delay``, :mod:`rampc_cli.backends.delay`)."""
    tau = np.array([d["tau"] for d in delays if d.get("tau") is not None], float)
    out = {"deadline_misses": sum(1 for d in delays if d.get("missed")),
           "skipped_updates": sum(1 for d in delays if d.get("action") == "skip")}
    if tau.size:
        out["compute_delay_ms.median"] = float(np.median(tau) * 1e3)
        out["compute_delay_ms.p95"] = float(np.percentile(tau, 95) * 1e3)
        out["compute_delay_ms.max"] = float(tau.max() * 1e3)
    return out


def monitor_metrics(log: RunLog) -> dict:
    """``monitors.<name>.violations`` / ``.worst_ratio`` from the ``/monitor/<name>`` topics
    (bound 0, the excursions: a violation is any ratio > 0)."""
    from rampc_cli.guarantees.monitors import TOL

    out = {}
    for topic in log.topics():
        if topic.startswith("/monitor/"):
            msgs = log.messages[topic]
            r = np.array([m["ratio"] for m in msgs], float)
            b = np.array([m["bound"] for m in msgs], float)
            broken = np.where(b > 0, r > 1 + TOL, r > TOL)
            name = topic.split("/", 2)[2]
            out[f"monitors.{name}.violations"] = int(broken.sum())
            out[f"monitors.{name}.worst_ratio"] = float(r.max()) if r.size else 0.0
    return out
