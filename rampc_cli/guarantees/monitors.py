"""Run-time monitors: the bounds the theory promises, checked against the simulated truth.

Only on the ``sim`` backend (where ``Δ`` and the dense true trajectory are the truth). Per
update each monitor gives ``/monitor/<name>`` ``{value, bound, ratio}`` (``ratio =
value/bound``; a broken bound is ``ratio > 1``, a ``warning`` event, and counts in
``metrics.json`` as ``monitors.<name>.violations``, ``.worst_ratio``,
:mod:`rampc_cli.analysis.metrics`). Every run has ``state_excursion`` (the largest ``x(t)``
outside ``X`` on the dense truth; ``bound`` 0, so ``ratio`` is the excursion itself and > 0 is
a violation) and ``input_excursion`` (the applied input outside ``U``); the controller's
:class:`~rampc_cli.guarantees.check.Theory` adds its own (``omega`` here, for the families
whose Ω = B(θ) comes from an ``uncertainty`` block; the others in their family's module).

A monitor is an object with ``update(t, t_next, cmd, before, after, emit)``: ``before`` the
truth at ``t`` (``x``, ``delta``), ``after`` the backend's info at ``t_next`` (``segment``,
``delta``, ``u_applied``); it calls ``emit(name, value, bound)`` once per bound it checks.
"""

from __future__ import annotations

import math

import numpy as np

TOL = 1e-9  # relative slack before a bound counts as broken (float round-off)
MAX_EVENTS = 5  # warning events per monitor; further violations are counted only


def ratio(value: float, bound: float) -> float:
    """``value / bound``; with ``bound`` 0 the value itself (0 when not positive)."""
    if bound > 0:
        return value / bound
    return value if value > 0 else 0.0


class Excursions:
    """``state_excursion`` and ``input_excursion``: the truth outside ``X`` and ``U``."""

    def __init__(self, plant):
        self.plant = plant

    def update(self, t, t_next, cmd, before, after, emit) -> None:
        xs = np.atleast_2d(np.asarray(after["segment"][1], float))
        emit("state_excursion", float(np.max(self.plant.X.violation(xs))), 0.0)
        emit("input_excursion", float(np.max(self.plant.U.violation(after["u_applied"]))), 0.0)


class Omega:
    """``omega`` (2.6): ``‖Δ(t, x(t))‖ ≤ θ`` at both ends of every step."""

    def __init__(self, theta: float):
        self.theta = theta

    def update(self, t, t_next, cmd, before, after, emit) -> None:
        if math.isfinite(self.theta):
            d0, d1 = np.asarray(before["delta"], float), np.asarray(after["delta"], float)
            emit("omega", max(np.linalg.norm(d0), np.linalg.norm(d1)), self.theta)


class Monitors:
    """The monitors of one run; :meth:`update` is called once per loop step."""

    def __init__(self, scn, plant, controller):
        """Inactive unless the backend is ``sim`` (a loop driven by stand-ins, without a
        scenario's plant, controller or backend config, is never monitored)."""
        from rampc_cli.guarantees.check import theory_of

        backend = getattr(getattr(scn, "backend", None), "type", None)
        self.active = plant is not None and backend == "sim"
        self.events: dict[str, int] = {}
        self.items: list = []
        if self.active:
            theory = theory_of(scn.controller)
            self.items = [Excursions(plant), *(theory.monitors(scn, plant, controller) if theory else [])]

    def _out(self, name, value, bound, t, out) -> None:
        r = ratio(float(value), float(bound))
        out.append((f"/monitor/{name}", {"value": float(value), "bound": float(bound), "ratio": r}))
        if r > 1 + TOL if bound > 0 else r > TOL:
            n = self.events.get(name, 0) + 1
            self.events[name] = n
            if n <= MAX_EVENTS:
                more = " (later violations are counted in metrics.json only)" if n == MAX_EVENTS else ""
                out.append(("/controller/event", {
                    "level": "warning",
                    "message": f"t={t:.3f}s: monitor {name}: {value:.4g} > bound {bound:.4g} "
                               f"(ratio {r:.3g}){more}"}))

    def update(self, t: float, t_next: float, cmd, before: dict, after: dict) -> list[tuple[str, dict]]:
        """``[(topic, message)]`` for the step ``[t, t_next]``."""
        out: list[tuple[str, dict]] = []

        def emit(name, value, bound):
            self._out(name, value, bound, t, out)

        for m in self.items:
            m.update(t, t_next, cmd, before, after, emit)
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
