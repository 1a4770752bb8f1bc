"""Measurement noise as a thin wrapper around any backend: ``y = x + ω`` (docs/algorithms.md §1).

The wrapper owns the run's only random source. ``reset(seed)`` reseeds it (Gymnasium's
``Env.reset(seed)``) from :func:`rampc_cli.interfaces.noise_rng` — so the same seed gives
the same ω sequence on every reset — and resets the inner backend; one ω is drawn per
``reset`` and per ``advance``. A non-finite measurement raises (the run ends ``failed``).
"""

from __future__ import annotations

from collections.abc import Callable

import numpy as np

from rampc_cli.interfaces import noise_rng


class NoisyBackend:
    """``y = x + ω``: ``make_draw(rng)`` returns the noise draw ``() -> ω (n,)`` on ``rng``
    (a noise config's ``build(n, rng)``)."""

    def __init__(self, inner, make_draw: Callable[[np.random.Generator], Callable[[], np.ndarray]]):
        self.inner, self.make_draw = inner, make_draw
        self.draw = None

    def _noisy(self, y, info):
        omega = self.draw()
        info["omega"] = omega
        y = np.asarray(y, float) + omega
        if not np.all(np.isfinite(y)):
            what = "the noise ω" if not np.all(np.isfinite(omega)) else "the state"
            raise RuntimeError(f"the measurement y = x + ω is not finite ({what} is: "
                               f"ω = {np.asarray(omega).tolist()}); check the scenario's noise and plant")
        return y, info

    def set_stop(self, stop) -> None:
        """Forwarded to the inner backend when it can stop inside a step."""
        if hasattr(self.inner, "set_stop"):
            self.inner.set_stop(stop)

    def reset(self, seed=None):
        self.draw = self.make_draw(noise_rng(seed))
        return self._noisy(*self.inner.reset(seed))

    def advance(self, u, until):
        return self._noisy(*self.inner.advance(u, until))

    def close(self):
        return self.inner.close()  # a hardware backend's exit report

    def __getattr__(self, name):  # e.g. abort(), report: the wrapped backend's own
        if name == "inner":
            raise AttributeError(name)
        return getattr(self.inner, name)
