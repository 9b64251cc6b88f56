"""Where a sweep's runs execute: one run (``execute_run``), a local pool of spawned processes
(``run_local``) and Ray tasks (``run_ray``); both stop on ``KeyboardInterrupt`` within
``STOP_GRACE_S``, the running runs writing their folders marked "interrupted".

Local workers are processes of their own that die with the sweep, even when it is killed with
SIGKILL (``scenarios.interrupts.die_with_parent``).
"""

from __future__ import annotations

import os
import signal
import time
import traceback
from collections.abc import Callable, Sequence
from pathlib import Path
from typing import Any

from scenarios._quiet import quiet_libraries
from scenarios.interrupts import die_with_parent, stop_signals_interrupt
from scenarios.run_folder import RunFolderError, run_status, write_error_run
from scenarios.run_spec import RunSpec
from scenarios.summary import RunStatus

_STOP_SIGNALS = {signal.SIGINT, signal.SIGTERM, signal.SIGHUP}
STOP_GRACE_S = 10.0  # after a stop, running runs get this long to write their folders [s wall]
_POLL_S = 0.5  # how often the local pool looks at its workers [s wall]


def execute_run(spec: RunSpec) -> dict:
    """Load and run one grid point; any failure is written as an error run folder, never raised."""
    quiet_libraries()
    from scenarios.loader import load_scenario
    from scenarios.runner import run_scenario

    t0 = time.perf_counter()
    try:
        scenario = load_scenario(spec.scenario, spec.all_overrides())
        summary = run_scenario(scenario, spec.out_dir, video=spec.video, rerun=spec.rerun, overwrite=True)
        return {"run_id": spec.run_id, "status": summary.status, "wall_time_s": time.perf_counter() - t0}
    except RunFolderError as e:  # another writer holds the folder: leave it alone
        return {"run_id": spec.run_id, "status": RunStatus.error, "error": str(e), "wall_time_s": time.perf_counter() - t0}
    except Exception as e:  # noqa: BLE001 - a failing run must not stop the sweep
        write_error_run(spec.out_dir, e, traceback.format_exc(), spec.run_id, spec.identity())
        return {"run_id": spec.run_id, "status": RunStatus.error, "error": f"{type(e).__name__}: {e}",
                "wall_time_s": time.perf_counter() - t0}


def run_local(todo: Sequence[RunSpec], n_workers: int, done: Callable[[dict], None]) -> None:
    if n_workers == 1 or len(todo) == 1:  # in-process: no spawning, easier to debug
        for spec in todo:
            try:
                res = execute_run(spec)
            except KeyboardInterrupt:  # run_scenario wrote the folder marked interrupted
                done(_stopped_result(spec))
                raise
            done(res)
        return
    _LocalPool(n_workers).run(todo, done)


def _stopped_result(spec: RunSpec) -> dict:
    """The result of a run stopped by the sweep: what its folder says ("interrupted" when it got
    that far), or "interrupted" for a run whose process died before writing one."""
    status = run_status(Path(spec.out_dir))
    return {"run_id": spec.run_id, "status": status if status is not None else RunStatus.interrupted}


def _worker_main(spec: RunSpec, conn, parent_pid: int) -> None:
    """A local worker: one run, its result sent back on ``conn``. The sweep stops it with SIGTERM
    (handled like Ctrl-C); a Ctrl-C at the terminal reaches the sweep, which decides."""
    signal.signal(signal.SIGINT, signal.SIG_IGN)
    signal.pthread_sigmask(signal.SIG_UNBLOCK, _STOP_SIGNALS)  # blocked by the sweep while it started us
    die_with_parent(parent_pid)
    with stop_signals_interrupt():
        try:
            res = execute_run(spec)
        except KeyboardInterrupt:
            res = _stopped_result(spec)
    try:
        conn.send(res)
    except BrokenPipeError:  # the sweep is gone (killed); the run folder holds the result
        pass
    conn.close()


