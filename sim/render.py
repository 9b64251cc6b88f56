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

from sim import constants as C
from sim.map_overlay import MapOverlay, OrthoView, composite_map_overlay, rgb8, stamp

BACKENDS = ("egl", "osmesa")
_CAMERAS = (C.walker_name(C.FOLLOW_CAMERA), C.TOPDOWN_CAMERA)  # follow panel, top-down panel
_PACKAGES = {"egl": "libegl-mesa0 libgl1-mesa-dri", "osmesa": "libosmesa6"}
_SLICES, _STACKS = 12, 8  # facets of the rendered spheres, capsules and cylinders (MuJoCo's default: 28, 16)
# libx264: "veryfast" encodes these frames in ~40 % of the default preset's CPU time at the same file size
_ENCODER_PARAMS = ["-preset", "veryfast"]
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
    """Make ``backend`` MuJoCo's GL backend; raises ``RenderUnavailable`` where PyOpenGL is bound to another."""
    os.environ["MUJOCO_GL"] = backend
    os.environ["PYOPENGL_PLATFORM"] = backend
    if "mujoco" not in sys.modules:
        return  # mujoco will read MUJOCO_GL when imported
    # mujoco.Renderer makes its context from gl_context.GLContext, which mujoco bound on import
    # to the backend then named by MUJOCO_GL (gl_context._MUJOCO_GL).
    from mujoco.rendering.classic import gl_context

    if gl_context._MUJOCO_GL == backend:
        return
    if "OpenGL.platform" in sys.modules:  # PyOpenGL binds its platform once, on import
        from OpenGL.platform import PLATFORM
        from OpenGL.platform.osmesa import OSMesaPlatform

        # OSMesa needs PyOpenGL's OSMesa platform; EGL any other (PyOpenGL 4's LinuxPlatform serves EGL and GLX)
        if isinstance(PLATFORM, OSMesaPlatform) != (backend == "osmesa"):
            raise RenderUnavailable(
                f"PyOpenGL is already initialised for {type(PLATFORM).__name__}; call "
                f"select_gl_backend({backend!r}) before anything imports OpenGL (or set MUJOCO_GL before starting Python)"
            )
    try:
        if backend == "egl":
            from mujoco.egl import GLContext
        else:
            from mujoco.osmesa import GLContext
    except ImportError as err:  # the library loads in the probe's interpreter but not here
        raise RenderUnavailable(f"MuJoCo's {backend} backend does not load in this process: {err}") from err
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
    return [Marker(tuple(p), tuple(col), size_m) for p, col in zip(pts[ok].tolist(), colours.tolist(), strict=True)]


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
    """Renders ``cameras`` side by side for a ``mujoco.MjModel``;
    ``multisamples``: MSAA samples of the offscreen buffer (0 = none, the fast choice without a GPU).

    Calls ``select_gl_backend()`` itself when ``MUJOCO_GL`` names no offscreen backend; raises
    ``RenderUnavailable`` when no GL context can be made, ``ValueError`` for a bad size or camera.
    """

    def __init__(self, model, width: int = 480, height: int = 360, cameras: Sequence[str] = _CAMERAS,
                 max_markers: int = 5000, multisamples: int = 0):
        import mujoco

        if width < 16 or height < 16 or width % 2 or height % 2:
            raise ValueError(f"frame size must be even and at least 16 px, got {width} x {height}")
        if multisamples not in (0, 2, 4, 8, 16):
            raise ValueError(f"multisamples must be 0, 2, 4, 8 or 16, got {multisamples!r}")
        if width > model.vis.global_.offwidth or height > model.vis.global_.offheight:
            raise ValueError(
                f"frame {width} x {height} exceeds the model's offscreen buffer "
                f"{model.vis.global_.offwidth} x {model.vis.global_.offheight}"
            )
        self._model = model
        self.width, self.height = width, height
        if os.environ.get("MUJOCO_GL", "").lower() not in BACKENDS:
            select_gl_backend()  # the entry point did not choose: pick one now, before the first context
        # The GL context takes its multisampling and the tessellation of its spheres, capsules and
        # cylinders from the model when it is made: 4x MSAA (MuJoCo's default) made a frame ~2.5x
        # slower on a CPU rasteriser (Mesa llvmpipe), and the default 28 x 16 facets per sphere made
        # the 100 trail spheres cost a third of the follow panel. The model is restored.
        quality = model.vis.quality
        saved = quality.offsamples, quality.numslices, quality.numstacks
        quality.offsamples, quality.numslices, quality.numstacks = int(multisamples), _SLICES, _STACKS
        try:
            self._renderer = mujoco.Renderer(model, height, width, max_geom=model.ngeom * 4 + max_markers + 1000)
        except Exception as err:  # GL libraries missing or broken
            raise RenderUnavailable(
                f"creating an offscreen renderer with MUJOCO_GL={os.environ.get('MUJOCO_GL')!r} failed: {err}. "
                f"Install {_PACKAGES['egl']} (EGL) or {_PACKAGES['osmesa']} (OSMesa)."
            ) from err
        finally:
            quality.offsamples, quality.numslices, quality.numstacks = saved
        self._cams: list = []
        for name in cameras:
            cid = mujoco.mj_name2id(model, mujoco.mjtObj.mjOBJ_CAMERA, name)
            if cid >= 0:
                self._cams.append(cid)
            elif name == C.walker_name(C.FOLLOW_CAMERA):
                # No follow camera in the model: track the robot's root body from behind and above.
                cam = mujoco.MjvCamera()
                cam.type = mujoco.mjtCamera.mjCAMERA_TRACKING
                cam.trackbodyid = max(mujoco.mj_name2id(model, mujoco.mjtObj.mjOBJ_BODY, C.walker_name(C.ROOT_BODY)), 0)
                cam.distance, cam.elevation, cam.azimuth = 4.0, -25.0, 180.0
                self._cams.append(cam)
            else:
                raise ValueError(f"camera {name!r} not found in the model")
        self._option = mujoco.MjvOption()  # default: geom groups 0-2 drawn, so the ceiling (group 3) is not
        # The arena's fixed orthographic top-down camera is drawn as a map: its static geoms are
        # rendered once (a full CPU render of the garage costs ~40 ms a frame), then each frame
        # pastes that image and draws the robot, the markers and the MapOverlay into it.
        top = mujoco.mj_name2id(model, mujoco.mjtObj.mjOBJ_CAMERA, C.TOPDOWN_CAMERA)
        ortho = top >= 0 and top in [c for c in self._cams if isinstance(c, int)] and (
            model.cam_projection[top] == mujoco.mjtProjection.mjPROJ_ORTHOGRAPHIC and model.cam_mode[top] == mujoco.mjtCamLight.mjCAMLIGHT_FIXED)
        self._map_cam = top if ortho else None
        self._root = max(mujoco.mj_name2id(model, mujoco.mjtObj.mjOBJ_BODY, C.walker_name(C.ROOT_BODY)), 0)
        self._background: np.ndarray | None = None
        self._view: OrthoView | None = None

    def _render_scene(self, data, cam, markers: Sequence[Marker], catmask: int | None = None) -> np.ndarray:
        import mujoco

        if catmask is None:
            self._renderer.update_scene(data, camera=cam, scene_option=self._option)
        else:
            fixed = mujoco.MjvCamera()
            fixed.type, fixed.fixedcamid = mujoco.mjtCamera.mjCAMERA_FIXED, cam
            mujoco.mjv_updateScene(self._model, data, self._option, None, fixed, catmask, self._renderer.scene)
        scene = self._renderer.scene
        scene.flags[mujoco.mjtRndFlag.mjRND_SHADOW] = False  # shadows cost most on CPU (Mesa)
        scene.flags[mujoco.mjtRndFlag.mjRND_REFLECTION] = False
        _add_markers(scene, markers)
        return self._renderer.render()  # a new array each call

    def _render_map(self, data, markers: Sequence[Marker], overlay: MapOverlay | None) -> np.ndarray:
        import mujoco

        if self._background is None:
            self._background = self._render_scene(data, self._map_cam, (), int(mujoco.mjtCatBit.mjCAT_STATIC))
            self._view = OrthoView.of_camera(self._model, data, self._map_cam, self.width, self.height)
        img = self._background.copy()
        view = self._view
        if overlay is not None:
            composite_map_overlay(img, view, overlay)
        if markers:
            px = view.to_px(np.array([m.position_m[:2] for m in markers]))  # [m, 2]
            rgb = rgb8([m.rgba[:3] for m in markers])
            radius = np.array([float(np.max(m.size_m)) for m in markers]) * view.px_per_m
            radius_px = np.maximum(np.round(radius), 1).astype(int)
            for r in np.unique(radius_px):
                stamp(img, px[radius_px == r], rgb[radius_px == r], int(r))
        xy, mat = np.array(data.xpos[self._root][:2]), np.array(data.xmat[self._root]).reshape(3, 3)
        heading = mat[:2, 0] / max(float(np.linalg.norm(mat[:2, 0])), 1e-9)
        body = view.to_px(xy[None] + np.linspace(-0.45, 0.45, 12)[:, None] * heading)  # the torso's length
        stamp(img, body, np.full((len(body), 3), 255, np.uint8), max(2, int(round(0.15 * view.px_per_m))))
        nose = view.to_px(xy[None] + np.linspace(0.0, 0.6, 8)[:, None] * heading)
        stamp(img, nose, np.zeros((len(nose), 3)), 1)
        return img

    def render(self, data, markers: Sequence[Marker] = (), overlay: MapOverlay | None = None) -> np.ndarray:
        """One frame, cameras side by side # [height, width * n_cameras, 3] uint8. ``markers`` are
        drawn in every panel (as dots in the top-down map), ``overlay`` into the top-down map only."""
        images = [self._render_map(data, markers, overlay) if isinstance(cam, int) and cam == self._map_cam
                  else self._render_scene(data, cam, markers) for cam in self._cams]
        return np.concatenate(images, axis=1)

    def close(self) -> None:
        self._renderer.close()


