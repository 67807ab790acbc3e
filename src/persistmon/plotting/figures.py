"""The figures' common ground: size and resolution, a bare Agg figure, the atomic
:func:`save_figure` every picture is written through, the agents' colours and names, the
legend entries for the footprints, and a result's title."""

from __future__ import annotations

import os
import secrets
from pathlib import Path
from typing import TYPE_CHECKING, Any

import numpy as np

from ..results import Result

if TYPE_CHECKING:
    from matplotlib.axes import Axes
    from matplotlib.figure import Figure


#: figure size (inches) and resolution: small PNGs
FIGSIZE = (6.0, 6.0)
DPI = 100


def new_figure(figsize: tuple[float, float] = FIGSIZE) -> tuple[Figure, Axes]:
    from matplotlib.backends.backend_agg import FigureCanvasAgg
    from matplotlib.figure import Figure

    fig = Figure(figsize=figsize, dpi=DPI, layout="constrained")
    FigureCanvasAgg(fig)
    return fig, fig.add_subplot()


def save_figure(fig: Figure, path: str | Path) -> Path:
    """Write ``fig`` to ``path`` atomically: render to a temporary file in the same folder
    (``.name.XXXX.tmp.png``, same suffix) and rename it into place; the temporary file is
    removed on error. The format follows the suffix (PNG without one)."""
    path = Path(path)
    path.parent.mkdir(parents=True, exist_ok=True)
    fmt = path.suffix[1:].lower() or "png"
    tmp = path.with_name(f".{path.stem}.{secrets.token_hex(4)}.tmp.{fmt}")
    # os.open (not mkstemp) so the file gets the usual umask permissions, not 0600
    fd = os.open(tmp, os.O_WRONLY | os.O_CREAT | os.O_EXCL, 0o666)
    try:
        with os.fdopen(fd, "wb") as fh:
            fig.savefig(fh, format=fmt, dpi=DPI)
        os.replace(tmp, path)
    except BaseException:
        Path(tmp).unlink(missing_ok=True)
        raise
    return path


def agent_colour(n: int) -> tuple[float, float, float]:
    from matplotlib.colors import to_rgb

    return to_rgb(f"C{n % 10}")


def agent_label(n: int) -> str:
    """Agent ``n``'s name in the figures: the prefix of its parameters (``agent0.ax_1``)."""
    return f"agent{n}"


def disc_handles(colour: Any = "0.35") -> list[Any]:
    """Legend entries for the sensing discs: solid at the start, dotted along the path."""
    from matplotlib.patches import Circle

    start = Circle((0, 0), 1.0, facecolor=(0.5, 0.5, 0.5, 0.15), edgecolor=colour, lw=1.0,
                   label="sensing disc (start)")
    along = Circle((0, 0), 1.0, facecolor=(0.5, 0.5, 0.5, 0.05), edgecolor=colour, lw=0.9,
                   ls=":", label="sensing disc (on the path)")
    return [start, along]


def sector_handles(alpha: float, colour: Any = "0.35") -> list[Any]:
    """Legend entries for the cameras' footprints (a sector of half-angle ``alpha`` along the
    direction of travel): solid at the start, dotted along the path."""
    from matplotlib.patches import Wedge

    start = Wedge((0, 0), 1.0, -alpha, alpha, facecolor=(0.5, 0.5, 0.5, 0.15),
                  edgecolor=colour, lw=1.0, label="camera sector (start)")
    along = Wedge((0, 0), 1.0, -alpha, alpha, facecolor=(0.5, 0.5, 0.5, 0.05),
                  edgecolor=colour, lw=0.9, ls=":", label="camera sector (on the path)")
    return [start, along]


def legend_map() -> dict[type, Any]:
    """Draw a Circle legend entry as a circle and a Wedge as a sector (pointing right), not
    as the default rectangle."""
    from matplotlib.legend_handler import HandlerPatch
    from matplotlib.patches import Circle, Wedge

    def circle(legend, orig_handle, xdescent, ydescent, width, height, fontsize):
        r = 0.5 * min(width, 1.6 * height)
        return Circle((0.5 * width - xdescent, 0.5 * height - ydescent), r)

    def sector(legend, orig_handle, xdescent, ydescent, width, height, fontsize):
        r = min(width, 1.6 * height)
        return Wedge((0.5 * (width - r) - xdescent, 0.5 * height - ydescent), r,
                     orig_handle.theta1, orig_handle.theta2)

    return {Circle: HandlerPatch(patch_func=circle), Wedge: HandlerPatch(patch_func=sector)}


def lighten(rgb: tuple[float, float, float], amount: float) -> tuple[float, float, float]:
    """Mix ``rgb`` with white: ``amount`` 0 keeps the colour, 1 gives white."""
    c = np.asarray(rgb)
    return tuple(float(v) for v in c + (1.0 - c) * amount)


def title(result: Result) -> str:
    return (f"{result.scenario.name}: {result.method}\n"
            f"initial J = {result.initial_cost:.4g}, final J = {result.cost:.4g}")
