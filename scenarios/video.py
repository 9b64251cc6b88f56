"""A run's video, fed by the runner with each step's observation and (when a frame is due) the
seeker's telemetry (``seeker.agent.Seeker.telemetry``).

The video's top-down panel shows the belief as the paper's first figure does: the local posterior
mean as a heat map, the global nodes as dots coloured by their posterior mean (one colour scale
over the frame's means), the chosen plan
(local red, global white) and, for a global plan, its frontier sequence; the follow panel shows the
latest measurements as spheres coloured by SNR.
"""

from __future__ import annotations

import math
from pathlib import Path

import numpy as np

VIDEO_PERIOD_S = 0.25  # one video frame per 0.25 s of sim time; at 20 fps the video plays 5x
TRAIL_MARKERS = 100  # latest measurements drawn as spheres (each scene geom costs render time; the map dots show them all)
PLAN_RGB = {"local": (0.95, 0.2, 0.2), "global": (1.0, 1.0, 1.0)}
TARGETS_RGB = (0.3, 0.85, 1.0)
_OTHER_PLAN_RGB = (1.0, 0.6, 0.0)  # baseline planners' plans
MIN_COLOUR_SPAN_DB = 3.0  # the overlay's colour scale spans at least this [dB]


def map_overlay(tel: dict, snr_range_db: tuple[float, float]):
    """The top-down panel's ``sim.map_overlay.MapOverlay`` from a telemetry dict (missing parts are left
    out); colours span the frame's posterior means, ``snr_range_db`` when it has none."""
    from sim.map_overlay import MapOverlay

    empty = np.zeros((0, 2))
    paths = []
    wp = np.asarray(tel.get("plan_waypoints_m", empty), float).reshape(-1, 2)
    policy = str(tel.get("policy", ""))
    if len(wp) >= 2:
        paths.append((wp, PLAN_RGB.get(policy, _OTHER_PLAN_RGB)))
    if policy == "global":
        tg = np.asarray(tel.get("plan_targets_m", empty), float).reshape(-1, 2)
        if len(tg) >= 1 and len(wp):
            paths.append((np.vstack([wp[-1:], tg]), TARGETS_RGB))
    heat = np.asarray(tel.get("local_mean", np.zeros(0)), float).reshape(-1)
    dots = np.asarray(tel.get("global_mean", np.zeros(0)), float).reshape(-1)
    # one colour scale for heat map and dots, stretched over this frame's posterior means (the
    # local window spans a few dB of the scale's 50): the paper's figure shows the contrast
    vals = np.concatenate([heat, dots])
    vals = vals[np.isfinite(vals)]
    lo, hi = (float(vals.min()), float(vals.max())) if vals.size else snr_range_db
    if hi - lo < MIN_COLOUR_SPAN_DB:
        mid = 0.5 * (lo + hi)
        lo, hi = mid - MIN_COLOUR_SPAN_DB / 2, mid + MIN_COLOUR_SPAN_DB / 2
    return MapOverlay(
        heat_xy_m=np.asarray(tel.get("local_nodes_m", empty), float).reshape(-1, 2), heat_values=heat,
        dots_xy_m=np.asarray(tel.get("global_nodes_m", empty), float).reshape(-1, 2), dots_values=dots,
        paths=tuple(paths), vmin=lo, vmax=hi,
    )


class RunVideo:
    """Offscreen mp4 of a run: follow and top-down panels, rendered and encoded beside the run
    (``sim.video_worker.BackgroundVideo``)."""

    def __init__(self, env, path: Path, snr_range_db: tuple[float, float] = (-10.0, 40.0), fps: float = 20.0):
        from sim.video_worker import BackgroundVideo

        self._rec = BackgroundVideo(env.physics, path, fps=fps)
        self._range = (float(snr_range_db[0]), float(snr_range_db[1]))
        self._next_t = 0.0
        self._pts: list[tuple[float, float, float]] = []
        self._snr: list[float] = []
        self._overlay = None

    def due(self, t: float) -> bool:
        """Whether the step at sim time ``t`` [s] renders a frame (and needs the telemetry)."""
        return t >= self._next_t

    def step(self, obs: dict, tel: dict | None) -> None:
        """Record the step's measurement; render a frame when one is due (``tel`` refreshes the overlay)."""
        if bool(obs["snr_fresh"]) and math.isfinite(float(obs["snr_db"])):
            x, y, _ = (float(v) for v in obs["pose_true"])
            self._pts.append((x, y, 0.05))
            self._snr.append(float(obs["snr_db"]))
        t = float(obs["time_s"])
        if t < self._next_t:
            return
        self._next_t = t + VIDEO_PERIOD_S
        from sim.render import snr_markers

        markers = snr_markers(np.asarray(self._pts[-TRAIL_MARKERS:]).reshape(-1, 3), np.asarray(self._snr[-TRAIL_MARKERS:]),
                              vmin_db=self._range[0], vmax_db=self._range[1], size_m=0.08)
        if tel is not None:
            self._overlay = map_overlay(tel, self._range)
        self._rec.capture(markers, self._overlay)

    def close(self) -> None:
        """Write the mp4."""
        self._rec.close()
