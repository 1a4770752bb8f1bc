"""The one matplotlib set-up of rampc: a non-interactive backend, imported where used, and
the page layout every figure shares (:func:`lay_out`: a wrapped title that fits the width,
a legend below the data, never on it).

Figures are written to files (no display is needed, none is assumed); matplotlib is
imported only when a figure is drawn, so the rest of rampc starts without it.
"""

from __future__ import annotations

import textwrap


def pyplot():
    """``matplotlib.pyplot`` on the ``Agg`` backend (files only, no window)."""
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    return plt


def axis_label(name: str, unit: str | None) -> str:
    """``name [unit]``; a dimensionless (``1``) or unknown unit gives ``name [-]``."""
    unit = (unit or "").strip()
    return f"{name} [{unit if unit and unit != '1' else '-'}]"


def _fit_title(fig, text: str, fontsize: float):
    """The suptitle ``text``, wrapped (at word boundaries) until it is narrower than the figure."""
    renderer = fig.canvas.get_renderer()
    width = fig.bbox.width * 0.96
    chars = max(20, int(width / (0.55 * fontsize * fig.dpi / 72)))
    while True:
        wrapped = "\n".join(textwrap.fill(p, chars, break_long_words=True) for p in text.split("\n"))
        title = fig.suptitle(wrapped, fontsize=fontsize, y=0.995, va="top")
        title.set_in_layout(False)  # its room is kept by lay_out's rect
        if title.get_window_extent(renderer).width <= width or chars <= 20:
            return title
        chars -= 4


def lay_out(fig, title: str, handles=None, labels=None, legend_title: str | None = None,
            monospace: bool = False, fontsize: float = 11.0):
    """Give ``fig`` its ``title`` (wrapped to the width) and, when ``handles`` are given, a
    legend under the axes; the figure grows by what they take so the axes keep their size.
    ``monospace`` aligns the columns of a legend that is a table (``compare``)."""
    renderer = fig.canvas.get_renderer()
    w, h = fig.get_size_inches()
    legend = None
    if handles:
        prop = {"family": "monospace", "size": 8} if monospace else {"size": 9}
        legend = fig.legend(handles, labels, loc="lower left", bbox_to_anchor=(0.0, 0.0),
                            prop=prop, title=legend_title, alignment="left", frameon=True,
                            ncol=1 if monospace else min(len(handles), 4))
        if legend_title:
            legend.get_title().set_fontproperties(prop)
        lw = legend.get_window_extent(renderer).width / fig.dpi
        if lw + 0.3 > w:  # a wide table: the figure widens, the text is never cut
            w = lw + 0.3
            fig.set_size_inches(w, h)
    t = _fit_title(fig, title, fontsize)
    th = t.get_window_extent(renderer).height / fig.dpi + 0.15
    lh = legend.get_window_extent(renderer).height / fig.dpi + 0.15 if legend else 0.0
    H = h + th + lh
    fig.set_size_inches(w, H)
    t = _fit_title(fig, title, fontsize)  # the width may have changed
    if legend is not None:
        lw = legend.get_window_extent(renderer).width / fig.dpi
        legend.set_bbox_to_anchor((max(0.0, (w - lw) / 2 / w), 0.05 / H))
    if legend is not None:
        legend.set_in_layout(False)
    fig.tight_layout(rect=(0.0, lh / H, 1.0, 1.0 - th / H))
    return legend


def units_of(log, topic: str, key: str, n: int) -> list[str]:
    """The ``n`` per-component units of a plant signal (``/truth/x`` → ``rad, rad/s``) from
    the run's signal metadata; ``""`` where the log does not say."""
    unit = (log.signals.get(topic, {}).get(key, {}).get("unit") or "").split(",")
    return [(unit[i] if i < len(unit) else "").strip() for i in range(n)]


def per_second(unit: str) -> str:
    """The unit of a rate of a quantity in ``unit`` (``mm`` → ``mm/s``, ``m/s`` → ``m/s²``)."""
    if not unit:
        return "1/s"
    if unit.endswith("/s"):
        return unit + "²"
    return f"({unit})/s" if "/" in unit else f"{unit}/s"
