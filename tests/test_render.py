"""Offscreen rendering, in subprocesses (the GL backend is process-wide and chosen before first use).

Tests that need GL are marked ``render`` and skip when no backend works on this machine.
"""

from __future__ import annotations

import json
import os
import subprocess
import sys
import textwrap
from pathlib import Path

import numpy as np
import pytest

import sim.render as render

ROOT = Path(__file__).resolve().parents[1]
SKIP_CODE = 77

_SCRIPT = """
import json, sys
import numpy as np
{pre}
from sim.render import RenderUnavailable, select_gl_backend
try:
    backend = select_gl_backend()
except RenderUnavailable as e:
    print(e); sys.exit({skip})
from sim.env import EnvConfig, make_env
from sim.layout import Footprint, Layout
from sim.walker.config import RobotConfig
from sim.render import FrameRenderer, Marker, VideoRecorder, snr_markers
from sim.sensors import LidarConfig

layout = Layout(footprint=Footprint(size_x_m=12.0, size_y_m=9.0))
env = make_env(layout, RobotConfig(base="planar"), EnvConfig(lidar=LidarConfig(horizontal_resolution_deg=10.0)),
               start_pose=(4.0, 4.5, 0.0), seed=0)
env.reset()
path = sys.argv[1]
with VideoRecorder(env.physics, path, fps=10, width=64, height=48) as rec:
    for k in range(4):
        env.step([0.5, 0.0, 0.0])
        pts = np.array([[4.0 + 0.2 * i, 4.5, 0.1] for i in range(k + 1)])
        rec.capture(snr_markers(pts, np.arange(k + 1, dtype=float)))
fr = FrameRenderer(env.physics.model.ptr, 64, 48, cameras=("topdown",))
plain = fr.render(env.physics.data.ptr)
# A big pure-red sphere in the middle of the garage, seen from above.
red = fr.render(env.physics.data.ptr, [Marker((6.0, 4.5, 1.0), (1.0, 0.0, 0.0, 1.0), 1.5)])
def reddish(img):
    img = img.astype(int)
    return (img[..., 0] > 150) & (img[..., 1] < 60) & (img[..., 2] < 60)
# MuJoCo's own projection of a 3-D marker through the orthographic camera against the map's mapping
from sim.map_overlay import MapOverlay, OrthoView
cam = fr._map_cam
ref = fr._render_scene(env.physics.data.ptr, cam, [Marker((3.0, 6.0, 0.5), (1.0, 0.0, 0.0, 1.0), 0.4)])
rows, cols = np.nonzero(reddish(ref))
view = OrthoView.of_camera(env.physics.model.ptr, env.physics.data.ptr, cam, 64, 48)
# a heat map over the east half, all at vmax (yellow in viridis), and one dot at vmin (purple)
g = np.arange(6.5, 12.0, 0.5)
lattice = np.stack(np.meshgrid(g, np.arange(0.5, 9.0, 0.5)), axis=-1).reshape(-1, 2)
ov = MapOverlay(heat_xy_m=lattice, heat_values=np.full(len(lattice), 40.0), dots_xy_m=np.array([[2.0, 2.0]]),
                dots_values=np.array([-10.0]), vmin=-10.0, vmax=40.0, heat_alpha=1.0)
heat = fr.render(env.physics.data.ptr, overlay=ov)
ex, ey = np.floor(view.to_px(np.array([[9.0, 4.5]]))[0]).astype(int)
wx, wy = np.floor(view.to_px(np.array([[4.0, 7.0]]))[0]).astype(int)
dx, dy = np.floor(view.to_px(np.array([[2.0, 2.0]]))[0]).astype(int)
print(json.dumps(dict(backend=backend, frames=rec.frames, shape=list(plain.shape),
                      red_plain=int(reddish(plain).sum()), red_marker=int(reddish(red).sum()),
                      mujoco_px=[float(cols.mean()), float(rows.mean())], map_px=view.to_px(np.array([[3.0, 6.0]]))[0].tolist(),
                      heat_east=heat[ey, ex].tolist(), heat_west=heat[wy, wx].tolist(), plain_west=plain[wy, wx].tolist(),
                      dot=heat[dy, dx].tolist())))
"""


def _run_script(tmp_path: Path, pre: str = "") -> dict:
    script = tmp_path / "render_script.py"
    script.write_text(textwrap.dedent(_SCRIPT.format(pre=pre, skip=SKIP_CODE)))
    env = {k: v for k, v in os.environ.items() if k not in ("MUJOCO_GL", "PYOPENGL_PLATFORM")}
    env["PYTHONPATH"] = str(ROOT) + os.pathsep + env.get("PYTHONPATH", "")
    res = subprocess.run([sys.executable, str(script), str(tmp_path / "out.mp4")], cwd=ROOT, env=env,
                         capture_output=True, text=True, timeout=300)
    if res.returncode == SKIP_CODE:
        pytest.skip(f"no offscreen GL backend: {res.stdout.strip()}")
    assert res.returncode == 0, res.stderr[-3000:]
    return json.loads(res.stdout.strip().splitlines()[-1])


def _check_video(tmp_path: Path, info: dict) -> None:
    import imageio.v3 as iio

    assert info["frames"] == 4 and info["shape"] == [48, 64, 3]
    frames = iio.imread(tmp_path / "out.mp4", plugin="pyav") if _has_pyav() else _read_ffmpeg(tmp_path / "out.mp4")
    assert frames.shape[0] == 4 and frames.shape[1:3] == (48, 128)  # two cameras side by side
    assert frames.std() > 1.0  # not a blank image
    assert info["red_plain"] == 0 and info["red_marker"] > 50


