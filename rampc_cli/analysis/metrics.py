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

import json
from dataclasses import dataclass, field
from functools import cached_property
from typing import Any

import numpy as np
from scipy.integrate import simpson

from rampc_cli.interfaces import SolvePath
from rampc_cli.record.mcap_read import RunLog
from rampc_cli.registry import catalogue, cost_from_dict

OK_PATHS = frozenset(p for p in SolvePath if p.solved)  # logged as strings: they compare equal
RELAXED_PATHS = frozenset({SolvePath.SOFT})  # the ℓ1-softened optimum: relaxed, not a fallback


def _plant(scn: dict):
    """The scenario's plant config and model (costs such as ‖f(x, u)‖·(…) need it); the
    model of the same config class and fields is built once per process (a sweep worker's
    points share it; building the aircraft takes as long as a tenth of its metrics)."""
    from rampc_cli.registry import plant_from_dict

    cfg = plant_from_dict(scn["plant"])
    key = (type(cfg), json.dumps(scn["plant"], sort_keys=True, default=repr))
    plant = _PLANTS.get(key)
    if plant is None:
        plant = cfg.build()
        if len(_PLANTS) >= 8:
            _PLANTS.pop(next(iter(_PLANTS)))
        _PLANTS[key] = plant
    return cfg, plant


_PLANTS: dict = {}  # (config class, config JSON) -> its built model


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


@dataclass
class Group:
    """The dense segments of one length ``L``: their positions ``idx`` among the record's,
    times ``t`` (k, L), states ``x`` (k, L, n), each stacked C-contiguous as
    :func:`_integrals` stacks them."""

    idx: list[int]
    t: np.ndarray
    x: np.ndarray


def compute_metrics(log: RunLog) -> dict:
    """Every metric of the run (the module docstring), family by family (:data:`METRICS`)."""
    record = Record.of(log)
    out: dict = {}
    for metric in METRICS:
        out.update(metric(record))
    return out


