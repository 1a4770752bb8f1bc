"""Piecewise-constant adaptive estimator of AMPC, (2.8)–(2.9) (Yang 2021 §2.2.1; docs/algorithms.md §2).

Continuous-time law::

    ż = −a x̃ + f(x, u) + σ̂,   z(0) = x_0,   x̃ = z − x,
    σ̂(t) = −Υ(T_s) x̃(iT_s)   on [iT_s, (i+1)T_s),   Υ(T_s) = a / (e^{aT_s} − 1).

With this law the error resets every sample, (2.12):
``x̃((i+1)T_s) = −∫ e^{−a((i+1)T_s − τ)} Δ(τ, x(τ)) dτ`` over the last sample, so
``σ̂`` on ``[(i+1)T_s, (i+2)T_s)`` is ``e^{−aT_s}`` times a weighted mean of Δ over
``[iT_s, (i+1)T_s]``, and Lemma 1 gives ``‖Δ(t, x(t)) − σ̂(t)‖ ≤ γ(T_s)`` for ``t ≥ T_s``.

**Sampled-data implementation.** The estimator only gets the measurements
``y_i = y(iT_s)`` and the input ``u_i`` it applied (held) on ``[iT_s, (i+1)T_s)``; (2.8) is
driven by the continuous ``x(t)``, so the state between samples must be reconstructed.
:meth:`PiecewiseConstantEstimator.update` at ``(i+1)T_s`` propagates ``z`` over the
sample just ended, knowing both end points ``y_i`` and ``y_{i+1}``:

- **linear f** (``f = Ax + Bu``, ``method="exact"``): ``x(t)`` between the samples is taken
  as the plant trajectory with Δ held at the constant ``Δ̄_i`` that reproduces both
  samples, ``Δ̄_i = Γ⁻¹ (y_{i+1} − e^{AT_s} y_i − Γ B u_i)``, ``Γ = ∫_0^{T_s} e^{As} ds``
  (exact when Δ is constant over the sample; otherwise ``Δ̄_i`` is a weighted mean of
  Δ, the same kind of mean (2.12) takes, with an ``O(T_s²)`` different weight). Given
  that reconstruction, ``[z; x]`` obeys a linear ODE with constant input
  ``(u_i, σ̂_i, Δ̄_i)`` over the sample, and ``z`` is propagated **exactly** by one matrix
  exponential built once (``z_{i+1} = Φ_z [z_i; y_i; u_i; σ̂_i; Δ̄_i]``).
- **otherwise** (``method="rk4"``): ``x(t)`` is interpolated linearly between ``y_i`` and
  ``y_{i+1}`` (first-order hold) and ``z`` integrated by ``substeps`` classic RK4 steps of
  (2.8) (one CasADi function built once; 4th order in the step, plus the ``O(T_s²)``
  interpolation error of x).

Then ``x̃_{i+1} = z_{i+1} − y_{i+1}`` and ``σ̂_{i+1} = −Υ x̃_{i+1}``. Measurement noise
enters through ``y`` unfiltered (Lemma 1 assumes none).
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
import scipy.linalg as sla

from rampc_cli.config.lazy import lazy
from rampc_cli.controllers.uncertainty import upsilon
from rampc_cli.plants.base import Plant

ca = lazy("casadi")


@dataclass
class Estimate:
    t: float
    sigma_hat: np.ndarray  # held on [t, t + T_s)
    x_tilde: np.ndarray  # x̃(t) = z(t) − y(t)
    z: np.ndarray


class PiecewiseConstantEstimator:
    """``update(t, y, u)`` every ``T_s``: ``u`` is the input held since the previous call."""

    def __init__(self, plant: Plant, a: float, T_s: float, method: str = "auto",
                 substeps: int = 4):
        if a <= 0 or T_s <= 0:
            raise ValueError("the estimator needs a > 0 and T_s > 0")
        self.plant, self.a, self.T_s = plant, float(a), float(T_s)
        self.n, self.m = plant.n, plant.m
        self.upsilon = upsilon(a, T_s)
        if method == "auto":
            method = "exact" if plant.is_linear else "rk4"
        if method == "exact" and not plant.is_linear:
            raise ValueError("exact propagation needs a linear plant")
        self.method = method
        if method == "exact":
            self._build_exact()
        else:
            self._build_rk4(max(1, int(substeps)))
        self.reset()

    def _build_exact(self) -> None:
        n, m, a, Ts = self.n, self.m, self.a, self.T_s
        A, B = self.plant.A, self.plant.B
        # generator of [z; x; u; σ̂; Δ̄] (inputs constant over the sample)
        nz = 2 * n + m + 2 * n
        Mg = np.zeros((nz, nz))
        I = np.eye(n)
        iz, ix, iu, isg, idl = 0, n, 2 * n, 2 * n + m, 3 * n + m
        Mg[iz:ix, iz:ix] = -a * I
        Mg[iz:ix, ix:iu] = a * I + A
        Mg[iz:ix, iu:isg] = B
        Mg[iz:ix, isg:idl] = I
        Mg[ix:iu, ix:iu] = A
        Mg[ix:iu, iu:isg] = B
        Mg[ix:iu, idl:] = I
        Phi = sla.expm(Mg * Ts)
        self._Phi_z = Phi[iz:ix, :]  # z_{i+1} = Phi_z @ [z; x; u; σ̂; Δ̄]
        eA = Phi[ix:iu, ix:iu]
        Gam = Phi[ix:iu, idl:]  # ∫ e^{As} ds
        self._eA, self._GamB = eA, Phi[ix:iu, iu:isg]
        self._Gam_inv = np.linalg.inv(Gam)

    def _build_rk4(self, substeps: int) -> None:
        n, m, a, h = self.n, self.m, self.a, self.T_s / substeps
        z, y0, y1 = ca.SX.sym("z", n), ca.SX.sym("y0", n), ca.SX.sym("y1", n)
        u, sg = ca.SX.sym("u", m), ca.SX.sym("sigma", n)
        f = self.plant.f

        def rhs(zz, s):
            x = y0 + (s / self.T_s) * (y1 - y0)
            return -a * (zz - x) + f(x, u) + sg

        zk = z
        for j in range(substeps):
            s = j * h
            k1 = rhs(zk, s)
            k2 = rhs(zk + h / 2 * k1, s + h / 2)
            k3 = rhs(zk + h / 2 * k2, s + h / 2)
            k4 = rhs(zk + h * k3, s + h)
            zk = zk + h / 6 * (k1 + 2 * k2 + 2 * k3 + k4)
        self._rk4 = ca.Function("estimator_step", [z, y0, y1, u, sg], [zk])

    def reset(self) -> None:
        self._t = None
        self._y = None
        self.z = None
        self.sigma_hat = np.zeros(self.n)
        self.x_tilde = np.zeros(self.n)
        self.delta_bar = np.zeros(self.n)

    def update(self, t: float, y, u=None) -> Estimate:
        """Take the sample ``y = y(t)``; ``u`` was held on ``[t − T_s, t)`` (ignored first)."""
        y = np.asarray(y, float).reshape(self.n)
        if self.z is None:  # z(0) = x_0 (the first measurement): x̃ = 0, σ̂ = 0
            self.z = y.copy()
        else:
            if abs((t - self._t) - self.T_s) > 1e-6 * self.T_s + 1e-12:
                raise ValueError(f"estimator sampled after {t - self._t:g} s, expected T_s = "
                                 f"{self.T_s:g} s")
            u = np.asarray(u, float).reshape(self.m)
            if self.method == "exact":
                self.delta_bar = self._Gam_inv @ (y - self._eA @ self._y - self._GamB @ u)
                self.z = self._Phi_z @ np.concatenate(
                    [self.z, self._y, u, self.sigma_hat, self.delta_bar])
            else:
                self.z = np.asarray(self._rk4(self.z, self._y, y, u, self.sigma_hat),
                                    float).reshape(self.n)
        self.x_tilde = self.z - y
        self.sigma_hat = -self.upsilon * self.x_tilde  # (2.9)
        self._t, self._y = float(t), y
        return Estimate(float(t), self.sigma_hat.copy(), self.x_tilde.copy(), self.z.copy())
