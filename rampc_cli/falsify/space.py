"""The assumption class a scenario declares, and the candidates searched inside it.

The class (what the theorem is stated for, :class:`AssumptionClass`):

- ``Δ``: from the controller's ``uncertainty`` constants (Assumption 1, (2.4)–(2.6)) where it
  has them, else the analytic bounds of the scenario's own disturbance
  (:func:`rampc_cli.backends.disturbances.delta_bounds` over ``X``). Candidates are
  state-independent, ``Δ(t)``, so ``‖Δ‖ ≤ b_Δ`` (2.5) covers ``‖Δ‖ ≤ θ`` (2.6) and
  ``‖Δ̇‖ ≤ min(l_t, b_Δt)`` covers (2.4)–(2.5) (``l_Δ = l_Δt = l_Δx = b_Δx = 0`` hold for them);
- ``ω``: ``‖ω‖₂ ≤ σ``, σ the controller's ``noise_bound`` (3.2) where it has one, else the
  scenario noise's own radius (``uniform_ball`` radius, ``gaussian`` clip; unclipped
  Gaussian noise has none and is then kept as it is, not searched);
- ``x0``: the box ``x0 ± r·(half-width of X)`` clipped to ``X`` (``r``: ``--x0-radius``).

A candidate is a point ``z ∈ [0, 1]^d`` (what CMA-ES moves) decoded into a ``multisine``
disturbance (K sinusoids, a phase per state, an offset), a ``multisine`` noise and an
``x0``. Each signal is scaled into the class by its analytic bounds (never by sampling):
``s = gain · min(b_Δ / sup, b_Δt / rate)`` from its ``delta_bounds`` (times ``‖E‖`` on a plant
that adds ``E Δ``), ``s = gain · σ /
radius`` for the noise; the scaled bounds are checked again before a candidate is used.
"""

from __future__ import annotations

import json
import math
from dataclasses import dataclass, field

import numpy as np

K_DISTURBANCE = 3  # sinusoids per disturbance candidate
K_NOISE = 3  # sinusoids per noise candidate
F_MIN, F_MAX = 0.01, 10.0  # Hz: the disturbance frequencies (log-uniform in z)
NU_MIN, NU_MAX = 0.005, 0.5  # cycles per measurement: the noise frequencies
SHRINK = 1.0 - 1e-9  # scaled strictly inside the class (float round-off)


@dataclass(frozen=True)
class AssumptionClass:
    """What a candidate may be: ``‖Δ(t)‖ ≤ delta_sup``, ``‖Δ̇‖ ≤ delta_rate`` (in ``norm``),
    ``‖ω‖₂ ≤ noise_radius``, ``x0 ∈ [x0_lower, x0_upper]``; ``sources``: where each came from."""

    n: int
    norm: str
    delta_sup: float
    delta_rate: float
    noise_radius: float | None  # None: the scenario's noise is unbounded and kept
    x0_lower: tuple[float, ...] | None
    x0_upper: tuple[float, ...] | None
    X_lower: tuple[float, ...]
    X_upper: tuple[float, ...]
    sources: dict[str, str] = field(default_factory=dict)
    clear: tuple[str, ...] = ()  # parts set to `none` (the class has none, the scenario has some)
    p: int | None = None  # the disturbance's size (the columns of the plant's E; None: n)
    e_norm: float = 1.0  # ‖E‖: the plant adds E Δ, bounded by ‖E‖ times Δ's bounds

    @property
    def dims(self) -> dict[str, int]:
        """Parameters per part (0: not searched)."""
        n = self.n
        p = self.p or n
        return {"disturbance": K_DISTURBANCE * (1 + 2 * p) + p + 1 if self.delta_sup > 0 else 0,
                "noise": K_NOISE * (1 + 2 * n) + n + 1 if self.noise_radius else 0,
                "x0": n if self.x0_lower is not None and self.x0_lower != self.x0_upper else 0}

    @property
    def dimension(self) -> int:
        return sum(self.dims.values())

    def describe(self) -> list[str]:
        """One line per part of the class, with where it came from."""
        rate = "unbounded" if math.isinf(self.delta_rate) else f"{self.delta_rate:.6g}"
        lines = [f"Δ(t): ‖Δ‖{self.norm} ≤ {self.delta_sup:.6g}, ‖dΔ/dt‖ ≤ {rate} "
                 f"({self.sources.get('disturbance', '')})" if self.delta_sup > 0 else
                 f"Δ: none ({self.sources.get('disturbance', '')})"]
        if self.noise_radius is None:
            lines.append(f"ω: not searched ({self.sources.get('noise', '')})")
        else:
            lines.append(f"ω: ‖ω‖₂ ≤ {self.noise_radius:.6g} ({self.sources.get('noise', '')})"
                         if self.noise_radius else f"ω: none ({self.sources.get('noise', '')})")
        if self.dims["x0"]:
            box = ", ".join(f"[{a:.4g}, {b:.4g}]" for a, b in zip(self.x0_lower, self.x0_upper))
            lines.append(f"x0 ∈ {box} ({self.sources.get('x0', '')})")
        else:
            lines.append(f"x0: fixed ({self.sources.get('x0', '')})")
        return lines

    def as_dict(self) -> dict:
        return {"norm": self.norm, "delta_sup": self.delta_sup,
                "delta_rate": None if math.isinf(self.delta_rate) else self.delta_rate,
                "noise_radius": self.noise_radius, "x0_lower": self.x0_lower, "x0_upper": self.x0_upper,
                "dims": self.dims, "sources": self.sources, "lines": self.describe()}


