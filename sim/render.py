"""Offscreen rendering: frames from the follow and top-down cameras, marker overlays, mp4 output.

The GL backend is chosen by the entry point with ``select_gl_backend()`` *before* anything creates
a GL context. MuJoCo 4.0 reads ``MUJOCO_GL`` when ``mujoco`` is first imported (not lazily), so
the best place is the very start of the program; when ``mujoco`` is already imported,
``select_gl_backend`` rebinds MuJoCo's renderer to the chosen backend's ``GLContext`` (possible as
long as no GL context exists yet). Importing this module imports neither mujoco nor OpenGL.
Everything else in ``sim`` runs without GL.
"""

from __future__ import annotations

import os
import subprocess
import sys
from collections.abc import Iterable, Sequence
from dataclasses import dataclass
from pathlib import Path

import numpy as np

BACKENDS = ("egl", "osmesa")
_PACKAGES = {"egl": "libegl-mesa0 libgl1-mesa-dri", "osmesa": "libosmesa6"}
_PROBE = (
    "import mujoco, sys; "
    "ctx = mujoco.GLContext(16, 16); ctx.make_current(); "
    "m = mujoco.MjModel.from_xml_string('<mujoco><worldbody><geom size=\"1\"/></worldbody></mujoco>'); "
    "r = mujoco.Renderer(m, 16, 16); d = mujoco.MjData(m); mujoco.mj_forward(m, d); "
    "r.update_scene(d); img = r.render(); r.close(); ctx.free(); "
    "sys.exit(0 if img.shape == (16, 16, 3) else 3)"
)


class RenderUnavailable(RuntimeError):
    """No offscreen GL backend works; the message names the packages to install."""


def _probe(backend: str, timeout_s: float = 60.0) -> tuple[bool, str]:
    """Try ``backend`` in a fresh interpreter (a failed GL init can abort the process)."""
    env = dict(os.environ, MUJOCO_GL=backend)
    env.pop("PYOPENGL_PLATFORM", None)
    try:
        res = subprocess.run([sys.executable, "-c", _PROBE], env=env, capture_output=True, text=True, timeout=timeout_s)
    except subprocess.TimeoutExpired:
        return False, f"timed out after {timeout_s} s"
    lines = (res.stderr or res.stdout).strip().splitlines()
    return res.returncode == 0, lines[-1] if lines else f"exit status {res.returncode}"


def select_gl_backend(preferred: str | None = None) -> str:
    """Pick a working offscreen backend (``preferred``, else EGL then OSMesa), set ``MUJOCO_GL``
    (and ``PYOPENGL_PLATFORM``) and return its name. Raises ``RenderUnavailable`` naming the
    Debian packages when none works, ``ValueError`` for an unknown ``preferred``."""
    if preferred is not None and preferred not in BACKENDS:
        raise ValueError(f"unknown GL backend {preferred!r}; choose one of {BACKENDS}")
    candidates = (preferred,) if preferred else BACKENDS
    reasons = []
    for backend in candidates:
        ok, why = _probe(backend)
        if ok:
            _activate(backend)
            return backend
        reasons.append(f"{backend}: {why or 'failed'}")
    pkgs = " ".join(_PACKAGES[b] for b in candidates)
    raise RenderUnavailable(
        "no offscreen OpenGL backend works (" + "; ".join(reasons) + "). "
        f"Install the Mesa libraries, e.g. `apt-get install {pkgs}`, or run without rendering."
    )


def _activate(backend: str) -> None:
    os.environ["MUJOCO_GL"] = backend
    os.environ["PYOPENGL_PLATFORM"] = backend
    if "mujoco" not in sys.modules:
        return  # mujoco will read MUJOCO_GL when imported
    from mujoco.rendering.classic import gl_context

    if getattr(gl_context, "_MUJOCO_GL", None) == backend:
        return
    platform = getattr(sys.modules.get("OpenGL.platform"), "PLATFORM", None)
    if platform is not None and backend not in type(platform).__name__.lower():
        raise RenderUnavailable(
            f"PyOpenGL is already initialised for another platform; call select_gl_backend({backend!r}) "
            "before anything imports OpenGL (or set MUJOCO_GL before starting Python)"
        )
    if backend == "egl":
        from mujoco.egl import GLContext
    else:
        from mujoco.osmesa import GLContext
    # mujoco.Renderer looks the class up on this module when it is constructed.
    gl_context.GLContext = GLContext
    gl_context._MUJOCO_GL = backend


