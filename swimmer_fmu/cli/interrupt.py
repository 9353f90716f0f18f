"""Ctrl-C and SIGTERM on the command lines: one way to stop, one exit code each.

SIGINT (Ctrl-C) and SIGTERM (a job manager's or ``kill``'s request) both raise
:class:`KeyboardInterrupt` in the main thread, so one ``except KeyboardInterrupt``
keeps the finished work of ``simulate``, ``sweep`` and ``python -m swimmer_fmu.paper``.
The exit code is the shell's for a death by that signal, 128 + its number: 130 for
SIGINT, 143 for SIGTERM, so a script or a scheduler can tell which one it was.
"""

from __future__ import annotations

import contextlib
import signal

__all__ = ["Interruption", "stop_on_signals", "EXIT_SIGINT", "EXIT_SIGTERM"]

EXIT_SIGINT = 128 + signal.SIGINT     # 130
EXIT_SIGTERM = 128 + signal.SIGTERM   # 143

_NAMES = {signal.SIGINT: "Ctrl-C (SIGINT)", signal.SIGTERM: "SIGTERM"}


class Interruption:
    """Which signal stopped the command (None until one arrives)."""

    def __init__(self):
        self.signum = None

    @property
    def exit_code(self):
        """128 + the signal's number (130 when the interruption came from elsewhere)."""
        return 128 + (self.signum if self.signum is not None else signal.SIGINT)

    @property
    def name(self):
        return _NAMES.get(self.signum, "Ctrl-C (SIGINT)")

    def explains(self, exc):
        """Whether the exception ``exc`` is the interruption: a KeyboardInterrupt, or
        any exception once a signal has arrived. The KeyboardInterrupt the handler
        raises can come back wrapped by the code it landed in: inside a callback from
        compiled code numba turns it into a ``SystemError`` whose cause it is."""
        return isinstance(exc, KeyboardInterrupt) or self.signum is not None


@contextlib.contextmanager
def stop_on_signals():
    """Within the block, SIGINT and SIGTERM raise KeyboardInterrupt once; yields the
    :class:`Interruption` that records which.

    A second signal while the finished work is being written is ignored: raising
    again would abandon that writing half-way (the files are written atomically, so
    it would lose them rather than corrupt them). SIGKILL still ends the process.
    Outside the main thread, where Python cannot install handlers, signals are left
    as they are.
    """
    seen = Interruption()

    def _handler(signum, frame):
        if seen.signum is None:
            seen.signum = signum
            raise KeyboardInterrupt

    previous = {}
    try:
        for sig in (signal.SIGINT, signal.SIGTERM):
            previous[sig] = signal.signal(sig, _handler)
    except ValueError:                 # not the main thread
        pass
    try:
        yield seen
    finally:
        for sig, handler in previous.items():
            if handler is not None:    # None: a handler installed outside Python
                signal.signal(sig, handler)
