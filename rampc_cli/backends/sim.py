"""Backend ``sim``: the true plant ``ẋ = f(x, u) + Δ(t, x)`` under zero-order hold.

Gymnasium's shape: ``reset(seed) -> (y, info)``, ``advance(u, until) -> (y, info)``,
``close()``. Each held interval is integrated by SciPy's adaptive ``solve_ivp`` (method
and tolerances from the scenario) from the exact state at its start, so the truth is
independent of the controllers' own discretisation; ``method: exact`` gives a linear plant
under an exosystem disturbance its closed-form solution instead (:mod:`rampc_cli.backends.exact`). The truth (``x``, ``Δ``, the dense
trajectory over the interval and the true rate ``segment_xdot = f(x, u) + Δ(t, x)`` on it) is only in ``info``, for logging; ``y`` is what a sensor
would give (noise is added by :class:`rampc_cli.backends.noisy.NoisyBackend`).

Inputs outside ``U`` are saturated (an actuator cannot exceed its limit) and reported.
Failure is detected, not hoped for: a non-finite input, a state beyond
``divergence_limit`` or an integration that needs more than ``max_rhs_evaluations``
right-hand sides raise (the run ends ``failed`` with the reason); a stop request
(SIGINT/SIGTERM, :meth:`SimBackend.set_stop`) is honoured inside an integration.
"""

from __future__ import annotations

from typing import ClassVar, Literal

import numpy as np
from pydantic import Field, FiniteFloat, PositiveFloat, PositiveInt

from rampc_cli.backends.delay import COMPUTE_DELAY_FIELD, ComputeDelay
from rampc_cli.backends.disturbances import Zero
from rampc_cli.config.base import Strict
from rampc_cli.plants.base import Plant, saturate


class SimConfig(Strict):
    """Simulated plant: adaptive ODE integration of f + Δ under zero-order hold."""

    type: Literal["sim"] = "sim"
    knows: ClassVar[str] = "truth"  # rampc_cli.guarantees.monitors: the monitors see the truth
    model_mismatch: ClassVar[str] = ""  # the plant integrated is the controller's model (+ Δ)
    method: Literal["RK45", "DOP853", "LSODA", "Radau", "BDF", "exact"] = Field(
        default="DOP853", description="scipy.integrate.solve_ivp method, or exact: the matrix "
        "exponential of a linear plant under a none/sinusoid/multisine/affine_state disturbance "
        "(no truncation error; rtol/atol unused)")
    rtol: PositiveFloat = Field(default=1e-8, description="relative tolerance")
    atol: PositiveFloat = Field(default=1e-10, description="absolute tolerance")
    dense_points: PositiveInt = Field(
        default=11, description="samples of the true trajectory logged per held interval (≥ 2)")
    divergence_limit: FiniteFloat = Field(
        default=1e6, gt=0, description="a state component beyond ±this ends the run failed (diverged)")
    max_rhs_evaluations: PositiveInt = Field(
        default=1_000_000, le=100_000_000,
        description="right-hand-side evaluations allowed per held interval (bounds a stiff or "
                    "non-finite integration)")
    compute_delay: ComputeDelay = COMPUTE_DELAY_FIELD

    def build(self, plant: Plant, disturbance, x0):
        return self.compute_delay.wrap(SimBackend(self, plant, disturbance, x0), plant)

    def truth_problems(self, plant_cfg, disturbance) -> list[str]:
        """Whether ``method`` can integrate this plant under this disturbance."""
        if self.method != "exact":
            return []
        from rampc_cli.backends.exact import exact_problems

        return [f"[method] {p}" for p in exact_problems(plant_cfg, disturbance)]


