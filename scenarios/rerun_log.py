"""A run's Rerun recording (``recording.rrd``), fed by the runner with each step's observation
and (when a snapshot is due) the seeker's telemetry (``seeker.agent.Seeker.telemetry``).

Uses ``rr.Scalars`` and ``RecordingStream.set_time(..., duration=...)``, which first appeared in
rerun-sdk 0.23 (the floor in pyproject.toml).
"""

from __future__ import annotations

import math
import time
from pathlib import Path

import numpy as np

RECORD_PERIOD_S = 1.0  # belief / plan snapshots into the Rerun recording [s sim time]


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
