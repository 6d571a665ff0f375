"""Interrupts that end a command at once while it has written nothing.

Python runs signal handlers in the main thread between bytecodes, so a Ctrl-C or SIGTERM
waits while the main thread is inside compiled code: numba compiling the renderer's kernels
(minutes on a loaded machine, inside LLVM, where an exception must not land) or a kernel
call. :func:`exit_on_interrupt` instead routes SIGINT/SIGTERM through
``signal.set_wakeup_fd`` (written by the C-level handler, in whatever thread) to a watcher
thread, which prints one line and ends the process with ``os._exit``: it needs the GIL only
briefly, which numba's compiler (LLVM through ctypes) and ``nogil`` kernels release. Only for
phases that have written nothing: files are written after the context ends, where an
interrupt unwinds as KeyboardInterrupt (the atomic writers then remove their temporary files).
Not a module of a command (not in ``scatterlib.cli.COMMANDS``).
"""

from __future__ import annotations

import contextlib
import os
import signal
import threading

MESSAGE = "scatterlib: interrupted; no output was written"
STATUS = 130
_SIGNALS = (signal.SIGINT, signal.SIGTERM)


class InterruptedAfter(KeyboardInterrupt):
    """An interrupt after a command had written some of its outputs; its text says which
    (the command's one line then reads "scatterlib: interrupted; <text>")."""


@contextlib.contextmanager
def exit_on_interrupt(message: str = MESSAGE, status: int = STATUS):
    """While active, SIGINT and SIGTERM end the process at once with ``message`` on stderr
    and exit status ``status``. A signal that the watcher has not acted on when the context
    ends is raised as KeyboardInterrupt there. Does nothing outside the main thread."""
    if threading.current_thread() is not threading.main_thread():
        yield
        return
    r, w = os.pipe()
    os.set_blocking(w, False)
    got: list[int] = []
    stop = threading.Event()

    def watch() -> None:
        try:
            data = os.read(r, 1)
        except OSError:
            return
        if stop.is_set() or not data:
            return
        os.write(2, (message + "\n").encode())
        os._exit(status)

    old = {s: signal.signal(s, lambda num, frame: got.append(num)) for s in _SIGNALS}
    old_fd = signal.set_wakeup_fd(w, warn_on_full_buffer=False)
    watcher = threading.Thread(target=watch, name="scatterlib-interrupt", daemon=True)
    watcher.start()
    try:
        yield
    finally:
        stop.set()
        signal.set_wakeup_fd(old_fd)
        for s in _SIGNALS:
            signal.signal(s, old[s])
        with contextlib.suppress(OSError):
            os.write(w, b"\0")           # wake the watcher so that it ends
        watcher.join()
        os.close(r)
        os.close(w)
    if got:
        raise KeyboardInterrupt
