"""Process pools that die with their parent and leave Ctrl-C to it (:func:`pool_map`): the
benchmark runner's local executor, Table 2's groups and ``matap train``'s parallel teacher data
(``--teacher-workers``)."""

from __future__ import annotations

import os
import time
from collections.abc import Iterator
from concurrent.futures import FIRST_COMPLETED, ProcessPoolExecutor, wait

from matap.interrupts import kill_tree


def _worker_init(parent: int) -> None:
    """In each pool worker: die with the parent, and leave Ctrl-C to the parent."""
    import signal

    signal.signal(signal.SIGINT, signal.SIG_IGN)
    signal.signal(signal.SIGTERM, signal.SIG_DFL)
    die_with_parent(parent)


def die_with_parent(parent: int) -> None:
    """Make this process end when process ``parent`` (its parent) ends, even by SIGKILL.

    Linux: ``prctl(PR_SET_PDEATHSIG, SIGKILL)``; elsewhere a daemon thread that watches the
    parent pid.
    """
    import signal
    import sys
    import threading

    if sys.platform.startswith("linux"):
        try:
            import ctypes

            libc = ctypes.CDLL(None, use_errno=True)
            if libc.prctl(1, int(signal.SIGKILL), 0, 0, 0) == 0:  # PR_SET_PDEATHSIG
                if os.getppid() != parent:  # the parent died before prctl
                    os._exit(1)
                return
        except (OSError, AttributeError):
            pass

    def watch() -> None:
        while os.getppid() == parent:
            time.sleep(0.5)
        os._exit(1)

    threading.Thread(target=watch, daemon=True).start()


def pool_map(fn, arg_tuples: list[tuple], workers: int) -> Iterator:
    """``fn(*args)`` for each tuple in a process pool, results in completion order, with at most
    2 jobs per worker queued (so an interrupt loses little); never more workers than jobs.

    The workers ignore Ctrl-C and die with this process (even by SIGKILL); when the caller stops
    early (an interrupt, an error, or closing the generator), the workers and the processes they
    started are killed at once and the jobs in flight are lost (no result for them).
    """
    arg_tuples = list(arg_tuples)
    workers = max(1, min(int(workers), len(arg_tuples)))  # never more processes than jobs
    pool = ProcessPoolExecutor(max_workers=workers, initializer=_worker_init,
                               initargs=(os.getpid(),))
    finished_ok = False
    try:
        it = iter(arg_tuples)
        pending = set()
        for args in it:
            pending.add(pool.submit(fn, *args))
            if len(pending) >= 2 * workers:
                break
        while pending:
            finished, pending = wait(pending, return_when=FIRST_COMPLETED)
            for fut in finished:
                yield fut.result()
                nxt = next(it, None)
                if nxt is not None:
                    pending.add(pool.submit(fn, *nxt))
        finished_ok = True
    finally:
        if finished_ok:
            pool.shutdown(wait=True)
        else:
            import signal
            import threading

            main = threading.current_thread() is threading.main_thread()
            old_int = signal.signal(signal.SIGINT, signal.SIG_IGN) if main else None
            try:  # a second Ctrl-C must not cut the clean-up short
                procs = list(getattr(pool, "_processes", {}) or {})  # private, the only handle
                for pid in procs:
                    kill_tree(pid)
                pool.shutdown(wait=False, cancel_futures=True)
            finally:
                if main:
                    signal.signal(signal.SIGINT, old_int)