def open_mp4(path: str | Path, fps: float):
    """An imageio writer of an H.264 mp4 at ``path`` (parent folders made); ``append_data(frame)``
    takes [H, W, 3] uint8. Raises ``ValueError`` for a path not ending in .mp4 or a bad ``fps``."""
    import imageio.v2 as imageio

    if not fps > 0:
        raise ValueError(f"fps must be positive, got {fps!r}")
    path = Path(path)
    if path.suffix.lower() != ".mp4":
        raise ValueError(f"video path must end in .mp4, got {path}")
    path.parent.mkdir(parents=True, exist_ok=True)
    return imageio.get_writer(str(path), fps=fps, codec="libx264", quality=7, output_params=_ENCODER_PARAMS,
                              macro_block_size=2, ffmpeg_log_level="error")


class VideoRecorder:
    """Collects frames of a physics run into an mp4 (H.264 through imageio-ffmpeg), rendering each
    in the calling process (``sim.video_worker.BackgroundVideo`` renders beside it).

    Usage: ``rec = VideoRecorder(physics, "run.mp4", fps=20)``; ``rec.capture(markers)`` per frame;
    ``rec.close()`` writes the file.
    """

    def __init__(self, physics, path: str | Path, fps: float = 20.0, width: int = 480, height: int = 360,
                 cameras: Sequence[str] = _CAMERAS):
        self.path = Path(path)
        self._physics = physics
        self._writer = open_mp4(self.path, fps)
        try:
            self._frames = FrameRenderer(physics.model.ptr, width, height, cameras)
        except Exception:
            self._writer.close()
            raise
        self.frames = 0

    def capture(self, markers: Sequence[Marker] = (), overlay: MapOverlay | None = None) -> np.ndarray:
        """Render one frame (``FrameRenderer.render``) and append it to the video; returns it."""
        frame = self._frames.render(self._physics.data.ptr, markers, overlay)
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
