"""Figures of a run: the trajectories (thesis fig. 5.1), the cost J by iteration, and Q_m(t);
of a mission as flown, its animation and its exported waypoints; of a comparison of methods.

The only package that imports matplotlib, and only inside its functions, so ``import persistmon``
stays light. Figures are drawn on a bare :class:`matplotlib.figure.Figure` with the Agg canvas
(no pyplot, no global backend switch) and written atomically by :func:`save_figure`.

- :mod:`.figures`: size, resolution, :func:`save_figure` (every figure is written through
  ``figures.save_figure``, so patching that one name sees them all), colours, names, legends;
- :mod:`.maps`: the area, holes, obstacles, target paths, footprints and lanes;
- :mod:`.runs`: an optimized run's pictures and the comparison of methods;
- :mod:`.missions`: a flown mission, its animation and the exported waypoints.

The helpers the tests reach (``_agent_colour``, ``_footprint``, ``_headings``, ``_lanes``,
``_mission_frames``, ``_first_lap``) are also here under their names from before the split.
"""

from .figures import DPI, FIGSIZE, agent_label, save_figure
from .figures import agent_colour as _agent_colour  # noqa: F401
from .maps import SHARED_DISTANCE, SHARED_FRACTION
from .maps import footprint as _footprint  # noqa: F401
from .maps import headings as _headings  # noqa: F401
from .maps import lanes as _lanes  # noqa: F401
from .missions import (
    GIF_FPS,
    GIF_FRAMES,
    TRAIL,
    _mission_frames,  # noqa: F401
    animate,
    plot_flown,
    plot_waypoints,
)
from .runs import (
    MAX_SNAPSHOTS,
    _first_lap,  # noqa: F401
    plot_comparison_trajectories,
    plot_convergence,
    plot_cost,
    plot_trajectories,
    plot_uncertainty,
    write_run_plots,
)

__all__ = ["DPI", "FIGSIZE", "GIF_FPS", "GIF_FRAMES", "MAX_SNAPSHOTS", "SHARED_DISTANCE",
           "SHARED_FRACTION", "TRAIL", "agent_label", "animate", "plot_comparison_trajectories",
           "plot_convergence", "plot_cost", "plot_flown", "plot_trajectories", "plot_uncertainty",
           "plot_waypoints", "save_figure", "write_run_plots"]
