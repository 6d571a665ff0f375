"""Worker processes that leave interrupts to their parent: one pool for the fits' bins and the
fit figures.

Ctrl-C (SIGINT, sent to the whole process group) is ignored in the workers and SIGTERM kills
them, so an interrupt reaches the parent alone, which terminates the workers at once and
propagates it (the command then prints one line and exits 130; see scatterlib.cli). Without
this, every worker would print its own KeyboardInterrupt traceback.
"""

from __future__ import annotations

import multiprocessing as mp
import signal
from concurrent.futures import ProcessPoolExecutor

from scatterlib.errors import ScatterlibError


def fork_available() -> bool:
    """Whether worker processes can be forked (they then inherit the parent's module state)."""
    return "fork" in mp.get_all_start_methods()


def _quiet_worker(initializer, initargs):
    signal.signal(signal.SIGINT, signal.SIG_IGN)
    signal.signal(signal.SIGTERM, signal.SIG_DFL)  # the parent's handler, inherited by fork, would raise here
    if initializer is not None:
        initializer(*initargs)


def stop_pool(ex: ProcessPoolExecutor) -> None:
    """Stop a process pool now: drop the queued tasks and terminate the running workers."""
    procs = list((getattr(ex, "_processes", None) or {}).values())  # shutdown() forgets them
    ex.shutdown(wait=False, cancel_futures=True)
    for proc in procs:
        proc.terminate()
    for proc in procs:
        proc.join(5)
    ex.shutdown(wait=True)


def map_in_workers(fn, tasks, jobs: int, initializer=None, initargs=(), what: str = "worker"):
    """Yield ``fn(task)`` for every task, in order, from ``jobs`` worker processes (forked where
    the platform can, else spawned: then ``fn``, the tasks and the initializer must pickle).

    An interrupt (KeyboardInterrupt, or SIGTERM where the command turned it into one) or any
    error in the parent, also one raised by ``fn`` in a worker, stops the workers at once and
    propagates; so does closing the generator (call ``close()`` in a ``finally`` where the
    caller can be interrupted between two results).

    Raises:
        ScatterlibError: a worker process died (killed from outside); ``what`` names it.
    """
    from concurrent.futures.process import BrokenProcessPool

    ctx = mp.get_context("fork" if fork_available() else "spawn")
    ex = ProcessPoolExecutor(jobs, mp_context=ctx, initializer=_quiet_worker, initargs=(initializer, initargs))
    try:
        yield from ex.map(fn, tasks, chunksize=1)
    except BrokenProcessPool:
        stop_pool(ex)
        raise ScatterlibError(f"a {what} process died (killed from outside?)") from None
    except BaseException:
        stop_pool(ex)
        raise
    ex.shutdown(wait=True)
