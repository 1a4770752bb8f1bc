"""A user's specification in signal temporal logic, scored by ``rtamt`` (PyPI; dense time,
linear interpolation between the logged samples): its robustness at ``t = 0``, negative when
the run violates it.

Signals are named as in the log: the plant's state names on the dense true trajectory
(``/truth/segment``) and its input names (``/plant/u``, held between updates), e.g.
``always (abs(x1) <= 2)`` on the aircraft.
"""

from __future__ import annotations

import logging
import re

import numpy as np

IDENT = re.compile(r"^[A-Za-z_][A-Za-z0-9_]*$")


class SpecError(ValueError):
    """The specification does not parse or names an unknown signal: one line."""


class Spec:
    """A parsed specification over ``names`` (the signals it may use)."""

    def __init__(self, text: str, names: list[str]):
        try:
            import rtamt  # noqa: F401 - present?
        except ImportError:
            raise SpecError("--spec needs the rtamt package: pip install 'rampc[falsify]'") from None
        self.text = text
        self.names = [n for n in dict.fromkeys(names) if IDENT.match(n)]
        words = set(re.findall(r"[A-Za-z_][A-Za-z0-9_]*", text)) - KEYWORDS
        unknown = sorted(w for w in words if w not in self.names)
        if unknown:
            raise SpecError(f"--spec {text!r}: unknown signal {unknown[0]!r}; the signals are "
                            f"{', '.join(self.names)} (the plant's states and inputs, as in the log)")
        self.used = [n for n in self.names if n in words]
        if not self.used:
            raise SpecError(f"--spec {text!r} names no signal; the signals are {', '.join(self.names)}")
        try:
            self._parsed()
        except Exception as exc:  # noqa: BLE001 - rtamt's parse errors are one line for the user
            msg = " ".join(str(exc).split()).replace("RTAMT Exception: ", "")
            raise SpecError(f"--spec {text!r}: {msg or type(exc).__name__}; e.g. "
                            "--spec 'always (abs(x1) <= 2)'") from None

    def _parsed(self):
        """A freshly parsed rtamt specification (rtamt keeps state between evaluations)."""
        import rtamt

        spec = rtamt.StlDenseTimeSpecification()
        for n in self.used:
            spec.declare_var(n, "float")
        spec.spec = self.text
        root = logging.getLogger()
        level = root.level
        root.setLevel(logging.ERROR)  # rtamt warns on the root logger
        try:
            spec.parse()
        finally:
            root.setLevel(level)
        return spec

    def robustness(self, t, signals: dict[str, np.ndarray]) -> float:
        """Robustness at the first time of the run (``t`` increasing, ``signals[name]`` (k,))."""
        t = np.asarray(t, float)
        keep = np.concatenate([[True], np.diff(t) > 0])  # rtamt needs strictly increasing times
        args = [[n, [[float(a), float(b)] for a, b in zip(t[keep], np.asarray(signals[n], float)[keep])]]
                for n in self.used]
        out = self._parsed().evaluate(*args)
        return float(out[0][1]) if out else float("nan")


KEYWORDS = {"always", "eventually", "historically", "once", "since", "until", "and", "or", "not",
            "implies", "iff", "xor", "abs", "sqrt", "exp", "pow", "rise", "fall", "prev", "next",
            "true", "false", "unless", "precedes", "s", "ms", "us", "ns", "float", "int", "G", "F",
            "H", "O", "U", "S", "R"}
