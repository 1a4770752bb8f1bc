"""Run-time monitors: the bounds the theory promises, checked against what the backend knows.

A backend config declares what it knows (``knows`` class attribute): ``truth`` (``sim``,
``pincherx_sim``: the dense true trajectory ``segment``, its true rate ``segment_xdot``,
``Δ``, the applied input — the plant actually simulated, servo dynamics and quantisation
included) or ``measurement`` (``dynamixel``: only ``y``, the applied input and a noise radius
:func:`noise_radius`); without the attribute nothing is monitored. A monitor declares what
it needs the same way (``knows``: ``truth``, the default; ``measurement``; ``any``) and runs
only where the backend knows that: no monitor claims to know ``Δ`` on hardware.

Per update each monitor gives ``/monitor/<name>`` ``{value, bound, ratio}`` (``ratio =
value/bound``; a broken bound is ``ratio > 1``, a ``warning`` event, and counts in
``metrics.json`` as ``monitors.<name>.violations``, ``.worst_ratio``,
:mod:`rampc_cli.analysis.metrics`; the first one is the run's ``broken``, :func:`first_broken`).
With the truth every run has ``state_excursion`` (the largest ``x(t)`` outside ``X`` on the
dense truth; ``bound`` 0, so ``ratio`` is the excursion itself and > 0 is a violation); every
monitored run has ``input_excursion`` (the applied input outside ``U``); the controller's
:class:`~rampc_cli.guarantees.check.Theory` adds its own (``omega`` here, for the families
whose Ω = B(θ) comes from an ``uncertainty`` block; the others in their family's module).

A monitor is an object with ``update(t, t_next, cmd, before, after, emit)``: ``before`` the
backend's info at ``t`` (``x``, ``delta``; ``y`` the measurement), ``after`` its info at
``t_next`` (``segment``, ``segment_xdot``, ``delta``, ``u_applied``, ``y``); it calls
``emit(name, value, bound)`` once per bound it checks. Each run's last status line is
:func:`run_verdict`.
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


def backend_knows(scn) -> str | None:
    """What the scenario's backend knows: ``truth``, ``measurement`` or None (its config's
    ``knows``; a loop of stand-ins without a backend config: None)."""
    return getattr(type(getattr(scn, "backend", None)), "knows", None)


def noise_radius(scn, plant, norm: str = "2") -> float:
    """A bound ω̄ on ``‖y − x‖`` (``norm``: ``2`` or ``inf``; a 2-norm bound serves both):
    the scenario noise's (``uniform_ball``: its radius; ``gaussian``: its ``clip``, else
    ``inf``; ``none``: 0) plus what the backend adds (its config's
    ``measurement_radius(plant)``, e.g. encoder quantisation)."""
    noise = getattr(scn, "noise", None)
    kind = getattr(noise, "type", "none")
    r = {"none": 0.0, "uniform_ball": getattr(noise, "radius", None),
         "gaussian": getattr(noise, "clip", None)}.get(kind)
    r = math.inf if r is None else float(r)
    own = getattr(getattr(scn, "backend", None), "measurement_radius", None)
    return r + (float(own(plant)) if callable(own) else 0.0)


class StateExcursion:
    """``state_excursion``: the dense truth outside ``X``."""

    def __init__(self, plant):
        self.X = plant.X

    def update(self, t, t_next, cmd, before, after, emit) -> None:
        xs = np.atleast_2d(np.asarray(after["segment"][1], float))
        emit("state_excursion", float(np.max(self.X.violation(xs))), 0.0)


class InputExcursion:
    """``input_excursion``: the applied input outside ``U`` (known on every backend)."""

    knows = "any"

    def __init__(self, plant):
        self.U = plant.U

    def update(self, t, t_next, cmd, before, after, emit) -> None:
        emit("input_excursion", float(np.max(self.U.violation(after["u_applied"]))), 0.0)


class Omega:
    """``omega`` (2.6): ``‖Δ(t, x(t))‖ ≤ θ`` at both ends of every step."""

    def __init__(self, theta: float):
        self.theta = theta

    def update(self, t, t_next, cmd, before, after, emit) -> None:
        if math.isfinite(self.theta):
            d0, d1 = np.asarray(before["delta"], float), np.asarray(after["delta"], float)
            emit("omega", max(np.linalg.norm(d0), np.linalg.norm(d1)), self.theta)


class Monitors:
    """The monitors of one run; :meth:`update` is called once per loop step. ``knows``: what
    the backend knows (``None``: no monitors, ``active`` False)."""

    def __init__(self, scn, plant, controller):
        """Inactive without a backend that declares ``knows`` (a loop driven by stand-ins,
        without a scenario's plant, controller or backend config, is never monitored)."""
        from rampc_cli.guarantees.check import theory_of

        self.knows = backend_knows(scn) if plant is not None else None
        self.active = self.knows is not None
        self.events: dict[str, int] = {}
        self.items: list = []
        if self.active:
            theory = theory_of(scn.controller)
            items = [StateExcursion(plant), InputExcursion(plant),
                     *(theory.monitors(scn, plant, controller) if theory else [])]
            self.items = [m for m in items if getattr(m, "knows", "truth") in (self.knows, "any")]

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

    def update(self, t: float, t_next: float, cmd, before: dict, after: dict,
               y_before=None, y_after=None) -> list[tuple[str, dict]]:
        """``[(topic, message)]`` for the step ``[t, t_next]`` (``y_before``, ``y_after``:
        the measurements at its ends, for the monitors that need them)."""
        out: list[tuple[str, dict]] = []
        if not self.items:
            return out
        if y_after is not None:
            before, after = {**before, "y": y_before}, {**after, "y": y_after}

        def emit(name, value, bound):
            self._out(name, value, bound, t, out)

        for m in self.items:
            m.update(t, t_next, cmd, before, after, emit)
        return out


def first_broken(log) -> dict | None:
    """The run's ``broken``: the first ``/monitor/<name>`` message over its bound in the
    record ``log`` (:class:`rampc_cli.record.mcap_read.RunLog`), as ``{t, monitor, ratio}``
    (``t`` the start of the step it broke in; ties: the monitor first by name), or None."""
    best = None
    times = log.times
    for topic in sorted(log.topics()):
        if not topic.startswith("/monitor/"):
            continue
        msgs = log.messages[topic]
        r = np.array([m["ratio"] for m in msgs], float)
        b = np.array([m["bound"] for m in msgs], float)
        hit = np.flatnonzero(np.where(b > 0, r > 1 + TOL, r > TOL))
        if hit.size:
            ts = np.asarray(times[topic], float)[hit]
            j = int(np.argmin(ts))
            if best is None or ts[j] < best["t"]:
                best = {"t": float(ts[j]), "monitor": topic.split("/", 2)[2], "ratio": float(r[hit[j]])}
    return best


def run_verdict(check: dict | None, monitored: str | None, broken: dict | None) -> str:
    """A run's verdict line, exactly one of ``broken at t = … s by <monitor>`` (the first
    broken bound, whatever the check said), ``guaranteed (monitors held)`` (the check says
    guaranteed and the run was monitored) or ``heuristic: …`` (the check's reason, or ``no
    monitors on this backend``)."""
    if broken:
        return (f"broken at t = {broken['t']:.4g} s by {broken['monitor']} "
                f"(ratio {broken['ratio']:.3g})")
    verdict = str((check or {}).get("verdict") or "heuristic: no check recorded")
    if not monitored:
        if (check or {}).get("guaranteed"):
            return "heuristic: no monitors on this backend (the check says guaranteed)"
        return f"{verdict}; no monitors on this backend"
    if (check or {}).get("guaranteed"):
        return "guaranteed (monitors held)"
    return verdict if verdict.startswith("heuristic") else f"heuristic: {verdict}"