@dataclass
class Record:
    """What the metrics read, taken from the log once: the plant and the controller's cost,
    every ``/truth/segment`` (``segs``) and ``/plant/delay`` message; the intervals of
    constant input (``held``: the segments, or with a computation delay their pieces) with
    their inputs (``tu``, ``u``); of those with ≥ 2 samples the dense truth (``t``, ``x``,
    and ``u_held`` the input repeated per sample)."""

    log: RunLog
    scn: dict
    plant_cfg: Any
    plant: Any
    cost: Any  # the controller's cost config, None when it has none
    segs: list
    delays: list | None
    held: list
    tu: np.ndarray  # (K,) the start of each held interval
    u: np.ndarray  # (K, m) its input
    t: list[np.ndarray] = field(default_factory=list)
    x: list[np.ndarray] = field(default_factory=list)
    u_dense: list[np.ndarray] = field(default_factory=list)  # the input of each dense interval
    groups: list[Group] = field(default_factory=list)

    @classmethod
    def of(cls, log: RunLog) -> Record:
        scn = log.scenario
        cost_data = scn["controller"].get("cost")
        plant_cfg, plant = _plant(scn)
        segs, delays = log.messages.get("/truth/segment", []), log.messages.get("/plant/delay")
        tu, u = log.series("/plant/u", "u")
        held = segs
        if delays:  # a computation delay: u is piecewise constant
            held, u, tu = _delay_pieces(segs, delays)
        rec = cls(log, scn, plant_cfg, plant, cost_from_dict(cost_data) if cost_data is not None else None,
                  segs, delays, held, tu, u)
        dense = [(seg, uk) for seg, uk in zip(held, u) if len(seg["t"]) >= 2]
        by_len: dict[int, list[int]] = {}
        for i, (seg, _) in enumerate(dense):
            by_len.setdefault(len(seg["t"]), []).append(i)
        rec.t, rec.x = [None] * len(dense), [None] * len(dense)
        for idx in by_len.values():  # each length's segments converted at once (the same floats)
            ts = np.array([dense[i][0]["t"] for i in idx], float)
            try:
                xs = np.array([dense[i][0]["x"] for i in idx], float)
            except ValueError:  # ragged
                xs = None
            if xs is None or xs.ndim != 3:  # not k × L × n: one segment at a time, as given
                xs = [np.asarray(dense[i][0]["x"], float) for i in idx]
            else:
                rec.groups.append(Group(idx, ts, xs))
            for j, i in enumerate(idx):
                rec.t[i], rec.x[i] = ts[j], xs[j]
        if len(rec.groups) != len(by_len):
            rec.groups = []  # integrals then go segment by segment (:meth:`integral`)
        rec.u_dense = [uk for _, uk in dense]
        return rec

    @cached_property
    def u_held(self) -> np.ndarray:
        """The input at every dense sample (the samples of :attr:`X`), (Σ L, m)."""
        lens = [len(ts) for ts in self.t]
        return np.repeat(np.asarray(self.u_dense, float).reshape(len(lens), -1), lens, axis=0)

    @cached_property
    def X(self) -> np.ndarray:
        return np.concatenate(self.x)

    @cached_property
    def span(self) -> float:
        t_cat = np.concatenate(self.t)
        return t_cat[-1] - t_cat[0]

    def integral(self, values) -> float:
        """``Σ ∫ v dt`` over the held intervals (Simpson on each), ``values`` one array per interval."""
        return sum(float(v) for v in _integrals(values, self.t))

    def sample_integral(self, values) -> float:
        """:meth:`integral` of ``values`` given per sample of :attr:`X` (ΣL,), each length's
        segments taken out as one (k, L) block (the same numbers as split and stacked)."""
        values = np.asarray(values)
        starts = np.cumsum([0] + [len(ts) for ts in self.t])
        if not self.groups or values.ndim != 1:
            return self.integral(np.split(values, starts[1:-1]))
        out = np.empty(len(self.t))
        for g in self.groups:
            out[g.idx] = simpson(values[starts[g.idx][:, None] + np.arange(g.t.shape[1])], x=g.t, axis=-1)
        return sum(float(v) for v in out)

    def state_integral(self, f) -> float:
        """:meth:`integral` of ``f(x)`` (elementwise in the samples: ``x`` (…, L, n) gives
        (…, L)), computed on each length's stacked states at once (the same numbers)."""
        if not self.groups:
            return self.integral([f(xs) for xs in self.x])
        out = np.empty(len(self.t))
        for g in self.groups:
            out[g.idx] = simpson(np.ascontiguousarray(f(g.x)), x=g.t, axis=-1)
        return sum(float(v) for v in out)

    @cached_property
    def state_names(self) -> list[str]:
        return self._names("/truth/x", "x", self.X.shape[1])

    @cached_property
    def input_names(self) -> list[str]:
        return self._names("/plant/u", "u", self.u.shape[1])

    def _names(self, topic: str, key: str, count: int) -> list[str]:
        """The names the record's metadata gives the signal, else ``x1, x2, …`` / ``u1, …``."""
        return self.log.signals.get(topic, {}).get(key, {}).get("names") or [
            f"{key}{i + 1}" for i in range(count)]


def duration(r: Record) -> dict:
    # the simulated time run (to 1 ns: a full run of 10 s ends at 9.99999999999998 in floats)
    return {"duration": round(float(r.segs[-1]["t"][-1]), 9) if r.segs else 0.0}


def total_costs(r: Record) -> dict:
    """``total_cost`` (the controller's stage cost) and ``total_cost.<type>`` (the plant's yardsticks)."""
    common = {k: catalogue("costs")[k]() for k in getattr(r.plant_cfg, "comparison_costs", ())}
    costs = ({"total_cost": r.cost} if r.cost is not None else {}) | {
        f"total_cost.{k}": c for k, c in common.items()}
    if not r.t:
        return dict.fromkeys(costs, 0.0)
    # every segment's stage cost in one call, integrated per segment
    return {key: r.sample_integral(cost.stage_numpy(r.X, r.u_held, r.plant)) for key, cost in costs.items()}


def state_rms(r: Record) -> dict:
    """``rms.<state>``: the time-RMS of each true state over the dense truth."""
    if not r.x:
        return {}
    return {f"rms.{name}": float(np.sqrt(r.state_integral(lambda x, i=i: x[..., i] ** 2) / r.span))
            if r.span > 0 else 0.0 for i, name in enumerate(r.state_names)}


