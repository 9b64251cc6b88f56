"""Simulation benchmark for ``seeker bench sim``: physics speed, closed-loop speed, tracking, falls.

``run_sim_bench(...)`` returns a JSON-able dict:
``{"physics_steps_per_s", "physics_real_time_factor", "scene", "legged": {...}, "planar": {...}}``
where each base has ``real_time_factor`` (the composer environment, ``sim.env.make_env``: controller,
lidar and pose sensor at their rates, garage scene, at the base's ``physics_timestep_s``),
``raw_physics_real_time_factor`` (``mj_step`` alone, the walker standing in the same scene, timed
in slices alternating with the closed loop's) and ``closed_loop_over_raw`` (each also as
``*_cpu``: per second of this process's CPU time, what other load changes least),
``tracking_error`` (fractions, flat floor), ``falls`` (random piecewise-constant commands within
the limits, flat floor) and the run sizes; the legged base adds ``recovery`` (self-righting from
random falls), the planar base ``real_time_factor_at_legged_timestep``; ``video_ms_per_frame``
(median wall time of one ``--video`` frame, both panels with the belief overlay, offscreen GL;
``video_cpu_ms_per_frame`` its CPU time, less sensitive to other load; ``video_encoder_cpu_ms_per_frame``
the H.264 encoder's mean CPU time per frame, in its own process).
Wall-clock figures depend on the machine's load.
"""

from __future__ import annotations

import math
import resource
import time

import mujoco
import numpy as np

from sim.arena.garage import GarageArena
from sim.env import EnvConfig, make_env
from sim.layout import Layout
from sim.random_garage import find_free_pose, random_layout
from sim.walker.config import LEGGED_TIMESTEP_S, RobotConfig
from sim.walker.controllers import make_controller
from sim.walker.recovery import DONE, RUNNING, RecoveryConfig, SelfRighting, drop
from sim.world import build_physics

_VIDEO_TRAIL_MARKERS = 100  # measurement spheres a run's video draws (scenarios.video.TRAIL_MARKERS)
_TRACKING_CASES = {"forward": ([1.0, 0.0, 0.0], 0), "lateral": ([0.0, 0.4, 0.0], 1), "yaw": ([0.0, 0.0, 0.8], 2)}
_CIRCLE_COMMAND = (0.5, 0.0, 0.4)  # a ~1.25 m circle, inside the free disc around the start


def _garage_scene(seed: int) -> tuple[Layout, tuple[float, float, float], str]:
    """(layout, start pose, description) of the benchmark's generated garage."""
    layout = random_layout(seed)
    pose = find_free_pose(layout, np.random.default_rng(seed), radius_m=2.5)
    return layout, pose, f"random_layout({seed})"


def _raw_physics_speed(layout: Layout | None, pose, n_steps: int, config: RobotConfig) -> tuple[float, int]:
    """mj_step calls per second of the walker standing in ``layout`` (None: the flat floor), and ngeom."""
    arena = None if layout is None else GarageArena(layout, config.default_timestep_s)
    physics = build_physics(arena, config, pose)
    m, d = physics.model.ptr, physics.data.ptr
    mujoco.mj_step(m, d, 10)  # warm up
    t0 = time.perf_counter()
    mujoco.mj_step(m, d, n_steps)
    return n_steps / (time.perf_counter() - t0), int(m.ngeom)