def _check_map(info: dict) -> None:
    """The top-down map's world -> pixel mapping agrees with MuJoCo's projection, and the overlay
    lands where it should: viridis yellow (vmax) over the east half, purple (vmin) at the dot."""
    # pixel i spans [i, i + 1): the red pixels' mean index + 0.5 is the marker's centre
    assert np.allclose(np.add(info["mujoco_px"], 0.5), info["map_px"], atol=0.5), (info["mujoco_px"], info["map_px"])
    r, g, b = info["heat_east"]
    assert r > 200 and g > 200 and b < 80  # viridis(1) = (253, 231, 37)
    assert info["heat_west"] == info["plain_west"]  # no heat west of x = 6.25 m
    r, g, b = info["dot"]
    assert b > 60 and g < 40 and r > 40  # viridis(0) = (68, 1, 84)


def _has_pyav() -> bool:
    try:
        import av  # noqa: F401
    except ImportError:
        return False
    return True


def _read_ffmpeg(path: Path) -> np.ndarray:
    import imageio.v2 as imageio

    reader = imageio.get_reader(str(path), format="FFMPEG")
    frames = np.stack(list(reader.iter_data()))  # len(reader) is inf for mp4
    reader.close()
    return frames


@pytest.mark.render
def test_render_video_backend_chosen_first(tmp_path):
    info = _run_script(tmp_path)
    assert info["backend"] in render.BACKENDS
    _check_video(tmp_path, info)
    _check_map(info)


@pytest.mark.render
def test_render_after_mujoco_was_imported(tmp_path):
    """An entry point that imported mujoco (and the env) before choosing the backend still renders."""
    info = _run_script(tmp_path, pre="import mujoco, sim.env  # mujoco reads MUJOCO_GL here")
    _check_video(tmp_path, info)


def test_import_does_not_touch_gl():
    code = "import sys, sim.render; assert 'mujoco' not in sys.modules and 'OpenGL' not in sys.modules"
    env = dict(os.environ, PYTHONPATH=str(ROOT))
    res = subprocess.run([sys.executable, "-c", code], cwd=ROOT, env=env, capture_output=True, text=True, timeout=120)
    assert res.returncode == 0, res.stderr


def test_unavailable_backend_names_packages(monkeypatch):
    monkeypatch.setattr(render, "_probe", lambda backend, timeout_s=60.0: (False, "no display"))
    before = os.environ.get("MUJOCO_GL")
    with pytest.raises(render.RenderUnavailable) as err:
        render.select_gl_backend()
    msg = str(err.value)
    assert "libegl-mesa0" in msg and "libgl1-mesa-dri" in msg and "libosmesa6" in msg
    assert os.environ.get("MUJOCO_GL") == before  # nothing changed
    with pytest.raises(ValueError, match="vulkan"):
        render.select_gl_backend("vulkan")


def test_snr_markers_colour_order_and_nan():
    pts = np.array([[0.0, 0.0, 0.0], [1.0, 0.0, 0.0], [2.0, 0.0, 0.0]])
    mk = render.snr_markers(pts, np.array([-5.0, np.nan, 25.0]), cmap="viridis")
    assert len(mk) == 2 and mk[0].position_m == (0.0, 0.0, 0.0)
    # viridis runs from dark purple (low) to yellow (high): red+green grow with SNR.
    assert sum(mk[1].rgba[:2]) > sum(mk[0].rgba[:2])
    with pytest.raises(ValueError, match="snr_db"):
        render.snr_markers(pts, np.zeros(2))


def test_map_overlay_from_telemetry():
    from scenarios.video import MIN_COLOUR_SPAN_DB, PLAN_RGB, TARGETS_RGB, map_overlay

    tel = {"policy": "global", "plan_waypoints_m": np.array([[0.0, 0.0], [1.0, 0.0]]), "plan_targets_m": np.array([[3.0, 1.0], [5.0, 2.0]]),
           "local_nodes_m": np.array([[0.0, 0.0], [0.5, 0.0]]), "local_mean": np.array([10.0, 20.0]),
           "global_nodes_m": np.array([[2.0, 2.0]]), "global_mean": np.array([np.nan])}
    ov = map_overlay(tel, (-10.0, 40.0))
    assert (ov.vmin, ov.vmax) == (10.0, 20.0)  # the frame's means, not the whole SNR scale
    assert [rgb for _, rgb in ov.paths] == [PLAN_RGB["global"], TARGETS_RGB]
    np.testing.assert_array_equal(ov.paths[1][0], [[1.0, 0.0], [3.0, 1.0], [5.0, 2.0]])  # from the plan's end through the frontiers
    flat = map_overlay({**tel, "policy": "local", "local_mean": np.array([15.0, 15.0])}, (-10.0, 40.0))
    assert flat.vmax - flat.vmin == MIN_COLOUR_SPAN_DB and [rgb for _, rgb in flat.paths] == [PLAN_RGB["local"]]
    empty = map_overlay({}, (-10.0, 40.0))
    assert (empty.vmin, empty.vmax) == (-10.0, 40.0) and empty.paths == () and len(empty.heat_values) == 0