# ---- overlays ---------------------------------------------------------------------------------


@dataclass(frozen=True)
class Marker:
    """A sphere (or box) drawn into the scene: ``position_m`` [3], ``rgba`` [4], ``size_m`` radius
    (or half extents [3] for a box)."""

    position_m: tuple[float, float, float]
    rgba: tuple[float, float, float, float] = (1.0, 0.0, 0.0, 1.0)
    size_m: float | tuple[float, float, float] = 0.1
    shape: str = "sphere"  # "sphere" or "box"


def snr_markers(
    points_m: np.ndarray, snr_db: np.ndarray, vmin_db: float | None = None, vmax_db: float | None = None,
    size_m: float = 0.12, cmap: str = "viridis",
) -> list[Marker]:
    """Measurement points # [N, 3] coloured by SNR # [N] (NaN samples skipped)."""
    from matplotlib import colormaps

    pts = np.asarray(points_m, dtype=float).reshape(-1, 3)
    snr = np.asarray(snr_db, dtype=float).reshape(-1)
    if len(pts) != len(snr):
        raise ValueError(f"points_m has {len(pts)} rows but snr_db has {len(snr)} values")
    ok = np.isfinite(snr) & np.all(np.isfinite(pts), axis=1)
    if not np.any(ok):
        return []
    lo = float(np.min(snr[ok])) if vmin_db is None else float(vmin_db)
    hi = float(np.max(snr[ok])) if vmax_db is None else float(vmax_db)
    scale = (snr[ok] - lo) / (hi - lo) if hi > lo else np.full(ok.sum(), 0.5)
    colours = colormaps[cmap](np.clip(scale, 0.0, 1.0))  # [M, 4]
    return [Marker(tuple(p), tuple(float(c) for c in col), size_m) for p, col in zip(pts[ok], colours, strict=True)]


def _add_markers(scene, markers: Iterable[Marker]) -> int:
    """Append markers to an ``MjvScene``; returns how many did not fit (scene.maxgeom)."""
    import mujoco

    dropped = 0
    eye = np.eye(3).reshape(-1)
    for mk in markers:
        if scene.ngeom >= scene.maxgeom:
            dropped += 1
            continue
        if mk.shape == "box":
            gtype, size = mujoco.mjtGeom.mjGEOM_BOX, np.broadcast_to(np.asarray(mk.size_m, float), (3,)).copy()
        elif mk.shape == "sphere":
            r = float(np.asarray(mk.size_m, float).reshape(-1)[0])
            gtype, size = mujoco.mjtGeom.mjGEOM_SPHERE, np.array([r, r, r])
        else:
            raise ValueError(f"marker shape must be 'sphere' or 'box', got {mk.shape!r}")
        mujoco.mjv_initGeom(
            scene.geoms[scene.ngeom], gtype, size, np.asarray(mk.position_m, float), eye,
            np.asarray(mk.rgba, np.float32),
        )
        scene.ngeom += 1
    return dropped


# ---- frames and video --------------------------------------------------------------------------------


