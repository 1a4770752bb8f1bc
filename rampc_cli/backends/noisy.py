"""Measurement noise as a thin wrapper around any backend: ``y = x + ω`` (SPEC §1)."""

from __future__ import annotations

import numpy as np


class NoisyBackend:
    def __init__(self, inner, draw):
        self.inner, self.draw = inner, draw

    def _noisy(self, y, info):
        omega = self.draw()
        info["omega"] = omega
        return np.asarray(y, float) + omega, info

    def reset(self, seed=None):
        return self._noisy(*self.inner.reset(seed))

    def advance(self, u, until):
        return self._noisy(*self.inner.advance(u, until))

    def close(self):
        return self.inner.close()  # a hardware backend's exit report

    def __getattr__(self, name):  # e.g. abort(), report: the wrapped backend's own
        if name == "inner":
            raise AttributeError(name)
        return getattr(self.inner, name)
