"""A run's video rendered beside the simulation, in a worker process: the run sends each frame's
state (joint positions, mocap poses) and overlays, the worker recomputes the kinematics, renders
and encodes (``sim.render.FrameRenderer``, ``sim.render.open_mp4``), so on two or more cores the
run waits only for copying a frame's state into a queue. The frames are the ones
``sim.render.VideoRecorder`` renders in-process.

The worker (``python -m sim.video_worker SETUP``) reads the model and the video's settings from
the pickle file SETUP (and removes it), then pickled messages on stdin: one state per frame, then
``None`` (finish every frame sent, close the mp4).
It answers ``ready`` (or ``error <kind>: <message>``) on stdout once its renderer and encoder
exist. It ignores terminal signals (the run stops it): the end of its input without ``None``
means the run died, and it closes the mp4 with the frames rendered so far and exits.
"""

from __future__ import annotations

import fcntl
import os
import pickle
import queue
import signal
import subprocess
import sys
import tempfile
import threading
from collections.abc import Sequence
from pathlib import Path

import numpy as np

from sim.map_overlay import MapOverlay
from sim.render import Marker, RenderUnavailable

_ROOT = Path(__file__).resolve().parents[1]  # the folder holding the sim package, for the worker's imports
_READY = "ready"
_CLOSE_WAIT_S = 60.0  # a closing worker may still have this long, plus _CLOSE_WAIT_PER_FRAME_S per frame sent
_CLOSE_WAIT_PER_FRAME_S = 1.0
_PIPE_BYTES = 1 << 20  # the pipe to the worker holds tens of frames' states: the run does not wait on a busy worker
# frames queued on each side of the pipe: beyond them the run waits, so a closing (or
# interrupted) run waits seconds, not minutes, for the frames still to render
_QUEUE_FRAMES = 64


class BackgroundVideo:
    """Records frames of ``physics`` into an mp4 at ``path`` through a worker process; the same
    interface as ``sim.render.VideoRecorder`` except that ``capture`` returns nothing.

    A sender thread pickles the frames into the worker's pipe, so a signal (Ctrl-C) that interrupts
    the run never cuts a message short and the run does not wait for the worker to start.
    Raises ``ValueError`` for a bad path or fps (at once), ``RenderUnavailable`` where the worker
    cannot render and ``RuntimeError`` when it fails (at a later ``capture`` or at ``close``)."""

    def __init__(self, physics, path: str | Path, fps: float = 20.0, width: int = 480, height: int = 360):
        self.path = Path(path)
        if not fps > 0:
            raise ValueError(f"fps must be positive, got {fps!r}")
        if self.path.suffix.lower() != ".mp4":
            raise ValueError(f"video path must end in .mp4, got {self.path}")
        self._data = physics.data.ptr
        self._stderr = tempfile.TemporaryFile()
        # the model goes by file: through the pipe it would wait for the worker's imports
        with tempfile.NamedTemporaryFile("wb", suffix=".model.pkl", delete=False) as f:
            pickle.dump((physics.model.ptr, str(self.path), float(fps), int(width), int(height)), f,
                        protocol=pickle.HIGHEST_PROTOCOL)
        self._setup = Path(f.name)
        env = dict(os.environ, PYTHONPATH=os.pathsep.join(filter(None, [str(_ROOT), os.environ.get("PYTHONPATH")])))
        self._proc = subprocess.Popen([sys.executable, "-m", "sim.video_worker", str(self._setup)], stdin=subprocess.PIPE,
                                      stdout=subprocess.PIPE, stderr=self._stderr, env=env)
        try:
            fcntl.fcntl(self._proc.stdin.fileno(), fcntl.F_SETPIPE_SZ, _PIPE_BYTES)
        except OSError:  # above the system's pipe-max-size: the default pipe works, with more waiting
            pass
        self._outbox: queue.Queue = queue.Queue(maxsize=_QUEUE_FRAMES)
        self._failure: Exception | None = None  # set by the sender thread when the worker fails
        self._sender = threading.Thread(target=self._send_all, name="video-sender", daemon=True)
        self._sender.start()
        self._closed = False
        self.frames = 0

    def capture(self, markers: Sequence[Marker] = (), overlay: MapOverlay | None = None) -> None:
        """Queue the current state with ``markers`` and ``overlay`` (``FrameRenderer.render``) as the next frame."""
        d = self._data
        self._put((np.array(d.qpos), np.array(d.mocap_pos), np.array(d.mocap_quat), tuple(markers), overlay))
        self.frames += 1

    def close(self) -> Path:
        """Wait until the worker has written every frame and closed the mp4; returns its path."""
        if self._closed:
            return self.path
        self._closed = True
        try:
            self._put(None)
        except (RenderUnavailable, RuntimeError):
            pass  # the worker is gone: raised below
        try:
            rc = self._proc.wait(timeout=_CLOSE_WAIT_S + _CLOSE_WAIT_PER_FRAME_S * self.frames)
        except subprocess.TimeoutExpired:
            self._proc.kill()
            self._proc.wait()
            raise RuntimeError(f"the video worker did not finish {self.path} in time and was stopped") from None
        finally:
            self._sender.join(timeout=_CLOSE_WAIT_S)
            self._setup.unlink(missing_ok=True)  # the worker removes it once read; not where it failed first
        if self._failure is not None:
            raise self._failure
        if rc != 0:
            raise RuntimeError(f"the video worker failed writing {self.path} (exit status {rc}): {self._worker_message()}")
        return self.path

    def __enter__(self) -> BackgroundVideo:
        return self

    def __exit__(self, *exc) -> None:
        self.close()

    def _put(self, message) -> None:
        while True:  # never blocked for good on a full queue that a failed sender no longer empties
            if self._failure is not None:
                raise self._failure
            try:
                self._outbox.put(message, timeout=0.2)
                return
            except queue.Full:
                continue

    def _send_all(self) -> None:
        """The sender thread: wait for the worker's answer, then pipe every queued message, the final ``None`` included."""
        stdin = self._proc.stdin
        try:
            self._wait_ready()
            while True:
                message = self._outbox.get()
                pickle.dump(message, stdin, protocol=pickle.HIGHEST_PROTOCOL)
                stdin.flush()
                if message is None:
                    break
        except (BrokenPipeError, OSError):
            self._proc.wait()
            self._failure = RuntimeError(f"the video worker for {self.path} exited (status {self._proc.returncode}): "
                                         f"{self._worker_message()}")
        except (RenderUnavailable, RuntimeError) as err:
            self._failure = err
        finally:
            try:
                stdin.close()
            except OSError:
                pass  # a broken pipe: the worker is gone

    def _wait_ready(self) -> None:
        answer = self._proc.stdout.readline().decode().strip()
        self._proc.stdout.close()  # the worker answers once
        if answer == _READY:
            return
        self._proc.wait()
        kind, _, message = answer.removeprefix("error ").partition(": ")
        if kind == RenderUnavailable.__name__:
            raise RenderUnavailable(message)
        raise RuntimeError(f"the video worker for {self.path} did not start: {answer or self._worker_message()}")

    def _worker_message(self) -> str:
        self._stderr.seek(0)
        lines = self._stderr.read().decode(errors="replace").strip().splitlines()
        return lines[-1] if lines else "no message"


