"""A run's video and Rerun recording, fed by the runner with each step's observation and (when a
frame or snapshot is due) the seeker's telemetry (``seeker.agent.Seeker.telemetry``).

The video's top-down panel shows the belief as the paper's first figure does: the local posterior
mean as a heat map, the global nodes as dots coloured by their posterior mean (one colour scale
over the frame's means), the chosen plan
(local red, global white) and, for a global plan, its frontier sequence; the follow panel shows the
latest measurements as spheres coloured by SNR.
"""

from __future__ import annotations

import math
import time
from pathlib import Path

import numpy as np

VIDEO_PERIOD_S = 0.25  # one video frame per 0.25 s of sim time; at 20 fps the video plays 5x
RECORD_PERIOD_S = 1.0  # belief / plan snapshots into the Rerun recording [s sim time]
TRAIL_MARKERS = 100  # latest measurements drawn as spheres (each scene geom costs render time; the map dots show them all)
PLAN_RGB = {"local": (0.95, 0.2, 0.2), "global": (1.0, 1.0, 1.0)}
TARGETS_RGB = (0.3, 0.85, 1.0)
_OTHER_PLAN_RGB = (1.0, 0.6, 0.0)  # baseline planners' plans
MIN_COLOUR_SPAN_DB = 3.0  # the overlay's colour scale spans at least this [dB]


def map_overlay(tel: dict, snr_range_db: tuple[float, float]):
    """The top-down panel's ``sim.render.MapOverlay`` from a telemetry dict (missing parts are left
    out); colours span the frame's posterior means, ``snr_range_db`` when it has none."""
    from sim.render import MapOverlay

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
    """Offscreen mp4 of a run (``sim.render.VideoRecorder``): follow and top-down panels."""

    def __init__(self, env, path: Path, snr_range_db: tuple[float, float] = (-10.0, 40.0), fps: float = 20.0):
        from sim.render import VideoRecorder

        self._rec = VideoRecorder(env.physics, path, fps=fps)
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


def snr_colors(snr_db: np.ndarray, lo: float = -10.0, hi: float = 40.0) -> np.ndarray:
    """viridis RGB # [N, 3] uint8 of SNR values # [N] over [lo, hi] dB."""
    from matplotlib import colormaps

    c = colormaps["viridis"](np.clip((np.asarray(snr_db, float) - lo) / (hi - lo), 0.0, 1.0))
    return (c[:, :3] * 255).astype(np.uint8)  # [N, 3]


class RerunLog:
    """A Rerun recording saved to a file (no viewer needed): the garage as boxes, the trajectory,
    measurements coloured by SNR, the local factor-graph mean as spheres (height = mean) and its
    variance as flat squares, frontiers and the current plan, on a ``sim_time`` timeline."""

    def __init__(self, path: Path, layout, transmitter_m: np.ndarray, name: str):
        import rerun as rr
        from scipy.spatial.transform import Rotation

        self._rr = rr
        self._rec = rr.RecordingStream("radio_seeker", recording_id=f"{name}-{time.time_ns()}")
        self._rec.save(str(path))
        self._next_t = 0.0
        self._traj: list[tuple[float, float, float]] = []
        self._meas_n = 0
        solids = [s for s in layout.solids() if s.kind not in ("floor", "ceiling")]
        if solids:
            quats = Rotation.from_matrix(np.stack([s.rotation() for s in solids])).as_quat()  # [n, 4] xyzw
            from sim.materials import get_material

            cols = np.array([np.array(get_material(s.material).rgba[:3]) * 255 for s in solids], dtype=np.uint8)
            self._rec.log(
                "world/garage",
                rr.Boxes3D(centers=[s.center_m for s in solids], half_sizes=[s.half_size_m for s in solids],
                           quaternions=quats, colors=cols, labels=[s.name for s in solids], show_labels=False),
                static=True,
            )
        self._rec.log("world/transmitter", rr.Points3D([transmitter_m], radii=0.3, colors=[[255, 0, 0]], labels=["transmitter"]), static=True)

    def due(self, t: float) -> bool:
        """Whether the step at sim time ``t`` [s] logs a belief snapshot (and needs the telemetry)."""
        return t >= self._next_t

    def step(self, obs: dict, tel: dict | None) -> None:
        """Log the step's pose and measurement; a belief / plan snapshot when one is due."""
        rr = self._rr
        t = float(obs["time_s"])
        self._rec.set_time("sim_time", duration=t)
        x, y, yaw = (float(v) for v in obs["pose_true"])
        self._traj.append((x, y, 0.1))
        self._rec.log("world/robot", rr.Points3D([[x, y, 0.5]], radii=0.3, colors=[[255, 255, 255]]))
        self._rec.log("world/robot/heading", rr.Arrows3D(origins=[[x, y, 0.5]], vectors=[[math.cos(yaw), math.sin(yaw), 0.0]]))
        if bool(obs["snr_fresh"]) and math.isfinite(float(obs["snr_db"])):
            s = float(obs["snr_db"])
            self._rec.log("world/measurements", rr.Points3D([[x, y, 0.05]], radii=0.08, colors=snr_colors(np.array([s]))))
            self._rec.log("metrics/snr_db", rr.Scalars(s))
            self._meas_n += 1
        if t < self._next_t:
            return
        self._next_t = t + RECORD_PERIOD_S
        self._rec.log("world/trajectory", rr.LineStrips3D([self._traj], colors=[[255, 200, 0]], radii=0.05))
        if tel is None:
            return
        if "local_nodes_m" in tel:
            nodes, mean, var = tel["local_nodes_m"], np.asarray(tel["local_mean"]), np.asarray(tel["local_var"])
            ok = np.isfinite(mean) & np.isfinite(var)
            n = nodes[ok]
            # Mean as spheres lifted by the mean (1 dB = 5 cm above 2 m), variance as flat squares on the floor.
            z = 2.0 + 0.05 * (mean[ok] + 10.0)
            self._rec.log("world/belief/mean", rr.Points3D(np.column_stack([n, z]), radii=0.1, colors=snr_colors(mean[ok])))
            sd = np.sqrt(np.maximum(var[ok], 0.0))
            half = np.clip(0.05 + 0.02 * sd, 0.05, 0.4)
            self._rec.log(
                "world/belief/variance",
                rr.Boxes3D(centers=np.column_stack([n, np.full(len(n), 0.02)]),
                           half_sizes=np.column_stack([half, half, np.full(len(n), 0.005)]),
                           colors=[[200, 60, 200]] * len(n), fill_mode="solid"),
            )
        fr = np.asarray(tel.get("frontiers_m", np.zeros((0, 2))), dtype=float).reshape(-1, 2)
        self._rec.log("world/frontiers", rr.Points3D(np.column_stack([fr, np.full(len(fr), 0.2)]), radii=0.15, colors=[[0, 200, 255]] * len(fr)))
        wp = np.asarray(tel.get("plan_waypoints_m", np.zeros((0, 2))), dtype=float).reshape(-1, 2)
        if len(wp) >= 2:
            self._rec.log("world/plan", rr.LineStrips3D([np.column_stack([wp, np.full(len(wp), 0.15)])], colors=[[255, 60, 60]], radii=0.06))
        else:
            self._rec.log("world/plan", rr.Clear(recursive=False))
        for k in ("model_time_s", "planner_time_s"):
            if k in tel:
                self._rec.log(f"metrics/{k}", rr.Scalars(float(tel[k])))

    def close(self) -> None:
        """Flush and close the recording file."""
        self._rec.flush()
        self._rec.disconnect()
