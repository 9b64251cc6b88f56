"""The background video worker (``sim.video_worker``): the same frames as rendering in-process,
errors that reach the run, and no worker left behind when the run dies. GL runs in subprocesses
(the backend is process-wide); the tests skip where no backend works."""

from __future__ import annotations

import json
import os
import subprocess
import sys
import textwrap
import time
from pathlib import Path

import numpy as np
import pytest

ROOT = Path(__file__).resolve().parents[1]
SKIP_CODE = 77

_PRELUDE = """
import json, os, sys
import numpy as np
from sim.render import RenderUnavailable, select_gl_backend
try:
    select_gl_backend()
except RenderUnavailable as e:
    print(e); sys.exit({skip})
from sim.env import EnvConfig, make_env
from sim.layout import Footprint, Layout
from sim.map_overlay import MapOverlay
from sim.render import VideoRecorder, snr_markers
from sim.sensors import LidarConfig
from sim.video_worker import BackgroundVideo
from sim.walker.config import RobotConfig

env = make_env(Layout(footprint=Footprint(size_x_m=12.0, size_y_m=9.0)), RobotConfig(base="planar"),
               EnvConfig(lidar=LidarConfig(horizontal_resolution_deg=10.0)), start_pose=(4.0, 4.5, 0.0), seed=0)
env.reset()
out = sys.argv[1]
"""

_SAME_FRAMES = """
g = np.arange(2.0, 8.0, 0.5)
lattice = np.stack(np.meshgrid(g, g), axis=-1).reshape(-1, 2)
ov = MapOverlay(heat_xy_m=lattice, heat_values=np.linspace(0.0, 30.0, len(lattice)),
                dots_xy_m=np.array([[2.0, 2.0], [9.0, 6.0]]), dots_values=np.array([5.0, 25.0]),
                paths=((np.array([[4.0, 4.5], [8.0, 6.0]]), (1.0, 0.2, 0.2)),), vmin=0.0, vmax=30.0)
with VideoRecorder(env.physics, out + "/inline.mp4", fps=10, width=64, height=48) as a, \\
        BackgroundVideo(env.physics, out + "/background.mp4", fps=10, width=64, height=48) as b:
    for k in range(5):
        env.step([0.5, 0.0, 0.4])
        pts = np.array([[4.0 + 0.3 * i, 4.5, 0.1] for i in range(k + 1)])
        markers = snr_markers(pts, np.arange(k + 1, dtype=float))
        a.capture(markers, ov)
        b.capture(markers, ov)
print(json.dumps({"frames": b.frames}))
"""

_BAD_FOLDER = """
blocker = out + "/a_file"
open(blocker, "w").close()
rec = BackgroundVideo(env.physics, blocker + "/video.mp4", width=64, height=48)
try:
    rec.capture()
    rec.close()
except RuntimeError as e:
    print(json.dumps({"error": str(e)})); sys.exit(0)
print(json.dumps({"error": None}))
"""

_DIES = """
rec = BackgroundVideo(env.physics, out + "/video.mp4", width=64, height=48)
for _ in range(3):
    env.step([0.5, 0.0, 0.0])
    rec.capture()
print(json.dumps({"worker_pid": rec._proc.pid}), flush=True)
os._exit(0)  # the run dies without closing its video
"""

_CUT_SHORT = """
import pickle, subprocess
setup = out + "/setup.pkl"
with open(setup, "wb") as f:
    pickle.dump((env.physics.model.ptr, out + "/video.mp4", 10.0, 64, 48), f)
worker = subprocess.Popen([sys.executable, "-m", "sim.video_worker", setup], stdin=subprocess.PIPE,
                          stdout=subprocess.PIPE, stderr=subprocess.PIPE)
ready = worker.stdout.readline().decode().strip()
d = env.physics.data.ptr
frame = pickle.dumps((np.array(d.qpos), np.array(d.mocap_pos), np.array(d.mocap_quat), (), None))
worker.stdin.write(frame + frame[: len(frame) // 2])  # the second message cut short, then the end of input
worker.stdin.close()
rc = worker.wait(timeout=120)
print(json.dumps({"ready": ready, "rc": rc, "stderr": worker.stderr.read().decode()[-500:], "setup_left": os.path.exists(setup)}))
"""


def _run(tmp_path: Path, body: str) -> dict:
    script = tmp_path / "script.py"
    script.write_text(textwrap.dedent(_PRELUDE.format(skip=SKIP_CODE) + body))
    env = {k: v for k, v in os.environ.items() if k not in ("MUJOCO_GL", "PYOPENGL_PLATFORM")}
    env["PYTHONPATH"] = str(ROOT) + os.pathsep + env.get("PYTHONPATH", "")
    res = subprocess.run([sys.executable, str(script), str(tmp_path)], cwd=ROOT, env=env, capture_output=True,
                         text=True, timeout=300)
    if res.returncode == SKIP_CODE:
        pytest.skip(f"no offscreen GL backend: {res.stdout.strip()}")
    assert res.returncode == 0, res.stderr[-3000:]
    return json.loads(res.stdout.strip().splitlines()[-1])


def _frames(path: Path) -> np.ndarray:
    import imageio.v2 as imageio

    reader = imageio.get_reader(str(path), format="FFMPEG")
    frames = np.stack(list(reader.iter_data()))  # [n, H, W, 3]
    reader.close()
    return frames


@pytest.mark.render
def test_background_frames_equal_inline_frames(tmp_path):
    assert _run(tmp_path, _SAME_FRAMES)["frames"] == 5
    inline, background = _frames(tmp_path / "inline.mp4"), _frames(tmp_path / "background.mp4")
    assert inline.shape == (5, 48, 128, 3) and inline.std() > 1.0
    assert np.any(inline[0] != inline[-1])  # the robot moved: the frames differ
    np.testing.assert_array_equal(background, inline)


@pytest.mark.render
def test_worker_error_reaches_the_run(tmp_path):
    error = _run(tmp_path, _BAD_FOLDER)["error"]
    assert error is not None and "did not start" in error and "a_file" in error


@pytest.mark.render
def test_worker_ends_with_a_dead_run(tmp_path):
    pid = _run(tmp_path, _DIES)["worker_pid"]
    deadline = time.monotonic() + 60.0
    while time.monotonic() < deadline:
        try:
            os.kill(pid, 0)
        except ProcessLookupError:
            break
        with open(f"/proc/{pid}/stat") as f:  # a zombie (exited, not yet reaped by init) counts as ended
            if f.read().split(") ", 1)[1].startswith("Z"):
                break
        time.sleep(0.2)
    else:
        os.kill(pid, 9)
        pytest.fail("the video worker outlived its run by 60 s")
    # it stops at once, so it may have rendered none of the frames (no file); a file it wrote decodes
    if (tmp_path / "video.mp4").exists():
        frames = _frames(tmp_path / "video.mp4")
        assert frames.shape[1:] == (48, 128, 3) and len(frames) <= 3


@pytest.mark.render
def test_worker_closes_the_video_on_a_message_cut_short(tmp_path):
    info = _run(tmp_path, _CUT_SHORT)
    assert info["ready"] == "ready" and info["rc"] == 0, info["stderr"]
    assert not info["setup_left"]  # the worker removed its setup file
    if (tmp_path / "video.mp4").exists():  # at most the whole first frame
        assert len(_frames(tmp_path / "video.mp4")) <= 1
