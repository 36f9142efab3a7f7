"""The one look of every PNG: font sizes, line widths, colours, dpi (matplotlib rc values).

Every plotting function of :mod:`rheosim.commands.plots` runs inside :func:`styled`, so the
text and lines it creates take ``STYLE`` (an rc context at figure creation alone would style
only the figure, not the labels drawn later). Axis labels carry their unit in parentheses.
"""

from __future__ import annotations

import functools
from pathlib import Path

from matplotlib.figure import Figure

from rheosim.io.results import atomic_output

#: Resolution of every PNG (dots per inch): print quality at a column's width.
DPI = 200
STYLE = {
    "font.size": 9, "axes.titlesize": 10, "axes.labelsize": 9, "legend.fontsize": 8,
    "xtick.labelsize": 8, "ytick.labelsize": 8, "figure.titlesize": 10,
    "lines.linewidth": 1.4, "lines.markersize": 2.0, "axes.linewidth": 0.8,
    "grid.linewidth": 0.5, "grid.alpha": 0.3, "legend.frameon": False,
    "savefig.dpi": DPI, "figure.dpi": 100,
}
#: One colour per role, the same in every figure and panel (legends match their lines).
SIMULATED = "#c0392b"
MEASURED = "0.35"
EXTRA = ("#2471a3", "#7d3c98", "#117a65")
#: Shapes: initial, most compressed, held, final (outline colour, line style).
SHAPE_STYLES = {"initial": ("0.55", ":"), "compressed": ("#e67e22", "--"),
                "held": ("#2471a3", "-"), "final": (SIMULATED, "-")}


def styled(fn):
    """Run a plotting function inside ``STYLE`` (rc context)."""

    @functools.wraps(fn)
    def wrapper(*args, **kwargs):
        import matplotlib as mpl

        with mpl.rc_context(STYLE):
            return fn(*args, **kwargs)

    return wrapper


def new_figure(figsize: tuple[float, float]) -> Figure:
    """A figure with constrained layout (no label over data or ticks)."""
    return Figure(figsize=figsize, layout="constrained")


def save(fig: Figure, path: Path | str) -> Path:
    """Write ``fig`` atomically as a PNG at ``DPI``; return the path."""
    path = Path(path)
    with atomic_output(path) as tmp:
        fig.savefig(tmp, format="png", dpi=DPI, bbox_inches="tight", pad_inches=0.05)
    return path
