"""SNR map figure in the style of the paper's maps: SNR colour scale, obstacles white, transmitter marked."""

from __future__ import annotations

from pathlib import Path

import numpy as np

from sim.layout import Layout
from sim.radio.field import SnrMap


def plot_snr_map(
    snr_map: SnrMap,
    layout: Layout | None,
    path_png: str | Path,
    transmitter_m=None,
    *,
    title: str | None = None,
    vmin_db: float | None = None,
    vmax_db: float | None = None,
    floor_db: float | None = None,
) -> Path:
    """Write a PNG of ``snr_map`` (values below ``floor_db`` shown at the floor); solids that block
    motion are drawn white, ``transmitter_m`` (x, y[, z]) as a red star. Uses the Agg backend."""
    from matplotlib.backends.backend_agg import FigureCanvasAgg
    from matplotlib.colors import Normalize
    from matplotlib.figure import Figure
    from matplotlib.patches import Polygon

    path_png = Path(path_png)
    path_png.parent.mkdir(parents=True, exist_ok=True)
    snr = snr_map.snr_db if floor_db is None else np.maximum(snr_map.snr_db, floor_db)
    xs, ys = snr_map.node_coordinates()
    r = snr_map.resolution_m
    extent = (xs[0] - r / 2, xs[-1] + r / 2, ys[0] - r / 2, ys[-1] + r / 2)
    vmin = float(np.nanmin(snr)) if vmin_db is None else vmin_db
    vmax = float(np.nanmax(snr)) if vmax_db is None else vmax_db
    aspect = (extent[3] - extent[2]) / max(extent[1] - extent[0], 1e-9)
    fig = Figure(figsize=(10, max(3.0, 10 * aspect) + 0.6))
    FigureCanvasAgg(fig)
    ax = fig.add_subplot(1, 1, 1)
    import matplotlib

    cmap = matplotlib.colormaps["viridis"].with_extremes(bad="white")  # NaN = inside solids
    im = ax.imshow(np.ma.masked_invalid(snr), origin="lower", extent=extent, cmap=cmap, norm=Normalize(vmin, vmax), interpolation="nearest")
    if layout is not None:
        for s in layout.solids():
            if s.blocks_motion:
                ax.add_patch(Polygon(s.footprint_polygon(), closed=True, facecolor="white", edgecolor="0.7", linewidth=0.3))
    if transmitter_m is not None:
        ax.plot([transmitter_m[0]], [transmitter_m[1]], marker="*", color="red", markersize=14, markeredgecolor="k")
    ax.set_xlabel("x [m]")
    ax.set_ylabel("y [m]")
    ax.set_aspect("equal")
    ax.set_title(title or "SNR [dB]")
    fig.colorbar(im, ax=ax, label="SNR [dB]", shrink=0.8)
    fig.tight_layout()
    fig.savefig(path_png, dpi=120)
    return path_png