class SimBackend:
    """The true plant integrated under zero-order hold (a Backend, rampc_cli.interfaces)."""

    def __init__(self, cfg: SimConfig, plant: Plant, disturbance, x0):
        self.cfg, self.plant, self.delta = cfg, plant, disturbance
        self.x0 = np.asarray(x0, float)
        self._f = self._held(plant)
        self._exact = None
        if cfg.method == "exact":
            from rampc_cli.backends.exact import ExactHold, exosystem

            exo = exosystem(disturbance, plant.n, plant.n)
            if not plant.is_linear or exo is None:  # validation refuses it first (truth_problems)
                raise ValueError("backend.method exact needs a linear plant and an exosystem disturbance")
            self._exact = ExactHold(plant.A, plant.B, exo)
        self.t, self.x = 0.0, self.x0.copy()
        self._stop = lambda: False

    @staticmethod
    def _held(plant):
        """``held(u) -> (x -> f(x, u))``: ``f`` under one held input, with ``B u`` made once
        per interval where ``f`` is linear or input-affine (half the cost of a right-hand
        side on a small plant; the same floating-point operations as ``A x + B u``)."""
        if plant.is_linear:
            A, B = plant.A, plant.B

            def held(u):
                Bu = B @ u
                return lambda x: A @ x + Bu
        elif getattr(plant, "drift_fast", None) is not None:  # ẋ = f(x) + Bu with a numpy f
            drift, B = plant.drift_fast, plant.input_matrix

            def held(u):
                Bu = B @ u
                return lambda x: drift(x) + Bu
        else:  # a CasADi call per right-hand side evaluation (~20 µs)
            f = plant.f_numpy

            def held(u):
                return lambda x: f(x, u)
        return held

    def set_stop(self, stop) -> None:
        """``stop() -> bool``: polled inside the integration (every 256 right-hand sides)."""
        self._stop = stop

    def reset(self, seed: int | None = None):
        """Back to ``x0`` at ``t = 0`` (no random source: the seed has nothing to reseed)."""
        self.t, self.x = 0.0, self.x0.copy()
        return self.x.copy(), {"x": self.x.copy(), "delta": self.delta(0.0, self.x)}

    def advance(self, u, until: float):
        if not np.all(np.isfinite(np.asarray(u, float))):
            raise RuntimeError(f"the controller gave a non-finite input u = {np.asarray(u).tolist()} "
                               f"at t = {self.t:.4g} s")
        u, events = saturate(self.plant.U, u, self.t)
        k = max(2, self.cfg.dense_points)
        if self._exact is not None:
            ts, ys = np.linspace(self.t, until, k), self._exact.segment(self.x, u, self.t, until, k)
        else:
            sol = self._integrate(u, until, k)
            if sol is None:
                return self._stopped(u, until, events)
            ts, ys = sol.t, sol.y
        return self._finish(u, until, events, ts, ys)

    def _integrate(self, u, until: float, k: int):
        """``solve_ivp`` over the held interval (``None``: stopped by a signal inside it)."""
        from scipy.integrate import solve_ivp  # on first use: not on the way to the first update

        f, delta = self._f(u), self.delta
        t_eval = np.linspace(self.t, until, k)
        budget, stop, evals = self.cfg.max_rhs_evaluations, self._stop, [0]

        def rhs(t, x):
            evals[0] += 1
            if not evals[0] & 255 and (stop() or evals[0] > budget):
                raise _Abort
            return f(x) + delta(t, x)

        try:
            sol = solve_ivp(rhs, (self.t, until), self.x, method=self.cfg.method, rtol=self.cfg.rtol,
                            atol=self.cfg.atol, t_eval=t_eval)
        except _Abort:
            if not stop():
                raise RuntimeError(
                    f"the integration on [{self.t:.4g}, {until:.4g}] s did not finish within "
                    f"{budget} right-hand-side evaluations (stiff or non-finite dynamics); raise "
                    "backend.max_rhs_evaluations or loosen backend.rtol/atol") from None
            return None
        if not sol.success:
            raise RuntimeError(f"simulation failed on [{self.t}, {until}]: {sol.message}")
        return sol

    def _finish(self, u, until: float, events: list, ts: np.ndarray, ys: np.ndarray):
        """The interval's checks (finite, within ``divergence_limit``) and its ``info``."""
        delta = self.delta
        if not np.all(np.isfinite(ys)):
            raise RuntimeError(f"the simulated state diverged (non-finite) on [{self.t:.4g}, {until:.4g}] s")
        worst = float(np.max(np.abs(ys)))
        if worst > self.cfg.divergence_limit:
            i = int(np.argmax(np.max(np.abs(ys), axis=1)))
            raise RuntimeError(f"the state diverged: |x{i + 1}| reached {worst:.3g} > "
                               f"backend.divergence_limit = {self.cfg.divergence_limit:g} on "
                               f"[{self.t:.4g}, {until:.4g}] s")
        self.t, self.x = float(until), ys[:, -1].copy()
        xs = np.ascontiguousarray(ys.T)
        info = {"x": self.x.copy(), "delta": delta(self.t, self.x), "u_applied": u,
                "segment": (ts, xs), "segment_xdot": self.rates(ts, xs, u), "events": events}
        return self.x.copy(), info

    def rates(self, ts, xs, u) -> np.ndarray:
        """The true ``ẋ = f(x, u) + Δ(t, x)`` at the segment's points (k, n); ``f`` in one
        call for all of them (the matrices, the numpy twin, or one CasADi call on the
        columns)."""
        p = self.plant
        if p.is_linear:
            F = xs @ np.asarray(p.A, float).T + np.asarray(p.B, float) @ u
        elif getattr(p, "drift_fast", None) is not None:
            F = np.array([p.drift_fast(x) for x in xs]) + p.input_matrix @ u
        else:
            F = np.asarray(p.f(xs.T, u), float).T.reshape(xs.shape)
        if isinstance(self.delta, Zero):
            return F
        return F + np.array([self.delta(t, x) for t, x in zip(ts, xs)])

    def _stopped(self, u, until: float, events: list):
        """A stop request inside the integration: the state stays at the interval's start
        (nothing past it is known); the loop then ends the run as interrupted."""
        events = [*events, ("warning", f"integration on [{self.t:.4g}, {until:.4g}] s stopped by a "
                                       "signal; the state is logged at its start")]
        seg = (np.array([self.t]), self.x[None, :].copy())
        info = {"x": self.x.copy(), "delta": self.delta(self.t, self.x), "u_applied": u,
                "segment": seg, "segment_xdot": self.rates(*seg, u), "events": events}
        return self.x.copy(), info

    def close(self) -> None:
        pass


class _Abort(Exception):
    """Raised from the right-hand side to leave ``solve_ivp`` (stop request or budget)."""
