"""Delay compensation, on every MPC controller: ``delay_compensation: none | predict``.

With a computation delay (``backend.compute_delay``, :mod:`rampc_cli.backends.delay`) the
input computed from ``y(t_k)`` acts only from ``t_k + τ_k``; until then the plant holds the
input *in flight* (the previous update's). ``predict`` — the usual remedy ("simulate where
the system will be after the solve time and solve from there") — integrates the nominal
model ``ẋ = f(x, u)`` over ``[t_k, t_k + τ̂]`` from ``y(t_k)`` with the input in flight and
hands the controller the predicted state ``x̂(t_k + τ̂)`` instead of ``y(t_k)``:

- ``τ̂`` is ``delay_estimate`` when given. Left out, the scenario fills it with the delay
  the backend declares (``fixed``: ``tau``; ``distribution``: its median, the mean for
  ``uniform``); with nothing declared (``measured``) it is the controller's own last
  ``/controller/solve_time`` (0 before the first update);
- the model: exact for a linear plant (``x̂ = e^{Aτ̂} y + ∫₀^τ̂ e^{As} ds B u``, one matrix
  exponential of ``[[A, B], [0, 0]] τ̂``), RK4 with steps of at most 5 ms otherwise;
- ``Δ`` and the noise are not predicted (the nominal model): under a disturbance the
  predicted state is off by up to ``∫ ‖Δ‖`` over ``τ̂`` (a heuristic, no guarantee);
- the input in flight is the controller's own previous input (saturated to ``U``), as if it
  had been applied: a dropped late input (``deadline: hold``) is not known to it;
- a controller that re-plans less often than it samples (``ampc``: estimator every ``T_s``,
  re-plan every ``δ``) has a ``start_state`` hook: only its re-plans solve from ``x̂``, its
  estimator keeps the measurement ``y``. Its estimate ``σ̂`` is not added to the prediction:
  under a delay the estimator, which assumes its own input acted from ``t_k``, folds the
  actuation mismatch ``B(u_{k−1} − u_k)`` over ``[t_k, t_k + τ]`` into ``σ̂`` (measured:
  adding it raised the cost of aircraft_ampc at τ = 0.5 δ from 7.43 to 7.67).

A self-triggered controller (``lampc``, ``self_triggered = True``) plans its first interval
``Δt_0*`` from ``x̂(t_k + τ̂)``, i.e. from the instant its input acts: the next sample is then
``t_k + τ̂ + Δt_0*`` (the next measurement cannot come before the input is applied, and the
input is held for the whole LAM step it was planned for), instead of ``t_k + Δt_0*``, where
the input would act for only ``Δt_0* − τ`` and a ``τ ≥ Δt_0*`` would miss its deadline.

Logged per update: ``/controller/delay_compensation`` {``tau_hat`` (s), ``x_hat`` (n), the
state the controller solved from}. The wrapped controller keeps its own clock (``t_k``).
"""

from __future__ import annotations

import math
from collections import ChainMap
from typing import Literal

import numpy as np
from pydantic import Field, NonNegativeFloat

from rampc_cli.config.base import Strict
from rampc_cli.interfaces import Command

RK4_STEP = 0.005  # s: the largest RK4 step of the prediction on a nonlinear plant


class DelayCompensation(Strict):
    """The two fields every MPC config has (a mixin of the controller configs)."""

    delay_compensation: Literal["none", "predict"] = Field(
        default="none", description="none | predict: solve from the state predicted at t_k + τ̂ "
                                    "with the input in flight (rampc_cli.controllers.compensation)")
    delay_estimate: NonNegativeFloat | None = Field(
        default=None, description="τ̂, s, for predict; left out: the backend's declared delay, "
                                  "else the last measured solve time")

    def compensated(self, controller, plant):
        """``controller`` as it is (``none``), or wrapped to solve from the predicted state."""
        if self.delay_compensation == "none":
            return controller
        return PredictedStart(controller, plant, self.delay_estimate)


class PredictedStart:
    """A controller that solves from ``x̂(t_k + τ̂)`` (a Controller, rampc_cli.interfaces)."""

    def __init__(self, inner, plant, tau_hat: float | None):
        self.inner, self.plant, self.tau_declared = inner, plant, tau_hat
        self.U = plant.U
        self._flow_cache: dict[float, tuple[np.ndarray, np.ndarray]] = {}
        self.reset()

    def reset(self, seed: int | None = None) -> None:
        self.inner.reset(seed)
        self.u_flight = self.U.clip(np.zeros(self.plant.m))  # the actuator before the first input
        self.tau_measured = 0.0

    def predict(self, x, u, tau: float, d=None) -> np.ndarray:
        """``x(τ)`` of ``ẋ = f(x, u) + d`` from ``x`` with ``u`` and ``d`` held (``d``: a
        controller's disturbance estimate, 0 when None; exact when linear)."""
        x = np.asarray(x, float)
        if tau <= 0:
            return x.copy()
        n, m = self.plant.n, self.plant.m
        d = np.zeros(n) if d is None else np.asarray(d, float).reshape(n)
        if self.plant.is_linear:
            flow = self._flow_cache.get(tau)
            if flow is None:
                from scipy.linalg import expm

                M = np.zeros((2 * n + m, 2 * n + m))  # [x; u; d]' = [A x + B u + d; 0; 0]
                M[:n, :n], M[:n, n:n + m], M[:n, n + m:] = self.plant.A, self.plant.B, np.eye(n)
                E = expm(M * tau)
                flow = self._flow_cache.setdefault(tau, (E[:n, :n], E[:n, n:n + m], E[:n, n + m:]))
            return flow[0] @ x + flow[1] @ u + flow[2] @ d
        f = self.plant.f_numpy
        steps = max(1, math.ceil(tau / RK4_STEP))
        h = tau / steps
        for _ in range(steps):
            k1 = f(x, u) + d
            k2 = f(x + 0.5 * h * k1, u) + d
            k3 = f(x + 0.5 * h * k2, u) + d
            k4 = f(x + h * k3, u) + d
            x = x + h / 6.0 * (k1 + 2 * k2 + 2 * k3 + k4)
        return np.asarray(x, float).reshape(-1)

    def step(self, t: float, y) -> Command:
        tau = self.tau_declared if self.tau_declared is not None else self.tau_measured
        predicted = []
        if getattr(self.inner, "start_state", False) is not False:  # predicts at its re-plans only
            def start(y_k):
                predicted.append(self.predict(y_k, self.u_flight, tau))
                return predicted[-1]

            self.inner.start_state = start
            cmd = self.inner.step(t, y)
        else:
            predicted.append(self.predict(y, self.u_flight, tau))
            cmd = self.inner.step(t, predicted[-1])
        self.u_flight = self.U.clip(np.asarray(cmd.u, float))
        if self.tau_declared is None:
            st = cmd.info.get("/controller/solve_time")
            if isinstance(st, dict) and st.get("solve_time") is not None:
                self.tau_measured = float(st["solve_time"])
        if not predicted:
            return cmd
        t_next = cmd.t_next
        if getattr(self.inner, "self_triggered", False):  # its interval starts when u acts
            t_next = cmd.t_next + tau
        extra = {"/controller/delay_compensation": {"tau_hat": float(tau), "x_hat": predicted[-1]}}
        return Command(cmd.u, t_next, ChainMap(extra, cmd.info), cmd.events)

    def __getattr__(self, name):  # the wrapped controller's own (its monitors read them)
        if name == "inner":
            raise AttributeError(name)
        return getattr(self.inner, name)