class FrameRenderer:
    """Renders ``cameras`` side by side for a model (``MjModel`` or dm_control's wrapper).

    Calls ``select_gl_backend()`` itself when ``MUJOCO_GL`` names no offscreen backend; raises
    ``RenderUnavailable`` when no GL context can be made, ``ValueError`` for a bad size or camera.
    """

    def __init__(self, model, width: int = 480, height: int = 360, cameras: Sequence[str] = ("follow", "topdown"),
                 max_markers: int = 5000):
        import mujoco

        from sim import constants as C

        model = getattr(model, "ptr", model)
        if width < 16 or height < 16 or width % 2 or height % 2:
            raise ValueError(f"frame size must be even and at least 16 px, got {width} x {height}")
        if width > model.vis.global_.offwidth or height > model.vis.global_.offheight:
            raise ValueError(
                f"frame {width} x {height} exceeds the model's offscreen buffer "
                f"{model.vis.global_.offwidth} x {model.vis.global_.offheight}"
            )
        self._model = model
        self.width, self.height = width, height
        if os.environ.get("MUJOCO_GL", "").lower() not in BACKENDS:
            select_gl_backend()  # the entry point did not choose: pick one now, before the first context
        try:
            self._renderer = mujoco.Renderer(model, height, width, max_geom=model.ngeom * 4 + max_markers + 1000)
        except Exception as err:  # GL libraries missing or broken
            raise RenderUnavailable(
                f"creating an offscreen renderer with MUJOCO_GL={os.environ.get('MUJOCO_GL')!r} failed: {err}. "
                f"Install {_PACKAGES['egl']} (EGL) or {_PACKAGES['osmesa']} (OSMesa)."
            ) from err
        self._cams: list = []
        for name in cameras:
            cid = mujoco.mj_name2id(model, mujoco.mjtObj.mjOBJ_CAMERA, name)
            if cid >= 0:
                self._cams.append(cid)
            elif name == C.FOLLOW_CAMERA:
                # No follow camera in the model: track the robot's root body from behind and above.
                cam = mujoco.MjvCamera()
                cam.type = mujoco.mjtCamera.mjCAMERA_TRACKING
                cam.trackbodyid = max(mujoco.mj_name2id(model, mujoco.mjtObj.mjOBJ_BODY, C.ROOT_BODY), 0)
                cam.distance, cam.elevation, cam.azimuth = 4.0, -25.0, 180.0
                self._cams.append(cam)
            else:
                raise ValueError(f"camera {name!r} not found in the model")
        self._option = mujoco.MjvOption()  # default: geom groups 0-2 drawn, so the ceiling (group 3) is not

    def render(self, data, markers: Sequence[Marker] = ()) -> np.ndarray:
        """One frame, cameras side by side # [height, width * n_cameras, 3] uint8."""
        import mujoco

        data = getattr(data, "ptr", data)
        images = []
        for cam in self._cams:
            self._renderer.update_scene(data, camera=cam, scene_option=self._option)
            scene = self._renderer.scene
            scene.flags[mujoco.mjtRndFlag.mjRND_SHADOW] = False  # shadows cost most on CPU (Mesa)
            scene.flags[mujoco.mjtRndFlag.mjRND_REFLECTION] = False
            _add_markers(scene, markers)
            images.append(self._renderer.render().copy())
        return np.concatenate(images, axis=1)

    def close(self) -> None:
        self._renderer.close()


class VideoRecorder:
    """Collects frames of a physics run into an mp4 (H.264 through imageio-ffmpeg).

    Usage: ``rec = VideoRecorder(physics, "run.mp4", fps=20)``; ``rec.capture(markers)`` per frame;
    ``rec.close()`` writes the file.
    """

    def __init__(self, physics, path: str | Path, fps: float = 20.0, width: int = 480, height: int = 360,
                 cameras: Sequence[str] = ("follow", "topdown")):
        import imageio.v2 as imageio

        if not fps > 0:
            raise ValueError(f"fps must be positive, got {fps!r}")
        self.path = Path(path)
        if self.path.suffix.lower() != ".mp4":
            raise ValueError(f"video path must end in .mp4, got {self.path}")
        self.path.parent.mkdir(parents=True, exist_ok=True)
        self._physics = physics
        self._frames = FrameRenderer(physics.model, width, height, cameras)
        self._writer = imageio.get_writer(str(self.path), fps=fps, codec="libx264", quality=7,
                                          macro_block_size=2, ffmpeg_log_level="error")
        self.frames = 0

    def capture(self, markers: Sequence[Marker] = ()) -> np.ndarray:
        frame = self._frames.render(self._physics.data, markers)
        self._writer.append_data(frame)
        self.frames += 1
        return frame

    def close(self) -> Path:
        self._writer.close()
        self._frames.close()
        return self.path

    def __enter__(self) -> VideoRecorder:
        return self

    def __exit__(self, *exc) -> None:
        self.close()