def _noise_radius(scn) -> tuple[float | None, str]:
    ctrl_bound = getattr(scn.controller, "noise_bound", None)
    if ctrl_bound is not None:
        return float(ctrl_bound), "controller.noise_bound (3.2)"
    noise = scn.noise
    kind = noise.type
    if kind == "none":
        return 0.0, "the scenario has no noise and the controller no noise_bound"
    if kind == "uniform_ball":
        return float(noise.radius), "noise.radius"
    if kind == "gaussian":
        if noise.clip is None:
            return None, "unclipped Gaussian noise has no radius: the scenario's noise is kept"
        return float(noise.clip), "noise.clip"
    if hasattr(noise, "radius") and callable(noise.radius):
        return float(noise.radius()), f"the analytic radius of the scenario's {kind} noise"
    return None, f"noise type {kind!r} states no radius: the scenario's noise is kept"


def assumption_class(scn, plant, x0_radius: float = 0.1) -> AssumptionClass:
    """The class of the scenario ``scn`` (its ``plant`` built) as the module docstring says."""
    from rampc_cli.backends.disturbances import matrix_norm, plant_delta_bounds

    lo, hi = np.asarray(plant.X.lower, float), np.asarray(plant.X.upper, float)
    n = int(plant.n)
    unc = getattr(scn.controller, "uncertainty", None)
    sources = {}
    if unc is not None:
        norm = "2"
        sup, rate = float(unc.b_delta), float(min(unc.l_t, unc.b_delta_t))
        sources["disturbance"] = "controller.uncertainty: b_Δ, min(l_t, b_Δt) (2.4)–(2.5)"
    else:
        norm = getattr(scn.controller, "norm", "2")
        norm = norm if norm in ("2", "inf") else "2"
        b = plant_delta_bounds(scn.disturbance, plant, norm)
        sup, rate = float(b.at_zero), float(min(b.lip_t, b.dt[1]))
        sources["disturbance"] = "the analytic bounds of the scenario's own disturbance (b_Δ, b_Δt)"
    radius, sources["noise"] = _noise_radius(scn)
    x0 = getattr(scn.plant, "x0", None)
    x0_lo = x0_hi = None
    if x0 is not None:
        c = np.asarray(x0, float)
        half = np.where(np.isfinite(hi - lo), (hi - lo) / 2.0, np.maximum(np.abs(c), 1.0))
        x0_lo = tuple(float(v) for v in np.clip(c - x0_radius * half, lo, hi))
        x0_hi = tuple(float(v) for v in np.clip(c + x0_radius * half, lo, hi))
        sources["x0"] = f"the scenario's x0 ± {x0_radius:g}·(half-width of X), inside X (--x0-radius)"
    else:
        sources["x0"] = "the plant derives its x0"
    clear = tuple(p for p, empty in (("disturbance", unc is not None and sup == 0),
                                     ("noise", radius == 0 and scn.noise.type != "none")) if empty)
    E = getattr(plant, "disturbance_input", None)
    p = None if E is None else int(np.asarray(E).shape[1])
    e_norm = 1.0 if E is None else matrix_norm(E, norm)
    return AssumptionClass(n, norm, sup, rate, radius, x0_lo, x0_hi, tuple(map(float, lo)),
                           tuple(map(float, hi)), sources, clear, p, e_norm)


