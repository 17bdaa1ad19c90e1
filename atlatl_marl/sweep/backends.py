"""Where an experiment's cells run (local processes or a Ray cluster), and the folder lock that
keeps a second run of the same experiment out of its folder. The sweep and the league share them.
"""

from __future__ import annotations

import os
import sys
import threading
import time
from contextlib import contextmanager

from atlatl_marl.errors import UsageError
from atlatl_marl.files import LockHeld, exclusive_lock

#: Seconds between a local worker's checks that the parent process is still alive.
PARENT_CHECK_S = 1.0
BACKENDS = ("local", "ray")


@contextmanager
def folder_lock(folder: str, lock_file: str, what: str):
    """Hold the lock ``folder/lock_file`` (removed when let go); UsageError at once when another
    ``what`` holds it."""
    try:
        lock = exclusive_lock(os.path.join(folder, lock_file))
        lock.__enter__()
    except LockHeld:
        raise UsageError(f"another {what} is running in {folder}: wait for it, or use another --out") from None
    except OSError as exc:  # a read-only or full folder
        raise UsageError(f"cannot work in {folder}: {exc.strerror or exc}") from None
    try:
        yield
    finally:
        lock.__exit__(None, None, None)


def _end_with_parent(parent_pid: int) -> None:
    """A local worker's initializer: end this process when the parent is gone (killed, even with
    SIGKILL), instead of working on as an orphan."""
    def watch():
        while True:
            if os.getppid() != parent_pid:
                os._exit(1)
            time.sleep(PARENT_CHECK_S)

    threading.Thread(target=watch, name="end-with-parent", daemon=True).start()


def run_tasks(fn, tasks, backend: str = "local", workers: int = 1, ray_address: str | None = None):
    """Yield ``fn(task)`` for every task as each finishes: in this process (one worker), in local
    worker processes (one task each, ended with the parent), or as Ray tasks of one CPU each."""
    tasks = list(tasks)
    if not tasks:
        return
    if backend == "ray":
        try:
            import ray
        except ImportError:
            raise UsageError("backend ray needs Ray: pip install 'ray[default]'") from None
        if not ray.is_initialized():
            try:
                ray.init(address=ray_address, ignore_reinit_error=True, log_to_driver=False)
            except (ConnectionError, RuntimeError, ValueError) as exc:  # no cluster there, or a refusal
                reason = (str(exc).strip().splitlines() or [type(exc).__name__])[0][:160]
                where = f"at --ray-address {ray_address}" if ray_address else "could be started on this machine"
                raise UsageError(f"no Ray cluster {where}: {reason} (start one with `ray start --head`, "
                                 "or leave --ray-address out for a Ray of this machine)") from None
        remote = ray.remote(num_cpus=1)(fn)
        pending = [remote.remote(t) for t in tasks]
        while pending:
            done, pending = ray.wait(pending, num_returns=1)
            yield ray.get(done[0])
    elif workers <= 1:
        for t in tasks:
            yield fn(t)
    else:
        yield from _local_processes(fn, tasks, workers)


def _local_processes(fn, tasks, workers: int):
    """``fn(task)`` on ``workers`` spawned processes, a fresh one a task where Python allows it.

    Not ``multiprocessing.Pool``: its workers are daemonic, and a daemonic process may not start
    processes of its own, as a cell learning from a teacher does (its collection workers). On an
    early exit (an error, Ctrl-C) the running cells are ended, not waited for."""
    import multiprocessing as mp
    from concurrent.futures import ProcessPoolExecutor, as_completed

    fresh = {"max_tasks_per_child": 1} if sys.version_info >= (3, 11) else {}
    pool = ProcessPoolExecutor(workers, mp_context=mp.get_context("spawn"), initializer=_end_with_parent,
                               initargs=(os.getpid(),), **fresh)
    finished = False
    try:
        futures = [pool.submit(fn, t) for t in tasks]
        for future in as_completed(futures):
            yield future.result()
        finished = True
    finally:
        if not finished:
            processes = list((getattr(pool, "_processes", None) or {}).values())
            pool.shutdown(wait=False, cancel_futures=True)
            for process in processes:
                process.terminate()
        pool.shutdown(wait=True)
