"""Run-time monitors: the bounds the theory promises, checked against the simulated truth.

Only on the ``sim`` backend (where ``Δ`` and the dense true trajectory are the truth). Per
update each monitor gives ``/monitor/<name>`` ``{value, bound, ratio}`` (``ratio =
value/bound``; a broken bound is ``ratio > 1``, a ``warning`` event, and counts in
``metrics.json`` as ``monitors.<name>.violations``, ``.worst_ratio``,
:mod:`rampc_cli.analysis.metrics`):

- ``estimation_error`` (``ampc``, Ch. 2 Lemma 1): ``‖Δ(t, x(t)) − σ̂(t)‖ ≤ γ(T_s)`` at both
  ends of every hold interval after the first sample (σ̂ is held on ``[t, t + T_s)``);
- ``w_set`` (``ampc``, ``minmax``, Ch. 2 Lemma 2): ``Δ(t, x(t))`` in the outer ball of
  ``W_k(t)`` of every plan whose horizon covers ``t`` (``/controller/uncertainty``);
  ``value`` is ``‖Δ − centre‖``, ``bound`` the radius (the worst plan);
- ``omega`` (``ampc``, ``minmax``, ``tube``, ``multistage``, (2.6)): ``‖Δ(t, x(t))‖ ≤ θ``;
- ``sigma_error`` (``eampc``, Ch. 4 Lemma 1 (4.13)): ``‖f(x(t)) − σ_k‖ ≤ φ(t − t_k)`` on the
  dense truth over ``[t_k, t_{k+1}]`` (``f`` the drift; a scenario Δ is not part of it);
- ``model_mismatch`` (``eampc``, Ch. 4 Lemma 2 (4.16)): ``‖x(t) − z_k(t)‖ ≤ Tφ(T)`` with
  ``z_k(t) = x(t_k) + (t − t_k)(σ_k + B u_k)`` on the dense truth;
- ``state_excursion`` (every controller): the largest ``x(t)`` outside ``X`` on the dense
  truth (``bound`` 0: ``ratio`` is the excursion itself, > 0 is a violation);
  ``input_excursion``: the applied input outside ``U``.

Norms: EAMPC's ``norm``, else Euclidean (the constants' norms).
"""

from __future__ import annotations

import math

import numpy as np

TOL = 1e-9  # relative slack before a bound counts as broken (float round-off)
MAX_EVENTS = 5  # warning events per monitor; further violations are counted only


def _ratio(value: float, bound: float) -> float:
    if bound > 0:
        return value / bound
    return value if value > 0 else 0.0