def tracking_rms(r: Record) -> dict:
    """``rms_tracking.<state>``: the time-RMS of ``x_i − x_ref,i`` for each state the cost weights."""
    x_ref = getattr(r.cost, "x_ref", None)  # a quadratic cost's reference
    if not r.x or x_ref is None or not r.span > 0:
        return {}
    names = r.state_names
    Q = np.atleast_2d(np.asarray(r.cost.Q, float))
    q = np.diag(Q) if Q.shape[0] == Q.shape[1] == len(names) else Q.reshape(-1)
    return {f"rms_tracking.{name}": float(np.sqrt(r.state_integral(lambda x, i=i: (x[..., i] - x_ref[i]) ** 2)
                                                  / r.span)) for i, name in enumerate(names) if q[i] != 0}


def final_state_norm(r: Record) -> dict:
    return {"final_state_norm": float(np.linalg.norm(r.X[-1]))} if r.x else {}


def state_violations(r: Record) -> dict:
    """``max_violation.<state>``: how far the dense truth left the plant's box ``X``."""
    if not r.x:
        return {}
    return {f"max_violation.{name}": float(v)
            for name, v in zip(r.state_names, r.plant.X.violation_per_coordinate(r.X).max(axis=0))}


def input_rms(r: Record) -> dict:
    """``rms.<input>``: each input held until the next (or the run's end)."""
    if not r.u.size:
        return {}
    t_end = float(r.held[-1]["t"][-1]) if r.held else float(r.scn.get("duration", r.tu[-1]))
    dt = np.diff(np.append(r.tu, t_end))
    span = dt.sum()
    return {f"rms.{name}": float(np.sqrt(np.sum(r.u[:, i] ** 2 * dt) / span)) if span > 0 else 0.0
            for i, name in enumerate(r.input_names)}


def input_violations(r: Record) -> dict:
    """``max_violation.<input>``: how far the applied inputs left the plant's box ``U``."""
    if not r.u.size:
        return {}
    return {f"max_violation.{name}": float(v)
            for name, v in zip(r.input_names, r.plant.U.violation_per_coordinate(r.u).max(axis=0))}


def solve_times(r: Record) -> dict:
    """``solve_time_ms.median`` / ``.p95`` / ``.max`` and ``solve_time_s.total``."""
    _, st = r.log.series("/controller/solve_time", "solve_time")
    if not st.size:
        return {}
    return {"solve_time_ms.median": float(np.median(st) * 1e3),
            "solve_time_ms.p95": float(np.percentile(st, 95) * 1e3),
            "solve_time_ms.max": float(st.max() * 1e3), "solve_time_s.total": float(st.sum())}


def compute_delays(r: Record) -> dict:
    return delay_metrics(r.delays) if r.delays else {}


def paths(r: Record) -> dict:
    """``updates``, ``fallbacks`` (``u`` not from a successful solve) and ``relaxed``."""
    used = r.log.field("/controller/status", "path")
    return {"updates": len(used), "fallbacks": sum(1 for p in used if p not in OK_PATHS | RELAXED_PATHS),
            "relaxed": sum(1 for p in used if p in RELAXED_PATHS)}


def explicit_share(r: Record) -> dict:
    """For an explicit law (EAMPC): ``explicit_share`` of the updates and ``grown_regions``."""
    used = r.log.field("/controller/status", "path")
    if "explicit" not in used and "/controller/region" not in r.log.messages:
        return {}
    return {"explicit_share": used.count("explicit") / len(used) if used else 0.0,
            "grown_regions": sum(1 for m in r.log.messages.get("/controller/status", [])
                                 if m.get("region") == "grown")}


def monitors(r: Record) -> dict:
    return monitor_metrics(r.log)


METRICS = (duration, total_costs, state_rms, tracking_rms, final_state_norm, state_violations,
           input_rms, input_violations, solve_times, compute_delays, paths, explicit_share, monitors)
"""The metric families, in the order their keys appear in ``metrics.json``."""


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
