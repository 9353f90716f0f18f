"""Stopping a run on SIGINT or SIGTERM between two FMU steps.

Python's own SIGINT handler raises ``KeyboardInterrupt`` wherever the interpreter
is when the signal lands, and during a co-simulation that is almost always inside
the FMU's ``doStep``: the ChiralSwimmer FMU runs Python code (pythonfmu), whose C
wrapper catches the exception, logs it as fatal and returns an error status. The
runner then rolls the step back and retries it (:mod:`controllers.runner`), so the
interrupt is lost. :class:`StopSignals` instead only notes the signal; the runner
asks :meth:`StopSignals.check` before every communication step, which raises
:class:`Interrupted` outside the FMU, with the FMU at its last communication point.
"""

from __future__ import annotations

import signal
import threading

__all__ = ["Interrupted", "StopSignals"]

_SIGNALS = (signal.SIGINT, signal.SIGTERM)


class Interrupted(Exception):
    """A stop signal arrived; raised between FMU steps.

    Attributes
    ----------
    signum : int
    name : str
        ``"SIGINT"`` or ``"SIGTERM"``.
    exit_status : int
        The shell's convention, 128 + signal number (130, 143).
    """

    def __init__(self, signum):
        self.signum = int(signum)
        self.name = signal.Signals(self.signum).name
        self.exit_status = 128 + self.signum
        super().__init__(f"interrupted by {self.name}")


class StopSignals:
    """Context manager: SIGINT and SIGTERM are noted instead of acting at once.

    The first signal is noted and the previous handlers are put back, so that a
    second one acts as usual (e.g. ``KeyboardInterrupt``) if the run does not stop.
    A signal the process was started to ignore (``nohup``, a background job) stays
    ignored. Outside the main thread (where Python cannot set handlers) nothing is
    installed and :meth:`check` never raises.
    """

    def __init__(self, signals=_SIGNALS):
        self.signals = tuple(signals)
        self.signum = None
        self._previous = {}

    def __enter__(self):
        if threading.current_thread() is threading.main_thread():
            for sig in self.signals:
                old = signal.getsignal(sig)
                if old is not signal.SIG_IGN:
                    self._previous[sig] = old
                    signal.signal(sig, self._note)
        return self

    def __exit__(self, *exc):
        self._restore()

    def _note(self, signum, frame):
        if self.signum is None:
            self.signum = signum
        self._restore()

    def _restore(self):
        previous, self._previous = self._previous, {}
        for sig, old in previous.items():
            signal.signal(sig, old if old is not None else signal.SIG_DFL)

    @property
    def requested(self):
        """True once a stop signal arrived."""
        return self.signum is not None

    def check(self):
        """Raise :class:`Interrupted` if a stop signal arrived."""
        if self.signum is not None:
            raise Interrupted(self.signum)
