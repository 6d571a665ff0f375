"""Command-line entry point: ``scatterlib <command> ...``.

Each command lives in its own module under ``scatterlib/cli/`` and exposes
``register(subparsers)``, which adds its parser and sets ``func`` (a callable
taking the parsed arguments and returning an exit status).
Every user error is raised as :class:`scatterlib.errors.ScatterlibError` and
printed here as a single line; no traceback reaches the user.
"""

from __future__ import annotations

import argparse
import importlib
import sys

from scatterlib import __version__
from scatterlib.errors import ScatterlibError

# One module per command, in the order shown by --help.
COMMANDS = [
    "simulate",
    "inspect",
    "merge",
    "fit",
    "validate",
    "summarize",
    "study",
    "render",
    "model",
]


class OneLineParser(argparse.ArgumentParser):
    """ArgumentParser whose errors are one line, without the usage block.

    The message names the command (``simulate: argument --g: ...``) but not the program:
    :func:`main` already prints ``scatterlib: error:`` in front of it.
    """

    def error(self, message):  # noqa: D401 - argparse API
        command = self.prog.removeprefix("scatterlib").strip()
        raise ScatterlibError(f"{command}: {message}" if command else message)


def build_parser() -> argparse.ArgumentParser:
    parser = OneLineParser(prog="scatterlib", description=__doc__.splitlines()[0])
    parser.add_argument("--version", action="version", version=f"scatterlib {__version__}")
    sub = parser.add_subparsers(dest="command", metavar="COMMAND", parser_class=OneLineParser)
    sub.required = True
    for name in COMMANDS:
        importlib.import_module(f"scatterlib.cli.{name}").register(sub)
    return parser


# Interrupts. A KeyboardInterrupt raised by a signal handler while Python runs a finalizer or a
# weakref callback (h5py frees its objects through them all the time) is printed as "Exception
# ignored" and lost: the command would then run to its end. So the handlers below also re-raise
# it every REARM_S seconds (SIGALRM) until main() has caught it, and the lost ones are not
# printed (sys.unraisablehook).
REARM_S = 0.2
_pending = False       # a signal arrived and main() has not caught its KeyboardInterrupt yet


def _terminate(signum, frame):  # noqa: ARG001 - signal handler signature
    import signal

    global _pending
    _pending = True
    signal.setitimer(signal.ITIMER_REAL, REARM_S)
    raise KeyboardInterrupt


def _disarm() -> None:
    """Stop the re-raise timer (its SIGALRM would kill the process once Python, exiting, has
    reset the handlers)."""
    import signal

    signal.setitimer(signal.ITIMER_REAL, 0)


def _again(signum, frame):  # noqa: ARG001 - signal handler signature
    if _pending:
        _terminate(signum, frame)


def _quiet_lost_interrupts(unraisable, _default=sys.unraisablehook):
    if unraisable.exc_type is not None and issubclass(unraisable.exc_type, KeyboardInterrupt):
        return  # re-raised by _again
    _default(unraisable)


def unwind_on_sigterm() -> None:
    """Let SIGTERM (snakemake or a cluster stopping a job) unwind like Ctrl-C, so the atomic
    writers remove their temporary files; and make SIGINT and SIGTERM reliable (see above).
    For single-process commands only: a process pool would wait for its workers instead of
    stopping."""
    import signal

    if signal.getsignal(signal.SIGTERM) is signal.SIG_DFL:
        signal.signal(signal.SIGTERM, _terminate)
    if signal.getsignal(signal.SIGINT) is signal.default_int_handler:
        signal.signal(signal.SIGINT, _terminate)
    if signal.getsignal(signal.SIGALRM) is signal.SIG_DFL:
        signal.signal(signal.SIGALRM, _again)
    sys.unraisablehook = _quiet_lost_interrupts


def main(argv: list[str] | None = None) -> int:
    global _pending
    from scatterlib.cli.interrupt import InterruptedAfter, exit_on_interrupt

    try:
        with exit_on_interrupt():          # nothing is written while the command is parsed
            args = build_parser().parse_args(argv)
        status = args.func(args)
    except BaseException as exc:
        # A signal arrived (_pending) or Ctrl-C reached us: whatever surfaced is the interrupt.
        # (C code that calls back into Python, such as h5py's iteration over dimension scales,
        # can turn the handler's KeyboardInterrupt into a SystemError or an error of its own.)
        if _pending or isinstance(exc, KeyboardInterrupt):
            _pending = False  # first, before any call: no re-raise from here on
            _disarm()
            written = str(exc) if isinstance(exc, InterruptedAfter) else "no output was written"
            print(f"scatterlib: interrupted; {written}", file=sys.stderr)
            return 130
        if isinstance(exc, ScatterlibError):
            print(f"scatterlib: error: {exc}", file=sys.stderr)
            return 2
        raise
    return int(status or 0)


if __name__ == "__main__":  # pragma: no cover
    sys.exit(main())