@dataclass
class Candidate:
    """One decoded point: the configs substituted into the scenario (None: kept)."""

    z: list[float]
    disturbance: dict | None
    noise: dict | None
    x0: list[float] | None

    def overrides(self) -> list[str]:
        """``--set`` assignments (JSON is YAML) that substitute the candidate."""
        sets = []
        if self.disturbance is not None:
            sets.append("disturbance=" + json.dumps(self.disturbance))
        if self.noise is not None:
            sets.append("noise=" + json.dumps(self.noise))
        if self.x0 is not None:
            sets.append("plant.x0=" + json.dumps(self.x0))
        return sets


def _waves(z, K: int, n: int):
    """``K`` rows of (frequency in [0, 1], n signed amplitudes, n phases), then n offsets."""
    rows, i = [], 0
    for _ in range(K):
        f = z[i]
        a = [2.0 * v - 1.0 for v in z[i + 1:i + 1 + n]]
        ph = [2.0 * math.pi * v for v in z[i + 1 + n:i + 1 + 2 * n]]
        rows.append((f, a, ph))
        i += 1 + 2 * n
    return rows, [2.0 * v - 1.0 for v in z[i:i + n]]


def decode_disturbance(z, cls: AssumptionClass) -> dict:
    """A ``multisine`` Δ in the class: ``z`` = gain, then :func:`_waves`."""
    from rampc_cli.backends.disturbances import MultisineConfig

    rows, offset = _waves(z[1:], K_DISTURBANCE, cls.p or cls.n)
    freqs = [F_MIN * (F_MAX / F_MIN) ** f for f, _, _ in rows]
    raw = MultisineConfig(amplitudes=[a for _, a, _ in rows], frequencies=freqs,
                          phases=[p for _, _, p in rows], offset=offset)
    b = raw.delta_bounds(cls.X_lower, cls.X_upper, cls.norm)
    k = cls.e_norm  # the plant adds E Δ: ‖E Δ‖ ≤ ‖E‖ ‖Δ‖
    limits = [cls.delta_sup / (k * b.sup) if b.sup > 0 else math.inf,
              cls.delta_rate / (k * b.dt[1]) if b.dt[1] > 0 else math.inf]
    s = float(z[0]) * min(limits) * SHRINK
    if not math.isfinite(s):
        s = 0.0
    cfg = MultisineConfig(amplitudes=[[s * v for v in a] for _, a, _ in rows], frequencies=freqs,
                          phases=[p for _, _, p in rows], offset=[s * v for v in offset])
    check = cfg.delta_bounds(cls.X_lower, cls.X_upper, cls.norm)
    if k * check.sup > cls.delta_sup or k * check.dt[1] > cls.delta_rate:
        raise AssertionError(f"a scaled candidate left the class ({check})")  # never: s is analytic
    return cfg.model_dump(mode="json")


def decode_noise(z, cls: AssumptionClass) -> dict:
    """A ``multisine`` ω with ``‖ω‖₂ ≤ σ``: ``z`` = gain, then :func:`_waves`."""
    from rampc_cli.backends.noise import MultisineNoiseConfig

    rows, offset = _waves(z[1:], K_NOISE, cls.n)
    freqs = [NU_MIN + (NU_MAX - NU_MIN) * f for f, _, _ in rows]
    raw = MultisineNoiseConfig(amplitudes=[a for _, a, _ in rows], frequencies=freqs,
                               phases=[p for _, _, p in rows], offset=offset)
    r = raw.radius()
    s = float(z[0]) * cls.noise_radius / r * SHRINK if r > 0 else 0.0
    cfg = MultisineNoiseConfig(amplitudes=[[s * v for v in a] for _, a, _ in rows], frequencies=freqs,
                               phases=[p for _, _, p in rows], offset=[s * v for v in offset])
    if cfg.radius() > cls.noise_radius:
        raise AssertionError("a scaled noise candidate left the class")  # never: s is analytic
    return cfg.model_dump(mode="json")


def decode(z, cls: AssumptionClass) -> Candidate:
    """The candidate of the point ``z ∈ [0, 1]^d`` (laid out as :attr:`AssumptionClass.dims`)."""
    z = [min(1.0, max(0.0, float(v))) for v in z]
    d = cls.dims
    i = 0
    dist = {"type": "none"} if "disturbance" in cls.clear else None
    noise = {"type": "none"} if "noise" in cls.clear else None
    x0 = None
    if d["disturbance"]:
        dist = decode_disturbance(z[i:i + d["disturbance"]], cls)
        i += d["disturbance"]
    if d["noise"]:
        noise = decode_noise(z[i:i + d["noise"]], cls)
        i += d["noise"]
    if d["x0"]:
        x0 = [a + v * (b - a) for a, b, v in zip(cls.x0_lower, cls.x0_upper, z[i:i + d["x0"]])]
    return Candidate(z, dist, noise, x0)