class _LocalPool:
    """At most ``n_workers`` runs at once, each in a spawned process of its own (a crash, a leak or
    a kill touches one run), stopped and reaped by the sweep; none outlives it."""

    def __init__(self, n_workers: int):
        import multiprocessing as mp

        self._ctx = mp.get_context("spawn")
        self._n = n_workers
        self._running: dict[int, tuple[Any, Any, RunSpec]] = {}  # sentinel -> (process, pipe, spec)

    def run(self, todo: Sequence[RunSpec], done: Callable[[dict], None]) -> None:
        from multiprocessing.connection import wait as wait_any

        queue = list(todo)
        try:
            while queue or self._running:
                while queue and len(self._running) < self._n:
                    self._start(queue.pop(0))
                for sentinel in wait_any(list(self._running), timeout=_POLL_S):
                    done(self._reap(sentinel, stopping=False))
        except KeyboardInterrupt:
            self._stop(done)
            raise
        finally:
            for proc, _, _ in self._running.values():  # only after an unexpected error
                proc.kill()

    def _start(self, spec: RunSpec) -> None:
        recv, send = self._ctx.Pipe(duplex=False)
        proc = self._ctx.Process(target=_worker_main, args=(spec, send, os.getpid()), name=f"seeker-run {spec.run_id}")
        # a Ctrl-C between starting a worker and registering it would leave it unstopped
        signal.pthread_sigmask(signal.SIG_BLOCK, _STOP_SIGNALS)
        try:
            proc.start()
            self._running[proc.sentinel] = (proc, recv, spec)
        finally:
            signal.pthread_sigmask(signal.SIG_UNBLOCK, _STOP_SIGNALS)
        send.close()

    def _reap(self, sentinel: int, stopping: bool) -> dict:
        proc, conn, spec = self._running.pop(sentinel)
        proc.join()
        try:
            res = conn.recv() if conn.poll() else None
        except (EOFError, OSError):
            res = None
        conn.close()
        if res is not None:
            return res
        if stopping:
            return _stopped_result(spec)
        err = RuntimeError(f"worker process exited with code {proc.exitcode} before reporting")
        write_error_run(spec.out_dir, err, "", spec.run_id, spec.identity())
        return {"run_id": spec.run_id, "status": RunStatus.error, "error": f"worker died: {err}"}

    def _stop(self, done: Callable[[dict], None]) -> None:
        """SIGTERM to every running run, up to ``STOP_GRACE_S`` for their folders; a second Ctrl-C
        (or the deadline) kills what is left."""
        from multiprocessing.connection import wait as wait_any

        for proc, _, _ in self._running.values():
            if proc.is_alive():
                os.kill(proc.pid, signal.SIGTERM)
        deadline = time.monotonic() + STOP_GRACE_S
        try:
            while self._running and time.monotonic() < deadline:
                for sentinel in wait_any(list(self._running), timeout=min(_POLL_S, max(0.0, deadline - time.monotonic()))):
                    done(self._reap(sentinel, stopping=True))
        except KeyboardInterrupt:
            pass
        for sentinel, (proc, _, _) in list(self._running.items()):
            proc.kill()
            done(self._reap(sentinel, stopping=True))


def run_ray(todo: Sequence[RunSpec], n_workers: int, address: str | None, done: Callable[[dict], None]) -> None:
    import ray

    started_here = not ray.is_initialized()
    if started_here:
        import logging

        kwargs: dict[str, Any] = {"ignore_reinit_error": True, "log_to_driver": False, "include_dashboard": False,
                                  "logging_level": logging.WARNING}
        if address:
            ray.init(address=address, **kwargs)
        else:
            ray.init(num_cpus=n_workers, **kwargs)
    try:
        remote = ray.remote(num_cpus=1, max_retries=0)(execute_run)
        pending = {remote.remote(spec): spec for spec in todo}
        try:
            while pending:
                ready, _ = ray.wait(list(pending), num_returns=1)
                for ref in ready:
                    spec = pending.pop(ref)
                    try:
                        done(ray.get(ref))
                    except Exception as e:  # noqa: BLE001 - the task or its worker failed
                        write_error_run(spec.out_dir, e, traceback.format_exc(), spec.run_id, spec.identity())
                        done({"run_id": spec.run_id, "status": RunStatus.error, "error": f"ray task failed: {type(e).__name__}: {e}"})
        except KeyboardInterrupt:
            _stop_ray(ray, pending, done)
            raise
    finally:
        if started_here:
            ray.shutdown()


def _stop_ray(ray, pending: dict, done: Callable[[dict], None]) -> None:
    """Cancel every task (a running one gets KeyboardInterrupt and writes its folder marked
    interrupted), wait up to ``STOP_GRACE_S``, then force the ones still running; queued tasks stay
    not started."""
    for ref in pending:
        ray.cancel(ref, force=False)
    try:
        _, left = ray.wait(list(pending), num_returns=len(pending), timeout=STOP_GRACE_S)
    except KeyboardInterrupt:
        left = list(pending)
    for ref in left:  # a force-cancel of a finished task trips a check inside Ray: only the live ones
        ray.cancel(ref, force=True)
    for spec in pending.values():
        if run_status(Path(spec.out_dir)) == RunStatus.interrupted:
            done(_stopped_result(spec))