def _read_messages(stream, frames: queue.Queue, orphaned: threading.Event) -> None:
    """Move the run's messages into ``frames`` (so the run rarely waits on a full pipe); at the end
    of the input without the final ``None``, or at a message cut short (a run interrupted while
    sending), set ``orphaned``."""
    while True:
        try:
            message = pickle.load(stream)
        except EOFError:
            message = None
            orphaned.set()
        except Exception as err:  # noqa: BLE001 - a truncated message: stop as for a dead run
            print(f"video worker: input cut short ({type(err).__name__}: {err}); closing the video", file=sys.stderr)
            message = None
            orphaned.set()
        frames.put(message)
        if message is None:
            return


def main() -> int:
    """The worker: see the module docstring."""
    for sig in (signal.SIGINT, signal.SIGTERM, signal.SIGHUP):
        signal.signal(sig, signal.SIG_IGN)
    import mujoco

    from sim.render import FrameRenderer, open_mp4

    stdin, reply = sys.stdin.buffer, sys.stdout
    setup = Path(sys.argv[1])
    with setup.open("rb") as f:
        model, path, fps, width, height = pickle.load(f)
    setup.unlink()
    try:
        renderer = FrameRenderer(model, width, height)
        writer = open_mp4(path, fps)
    except Exception as err:  # noqa: BLE001 - the run raises it, by kind
        for stream in (reply, sys.stderr):
            print(f"error {type(err).__name__}: {err}", file=stream, flush=True)
        return 1
    print(_READY, file=reply, flush=True)
    os.dup2(sys.stderr.fileno(), sys.stdout.fileno())  # anything printed later goes with the errors, not into a pipe no one reads
    frames: queue.Queue = queue.Queue(maxsize=_QUEUE_FRAMES)
    orphaned = threading.Event()
    threading.Thread(target=_read_messages, args=(stdin, frames, orphaned), daemon=True).start()
    data = mujoco.MjData(model)
    try:
        while (message := frames.get()) is not None and not orphaned.is_set():
            qpos, mocap_pos, mocap_quat, markers, overlay = message
            data.qpos[:], data.mocap_pos[:], data.mocap_quat[:] = qpos, mocap_pos, mocap_quat
            mujoco.mj_fwdPosition(model, data)  # kinematics, cameras and lights: all a frame draws
            writer.append_data(renderer.render(data, markers, overlay))
    finally:
        writer.close()
        renderer.close()
    return 0


if __name__ == "__main__":
    sys.exit(main())
