"""Measurement noise as a thin wrapper around any backend: ``y = x + ω`` (docs/algorithms.md §1).

The wrapper owns the run's only random source. ``reset(seed)`` reseeds it (Gymnasium's
``Env.reset(seed)``) from :func:`rampc_cli.interfaces.noise_rng` — so the same seed gives
the same ω sequence on every reset — and resets the inner backend; one ω is drawn per
``reset`` and per ``advance``. A non-finite measurement raises (the run ends ``failed``).
"""

from __future__ import annotations

from collections.abc import Callable

import numpy as np

from rampc_cli.interfaces import (
    SafeStopBackend,
    StoppableBackend,
    UpdateAwareBackend,
    WallClockBackend,
    noise_rng,
)

OPTIONAL = ((StoppableBackend, "set_stop"), (WallClockBackend, "set_idle"),
            (UpdateAwareBackend, "note_update"), (SafeStopBackend, "abort"))


class NoisyBackend:
    """``y = x + ω``: ``make_draw(rng)`` returns the noise draw ``() -> ω (n,)`` on ``rng``
    (a noise config's ``build(n, rng)``)."""

    def __init__(self, inner, make_draw: Callable[[np.random.Generator], Callable[[], np.ndarray]]):
        self.inner, self.make_draw = inner, make_draw
        self.draw = None
        # the optional behaviour the inner backend declares (rampc_cli.interfaces), and no other
        for protocol, name in OPTIONAL:
            if isinstance(inner, protocol):
                setattr(self, name, getattr(inner, name))

    def _noisy(self, y, info):
        omega = self.draw()
        info["omega"] = omega
        y = np.asarray(y, float) + omega
        if not np.all(np.isfinite(y)):
            what = "the noise ω" if not np.all(np.isfinite(omega)) else "the state"
            raise RuntimeError(f"the measurement y = x + ω is not finite ({what} is: "
                               f"ω = {np.asarray(omega).tolist()}); check the scenario's noise and plant")
        return y, info

    def reset(self, seed=None):
        self.draw = self.make_draw(noise_rng(seed))
        return self._noisy(*self.inner.reset(seed))

    def advance(self, u, until):
        return self._noisy(*self.inner.advance(u, until))

    def close(self):
        return self.inner.close()  # a hardware backend's exit report

    def __getattr__(self, name):  # e.g. report: the wrapped backend's own
        if name == "inner":
            raise AttributeError(name)
        return getattr(self.inner, name)
