"""A scenario's ground-truth SNR map (``sim.radio``'s cache) as a PNG or as a figure to draw on."""

from __future__ import annotations

from pathlib import Path

import numpy as np

from scenarios.schema import Scenario


def scenario_snr_map(scenario: Scenario):
    """The scenario's ground-truth (noise-free) ``sim.radio.SnrMap``, from sim.radio's cache."""
    from sim.radio import ground_truth_map

    return ground_truth_map(scenario.resolved_layout(), scenario.radio)


def write_snr_map_png(scenario: Scenario, path: str | Path) -> Path:
    """``sim.radio.plot_snr_map`` of a scenario's ground-truth map (transmitter marked)."""
    from sim.radio import plot_snr_map

    m = scenario_snr_map(scenario)
    return plot_snr_map(m, scenario.resolved_layout(), path, scenario.radio.transmitter.position_m,
                        title=f"{scenario.name}: ground-truth SNR [dB]", floor_db=scenario.radio.receiver.snr_floor_db)


def scenario_snr_map_figure(config_yaml: str | Path):
    """(fig, ax) with a run's ground-truth SNR map and obstacles drawn, for trajectory overlays."""
    import matplotlib

    matplotlib.use("Agg", force=False)
    import matplotlib.pyplot as plt
    from matplotlib.patches import Polygon

    from scenarios.loader import load_scenario

    scenario = load_scenario(config_yaml)
    m = scenario_snr_map(scenario)
    floor = scenario.radio.receiver.snr_floor_db
    snr = np.maximum(m.snr_db, floor)
    xs, ys = m.node_coordinates()
    r = m.resolution_m
    extent = (xs[0] - r / 2, xs[-1] + r / 2, ys[0] - r / 2, ys[-1] + r / 2)
    fig, ax = plt.subplots(figsize=(10, max(3.0, 10 * (extent[3] - extent[2]) / (extent[1] - extent[0])) + 0.6))
    cmap = matplotlib.colormaps["viridis"].with_extremes(bad="white")
    im = ax.imshow(np.ma.masked_invalid(snr), origin="lower", extent=extent, cmap=cmap, interpolation="nearest")
    for s in scenario.resolved_layout().solids():
        if s.blocks_motion:
            ax.add_patch(Polygon(s.footprint_polygon(), closed=True, facecolor="white", edgecolor="0.7", linewidth=0.3))
    tx = scenario.radio.transmitter.position_m
    ax.plot([tx[0]], [tx[1]], marker="*", color="red", markersize=14, markeredgecolor="k")
    ax.set(xlabel="x [m]", ylabel="y [m]", aspect="equal")
    fig.colorbar(im, ax=ax, label="SNR [dB]", shrink=0.8)
    return fig, ax
