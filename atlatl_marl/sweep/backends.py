"""Where an experiment's cells run (local processes or a Ray cluster), and the folder lock that
keeps a second run of the same experiment out of its folder. The sweep and the league share them.
"""

from __future__ import annotations

import os
import threading
import time
from contextlib import contextmanager

from atlatl_marl.errors import UsageError

#: Seconds between a local worker's checks that the parent process is still alive.
PARENT_CHECK_S = 1.0
BACKENDS = ("local", "ray")


@contextmanager
def folder_lock(folder: str, lock_file: str, what: str):
    """Hold the lock ``folder/lock_file``; UsageError at once when another ``what`` holds it."""
    try:
        import fcntl
    except ImportError:  # pragma: no cover - not POSIX: no lock
        yield
        return
    with open(os.path.join(folder, lock_file), "a") as handle:
        try:
            fcntl.flock(handle, fcntl.LOCK_EX | fcntl.LOCK_NB)
        except OSError:
            raise UsageError(f"another {what} is running in {folder}: wait for it, or use another --out") from None
        try:
            yield
        finally:
            fcntl.flock(handle, fcntl.LOCK_UN)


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
        import multiprocessing as mp

        with mp.get_context("spawn").Pool(workers, maxtasksperchild=1, initializer=_end_with_parent,
                                          initargs=(os.getpid(),)) as pool:
            yield from pool.imap_unordered(fn, tasks)
