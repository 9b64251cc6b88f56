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
from sim.robot import RobotConfig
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
fr = FrameRenderer(env.physics.model, 64, 48, cameras=("topdown",))
plain = fr.render(env.physics.data)
# A big pure-red sphere in the middle of the garage, seen from above.
red = fr.render(env.physics.data, [Marker((6.0, 4.5, 1.0), (1.0, 0.0, 0.0, 1.0), 1.5)])
def reddish(img):
    img = img.astype(int)
    return int(np.sum((img[..., 0] > 150) & (img[..., 1] < 60) & (img[..., 2] < 60)))
print(json.dumps(dict(backend=backend, frames=rec.frames, shape=list(plain.shape),
                      red_plain=reddish(plain), red_marker=reddish(red))))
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
