"""Figures built without pyplot and laid out with fixed margins (``lpm.atomic.save_figure`` writes them).

``Figure.tight_layout`` measures every label with a full draw before the real one: it was a third to a
half of each figure's cost (the one-point ``tables`` job drew ten figures in 1.0 s of layout alone).  The
figures here have fixed label sizes, so fixed margins in inches do the same job for free.
"""

from __future__ import annotations

from typing import TYPE_CHECKING

if TYPE_CHECKING:
    from matplotlib.figure import Figure

__all__ = ["new_figure", "fixed_layout"]


def new_figure(**kw):
    """Return a ``matplotlib.figure.Figure`` (no pyplot state, no GUI backend)."""
    from matplotlib.figure import Figure

    return Figure(**kw)


def fixed_layout(fig: Figure, left_in: float = 0.85, right_in: float = 0.25, bottom_in: float = 0.6,
                 top_in: float = 0.45, wspace: float = 0.25, hspace: float = 0.3) -> None:
    """Place the subplots with margins given in inches (axis labels left and below, a title above)."""
    w, h = fig.get_size_inches()
    fig.subplots_adjust(left=left_in / w, right=1 - right_in / w, bottom=bottom_in / h, top=1 - top_in / h,
                        wspace=wspace, hspace=hspace)