def _loop_and_raw_speed(config: RobotConfig, layout: Layout, pose, duration_s: float, raw_steps: int,
                        slices: int = 10) -> dict:
    """Real-time factors of the composer environment (controller, lidar, pose sensor, collisions)
    driving slow circles in the scene and of ``mj_step`` alone on the walker standing in it, in
    wall time and in CPU time (less sensitive to other load), and their ratios. The two are timed
    in ``slices`` alternating slices, so both see the same load on the machine."""
    dt = config.default_timestep_s
    physics = build_physics(GarageArena(layout, dt), config, pose)
    m, d = physics.model.ptr, physics.data.ptr
    mujoco.mj_step(m, d, 10)  # warm up
    warm_up_s = 0.5  # compiled kernels load from numba's cache on their first call
    env = make_env(layout, config, EnvConfig(time_limit_s=duration_s + warm_up_s + 1.0), pose, seed=0)
    env.reset()
    cmd = np.array(_CIRCLE_COMMAND)
    for _ in range(int(round(warm_up_s / env.control_timestep_s))):
        env.step(cmd)
    steps = max(1, int(round(duration_s / env.control_timestep_s)) // slices)
    raw_per_slice = max(1, raw_steps // slices)
    wall, cpu = np.zeros(2), np.zeros(2)  # [loop, raw]
    sim_s = 0.0
    for _ in range(slices):
        t0, c0 = time.perf_counter(), time.process_time()
        mujoco.mj_step(m, d, raw_per_slice)
        wall[1] += time.perf_counter() - t0
        cpu[1] += time.process_time() - c0
        t_sim, t0, c0 = env.time_s, time.perf_counter(), time.process_time()
        for _ in range(steps):
            env.step(cmd)
        wall[0] += time.perf_counter() - t0
        cpu[0] += time.process_time() - c0
        sim_s += env.time_s - t_sim
    raw_s = raw_per_slice * slices * dt
    rtf, rtf_cpu, raw, raw_cpu = (float(v) for v in (sim_s / wall[0], sim_s / cpu[0], raw_s / wall[1], raw_s / cpu[1]))
    return {"real_time_factor": rtf, "real_time_factor_cpu": rtf_cpu,
            "raw_physics_real_time_factor": raw, "raw_physics_real_time_factor_cpu": raw_cpu,
            "closed_loop_over_raw": rtf / raw, "closed_loop_over_raw_cpu": rtf_cpu / raw_cpu}


def _tracking(config: RobotConfig, duration_s: float) -> dict:
    """Steady-state |mean - cmd| / |cmd| per axis, mean over the last whole gait cycles."""
    out = {}
    for name, (cmd, axis) in _TRACKING_CASES.items():
        physics = build_physics(None, config)
        ctl = make_controller(config)
        ctl.reset(physics)
        n_sub = int(round(ctl.control_period_s / physics.model.opt.timestep))
        vel = []
        for _ in range(int(round(duration_s / ctl.control_period_s))):
            ctl.apply(physics, cmd)
            physics.step(n_sub)
            vel.append(physics.base_velocity()[axis])
            if physics.fallen(config.fall_min_height_m, config.fall_max_tilt_rad):
                break
        if physics.fallen(config.fall_min_height_m, config.fall_max_tilt_rad):
            out[name] = None
            continue
        window = int(round(4 * config.gait.period_s * config.control_rate_hz))  # 4 cycles
        out[name] = abs(float(np.mean(vel[-window:])) - cmd[axis]) / abs(cmd[axis])
    return out


def _falls(config: RobotConfig, duration_s: float, seeds: int, hold_s: float) -> dict:
    """Random piecewise-constant commands (uniform within the limits, held ``hold_s``), one run per seed."""
    lim = config.limits
    lo = np.array([-lim.backward_m_s, -lim.lateral_m_s, -lim.yaw_rad_s])
    hi = np.array([lim.forward_m_s, lim.lateral_m_s, lim.yaw_rad_s])
    fall_times = []
    for seed in range(seeds):
        rng = np.random.default_rng(seed)
        physics = build_physics(None, config)
        ctl = make_controller(config)
        ctl.reset(physics)
        n_sub = int(round(ctl.control_period_s / physics.model.opt.timestep))
        hold = max(1, int(round(hold_s / ctl.control_period_s)))
        for k in range(int(round(duration_s / ctl.control_period_s))):
            if k % hold == 0:
                cmd = rng.uniform(lo, hi)
            ctl.apply(physics, cmd)
            physics.step(n_sub)
            if physics.fallen(config.fall_min_height_m, config.fall_max_tilt_rad):
                fall_times.append(round(float(physics.data.time), 2))
                break
    return {"falls": len(fall_times), "fall_times_s": fall_times, "seeds": seeds, "duration_s": duration_s,
            "command_hold_s": hold_s}


def _recovery(config: RobotConfig, trials: int, seed: int = 0) -> dict:
    """Self-righting from ``trials`` falls: dropped from 0.4 m at a random roll and pitch, settled 2 s."""
    rng = np.random.default_rng(seed)
    physics = build_physics(None, config)
    m, d = physics.model.ptr, physics.data.ptr
    n_sub = int(round(config.control_period_s / m.opt.timestep))
    times, failed = [], []
    for _ in range(trials):
        roll, pitch = float(rng.uniform(-math.pi, math.pi)), float(rng.uniform(-0.4, 0.4))
        drop(physics, roll, pitch)
        righting = SelfRighting(RecoveryConfig(enabled=True), config.gait.standing_height_m, config.control_period_s)
        righting.start(physics)
        t0, status = d.time, RUNNING
        while status == RUNNING and d.time - t0 < 60.0:
            status = righting.step(physics)
            mujoco.mj_step(m, d, n_sub)
        if status == DONE:
            times.append(float(d.time - t0))
        else:
            failed.append([round(math.degrees(roll)), round(math.degrees(pitch))])
    return {"trials": trials, "recovered": len(times), "median_time_s": float(np.median(times)) if times else None,
            "max_time_s": max(times) if times else None, "failed_roll_pitch_deg": failed}


def _video_cost(scene_seed: int, frames: int, width: int = 480, height: int = 360) -> dict:
    """Wall time per video frame of both panels (follow + top-down), as ``--video`` renders them:
    100 measurement spheres, a 30 x 30 local-belief heat map, 400 global-node dots and a plan drawn
    into the top-down image, H.264 encoding included; the robot walks between frames.
    ``video_ms_per_frame`` is None (with ``video_unavailable``) where no offscreen GL backend works."""
    import tempfile

    from sim.render import (
        MapOverlay,
        RenderUnavailable,
        VideoRecorder,
        select_gl_backend,
        snr_markers,
    )

    try:
        backend = select_gl_backend()
    except RenderUnavailable as e:
        return {"video_ms_per_frame": None, "video_unavailable": str(e)}
    config = RobotConfig(base="legged")  # the legs are most of the robot's geoms
    layout, pose, _ = _garage_scene(scene_seed)
    physics = build_physics(GarageArena(layout, config.default_timestep_s), config, pose)
    ctl = make_controller(config)
    ctl.reset(physics)
    rng = np.random.default_rng(scene_seed)
    x0, y0 = pose[0], pose[1]
    g = np.arange(30) * 0.4 - 6.0
    lattice = np.stack(np.meshgrid(x0 + g, y0 + g), axis=-1).reshape(-1, 2)  # [900, 2]
    overlay = MapOverlay(
        heat_xy_m=lattice, heat_values=rng.uniform(-10, 40, len(lattice)),
        dots_xy_m=np.column_stack([x0 + rng.uniform(-15, 15, 400), y0 + rng.uniform(-10, 10, 400)]),
        dots_values=rng.uniform(-10, 40, 400),
        paths=((np.array([[x0, y0], [x0 + 3, y0 + 1], [x0 + 5, y0 - 2]]), (1.0, 0.2, 0.2)),),
    )
    n = _VIDEO_TRAIL_MARKERS
    trail = np.column_stack([x0 + rng.uniform(-3, 3, n), y0 + rng.uniform(-3, 3, n), np.full(n, 0.05)])  # [n, 3]
    markers = snr_markers(trail, rng.uniform(-10, 40, n), vmin_db=-10, vmax_db=40, size_m=0.08)
    n_sub = int(round(ctl.control_period_s / physics.model.opt.timestep))
    wall, cpu = [], []
    encoder0 = resource.getrusage(resource.RUSAGE_CHILDREN)
    with tempfile.TemporaryDirectory() as tmp, VideoRecorder(physics, f"{tmp}/bench.mp4", width=width, height=height) as rec:
        for k in range(frames + 2):
            for _ in range(5):  # 0.1 s of walking between frames
                ctl.apply(physics, np.array(_CIRCLE_COMMAND))
                physics.step(n_sub)
            t0, c0 = time.perf_counter(), time.process_time()
            rec.capture(markers, overlay)
            if k >= 2:  # the first frames pay for GL and encoder start-up
                wall.append(time.perf_counter() - t0)
                cpu.append(time.process_time() - c0)
    encoder1 = resource.getrusage(resource.RUSAGE_CHILDREN)  # the ffmpeg encoder, reaped when the recorder closed
    encoder_s = encoder1.ru_utime + encoder1.ru_stime - encoder0.ru_utime - encoder0.ru_stime
    # CPU time (all threads of this process, the rasteriser's included) is what the frame costs
    # whatever else runs on the machine; wall time is what a run waits. The encoder runs beside it
    # in its own process (start-up included in its mean).
    return {"video_ms_per_frame": 1e3 * float(np.median(wall)), "video_ms_per_frame_max": 1e3 * float(np.max(wall)),
            "video_cpu_ms_per_frame": 1e3 * float(np.median(cpu)),
            "video_encoder_cpu_ms_per_frame": 1e3 * encoder_s / (frames + 2), "video_frames": frames,
            "video_frame_px": [height, 2 * width], "video_gl_backend": backend}


def run_sim_bench(
    duration_s: float = 600.0,
    seeds: int = 5,
    tracking_duration_s: float = 8.0,
    rtf_duration_s: float = 20.0,
    raw_steps: int = 20_000,
    hold_s: float = 3.0,
    quick: bool = False,
    scene_seed: int = 0,
) -> dict:
    """Run the benchmark; ``quick`` shrinks it to 30 s x 2 seeds of random commands and shorter runs."""
    for name, v in (("duration_s", duration_s), ("tracking_duration_s", tracking_duration_s),
                    ("rtf_duration_s", rtf_duration_s), ("hold_s", hold_s)):
        if not (math.isfinite(v) and v > 0):
            raise ValueError(f"{name} must be a positive number, got {v!r}")
    if seeds < 1 or raw_steps < 1:
        raise ValueError(f"seeds and raw_steps must be >= 1, got {seeds}, {raw_steps}")
    if quick:
        duration_s, seeds, tracking_duration_s, rtf_duration_s, raw_steps = 30.0, 2, 6.0, 5.0, 5_000
    t0 = time.perf_counter()
    layout, pose, scene = _garage_scene(scene_seed)
    legged = RobotConfig(base="legged")
    steps_per_s, ngeom = _raw_physics_speed(layout, pose, raw_steps, legged)
    flat_steps_per_s, _ = _raw_physics_speed(None, (0.0, 0.0, 0.0), raw_steps, legged)
    result = {
        "scene": scene,
        "scene_ngeom": ngeom,
        "physics_steps_per_s": steps_per_s,  # legged walker, the garage scene
        "physics_real_time_factor": steps_per_s * LEGGED_TIMESTEP_S,
        "flat_physics_steps_per_s": flat_steps_per_s,
    }
    for base in ("legged", "planar"):
        config = RobotConfig(base=base)
        dt = config.default_timestep_s
        result[base] = {
            **_loop_and_raw_speed(config, layout, pose, rtf_duration_s, raw_steps),
            "physics_timestep_s": dt,
            "control_rate_hz": config.control_rate_hz,
            "tracking_error": _tracking(config, tracking_duration_s),
            **_falls(config, duration_s, seeds, hold_s),
        }
        if base == "legged":
            result[base]["recovery"] = _recovery(config, 4 if quick else 20)
        if dt != LEGGED_TIMESTEP_S:  # the same loop at the legged step, for comparison
            at_legged = config.model_copy(update={"planar": config.planar.model_copy(update={"timestep_s": LEGGED_TIMESTEP_S})})
            result[base]["real_time_factor_at_legged_timestep"] = _loop_and_raw_speed(
                at_legged, layout, pose, rtf_duration_s, raw_steps)["real_time_factor"]
    result.update(_video_cost(scene_seed, 10 if quick else 60))
    result["wall_s"] = time.perf_counter() - t0
    return result