class Monitor:
    """The monitors of one run; :meth:`update` is called once per loop step."""

    def __init__(self, scn, plant, controller):
        """Inactive unless the backend is ``sim`` (a loop driven by stand-ins, without a
        scenario's plant, controller or backend config, is never monitored)."""
        self.plant, self.ctrl, self.cfg = plant, controller, getattr(scn, "controller", None)
        self.kind = getattr(self.cfg, "type", None)
        self.active = plant is not None and getattr(getattr(scn, "backend", None), "type", None) == "sim"
        self.events: dict[str, int] = {}
        self.plans: list[tuple[np.ndarray, np.ndarray, np.ndarray]] = []
        self.theta = self.gamma = math.nan
        self.T_s = 0.0
        self.sigma = None
        if self.active and self.kind in ("ampc", "minmax", "tube", "multistage"):
            from rampc_cli.controllers.uncertainty import Bounds

            u = self.cfg.uncertainty
            b = Bounds.compute(u.constants(), u.plant_constants(plant),
                               getattr(self.cfg, "a", math.nan), getattr(self.cfg, "T_s", math.nan))
            self.theta, self.gamma, self.T_s = b.theta, b.gamma, getattr(self.cfg, "T_s", 0.0)
        if self.active and self.kind == "eampc":
            from rampc_cli.guarantees import eampc_constants

            self.ord = np.inf if self.cfg.norm == "inf" else 2
            self.phi = eampc_constants(self.cfg, plant)["phi"]
            self.T, self.Bu = self.cfg.T, np.asarray(plant.input_matrix, float)
        self.ord = getattr(self, "ord", 2)

    def _out(self, name, value, bound, t, out) -> None:
        ratio = _ratio(float(value), float(bound))
        out.append((f"/monitor/{name}", {"value": float(value), "bound": float(bound), "ratio": ratio}))
        if ratio > 1 + TOL if bound > 0 else ratio > TOL:
            n = self.events.get(name, 0) + 1
            self.events[name] = n
            if n <= MAX_EVENTS:
                more = " (later violations are counted in metrics.json only)" if n == MAX_EVENTS else ""
                out.append(("/controller/event", {
                    "level": "warning",
                    "message": f"t={t:.3f}s: monitor {name}: {value:.4g} > bound {bound:.4g} "
                               f"(ratio {ratio:.3g}){more}"}))

    def update(self, t: float, t_next: float, cmd, before: dict, after: dict) -> list[tuple[str, dict]]:
        """``[(topic, message)]`` for the step ``[t, t_next]``: ``before`` the truth at ``t``
        (``x``, ``delta``), ``after`` the backend's info at ``t_next`` (``segment``, ``delta``,
        ``u_applied``)."""
        out: list[tuple[str, dict]] = []
        if not self.active:
            return out
        ts, xs = after["segment"]
        xs = np.atleast_2d(np.asarray(xs, float))
        self._out("state_excursion", float(np.max(self.plant.X.violation(xs))), 0.0, t, out)
        self._out("input_excursion", float(np.max(self.plant.U.violation(after["u_applied"]))), 0.0, t, out)
        d0, d1 = np.asarray(before["delta"], float), np.asarray(after["delta"], float)
        if math.isfinite(self.theta):
            self._out("omega", max(np.linalg.norm(d0), np.linalg.norm(d1)), self.theta, t, out)
        info = cmd.info
        if "/estimator/sigma_hat" in info and t >= self.T_s - 1e-12 and math.isfinite(self.gamma):
            s = np.asarray(info["/estimator/sigma_hat"]["sigma_hat"], float)
            err = max(np.linalg.norm(d0 - s), np.linalg.norm(d1 - s))
            self._out("estimation_error", err, self.gamma, t, out)
        if "/controller/uncertainty" in info:
            u = info["/controller/uncertainty"]
            self.plans.append((np.asarray(u["t"], float), np.asarray(u["centre"], float),
                               np.asarray(u["radius"], float)))
        if self.plans:
            self.plans = [p for p in self.plans if p[0][-1] > t]
            worst = None
            for grid, centres, radii in self.plans:
                i = int(np.searchsorted(grid, t, side="right")) - 1
                if 0 <= i < len(radii):
                    dist = float(np.linalg.norm(d0 - centres[i]))
                    if worst is None or _ratio(dist, radii[i]) > _ratio(*worst):
                        worst = (dist, float(radii[i]))
            if worst is not None:
                self._out("w_set", worst[0], worst[1], t, out)
        if self.kind == "eampc" and "/estimator/sigma" in info:
            sigma = np.asarray(info["/estimator/sigma"]["sigma"], float)
            ts = np.asarray(ts, float)
            tau = ts - ts[0]
            F = np.array([self.plant.drift_numpy(x) for x in xs])
            err = np.linalg.norm(F - sigma, self.ord, axis=1)
            bound = np.array([self.phi(v) for v in tau])
            j = int(np.argmax(err / bound))
            self._out("sigma_error", float(err[j]), float(bound[j]), t, out)
            u = np.asarray(after["u_applied"], float)
            z = xs[0] + tau[:, None] * (sigma + self.Bu @ u)[None, :]
            mis = float(np.max(np.linalg.norm(xs - z, self.ord, axis=1)))
            self._out("model_mismatch", mis, self.T * self.phi(self.T), t, out)
        return out


def guarantee_note(metrics: dict, check: dict | None) -> str | None:
    """The line a run prints when a controller that claims a guarantee broke a monitored
    bound (None otherwise)."""
    broken = sorted({k.split(".")[1] for k, v in metrics.items()
                     if k.startswith("monitors.") and k.endswith(".violations") and v})
    if not broken:
        return None
    claim = "its controller claims a guarantee (rampc check) and" if (check or {}).get("guaranteed") \
        else "(no guarantee claimed: heuristic)"
    counts = ", ".join(f"{b} ×{metrics[f'monitors.{b}.violations']}" for b in broken)
    return f"monitors: {claim} broke a monitored bound: {counts}" if "claims" in claim \
        else f"monitors: bounds broken {claim}: {counts}"
