"""The one matplotlib set-up of rampc: a non-interactive backend, imported where used.

Figures are written to files (no display is needed, none is assumed); matplotlib is
imported only when a figure is drawn, so the rest of rampc starts without it.
"""

from __future__ import annotations


def pyplot():
    """``matplotlib.pyplot`` on the ``Agg`` backend (files only, no window)."""
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    return plt
