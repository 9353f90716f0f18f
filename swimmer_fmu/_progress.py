"""Text progress on a stream for the command lines, without dependencies.

One bar, :class:`ProgressBar`, knows the stream: on a terminal it redraws one line
in place, elsewhere (a log file, a pipe) it writes whole lines, and a message line
first clears a drawn bar. Two reporters say what it shows and when:
:class:`StepProgress` the time steps of one run (``python -m swimmer_fmu
simulate``), :class:`SweepProgress` the points of a sweep (``sweep`` and the paper's
figures). The library itself prints nothing: only the command lines make these,
and they show them on a terminal only unless asked (:func:`progress_wanted`).
"""

from __future__ import annotations

import math
import sys
import time

__all__ = ["progress_wanted", "hms", "ProgressBar", "StepProgress", "SweepProgress"]

_BAR_WIDTH = 24


def progress_wanted(quiet=False, forced=False, stream=None):
    """Whether a command line shows progress on ``stream`` (default ``sys.stderr``).

    Never with ``quiet``; always with ``forced`` (``--progress``); otherwise only on a
    terminal, so that redirected output holds the results alone.
    """
    if quiet:
        return False
    if forced:
        return True
    stream = sys.stderr if stream is None else stream
    return bool(getattr(stream, "isatty", lambda: False)())


def hms(seconds):
    """``h:mm:ss`` of a duration in seconds; ``--:--:--`` when it is not known (inf, nan)."""
    if not math.isfinite(seconds):
        return "--:--:--"
    s = int(round(seconds))
    return f"{s // 3600:d}:{s // 60 % 60:02d}:{s % 60:02d}"


def _bar(fraction):
    """``[####    ]``: the filled part of the bar for ``fraction`` in [0, 1]."""
    return f"[{'#' * int(round(fraction * _BAR_WIDTH)):<{_BAR_WIDTH}}]"


class ProgressBar:
    """One line of progress on ``stream`` (stderr by default).

    Parameters
    ----------
    stream : file-like, optional
        Default ``sys.stderr``. A stream whose ``isatty()`` is true gets the bar
        redrawn in place; any other gets whole lines.
    enabled : bool
        False: nothing is written.
    clock : callable, optional
        Seconds as a float (default ``time.perf_counter``): the rates, the ETA and
        the pacing of the lines are measured with it, so a test can drive time.
    """

    def __init__(self, stream=None, enabled=True, clock=None):
        self.stream = sys.stderr if stream is None else stream
        self.enabled = enabled
        self.tty = bool(getattr(self.stream, "isatty", lambda: False)())
        self.clock = time.perf_counter if clock is None else clock
        self._drawn = False

    def draw(self, text):
        """Redraw the bar's line in place (terminal only; the caller flushes)."""
        self.stream.write("\r" + text + "\033[K")
        self._drawn = True

    def write_line(self, text):
        """Write ``text`` as a line of its own, clearing a drawn bar first."""
        if self.tty and self._drawn:
            self.stream.write("\r\033[K")
            self._drawn = False
        self.stream.write(text + "\n")
        self.stream.flush()

    def end_line(self):
        """End a drawn bar's line on a terminal, so that what follows starts afresh."""
        if self.tty and self._drawn:
            self.stream.write("\n")
            self._drawn = False
        self.stream.flush()

    def log(self, text):
        """Print a message line (clearing the bar first on a terminal)."""
        if self.enabled:
            self.write_line(text)

    def close(self):
        """End the bar's line on a terminal."""
        if self.enabled and self.tty and self._drawn:
            self.end_line()


class StepProgress(ProgressBar):
    """Progress of the time steps of one run.

    On a terminal the bar is redrawn in place (at most every ``interval`` s);
    otherwise one line is printed at each 10 % of the steps or every
    ``line_every`` s, whichever comes first, and one at each 10 % of the first
    step while it is cut into sub-steps (a cold start can take long).

    Parameters
    ----------
    total : int
        Expected number of steps.
    stream, enabled, clock
        See :class:`ProgressBar`.
    interval, line_every : float
        Seconds between terminal redraws / between plain lines (at most).
    """

    def __init__(self, total, stream=None, enabled=True, interval=0.1, line_every=60.0,
                 clock=None):
        super().__init__(stream, enabled, clock)
        self.total = max(int(total), 1)
        self.interval, self.line_every = interval, line_every
        self.start = self.clock()
        self.k = 0
        self.window = 50
        self._marks = [(0, self.start)]
        self._first_tenth = 0
        self._last_draw = -math.inf
        self._last_decile = 0

    def _eta(self, k, now):
        """Seconds left, from the rate of the steps after the first.

        The first step is left out as soon as there is a second: it can cost many
        times a periodic step (the field switching on), and an average that includes
        it overestimates the time left badly.
        """
        marks = self._marks
        ref = [m for m in marks if m[0] >= 1] if k >= 2 else marks
        if len(ref) < 2:
            ref = marks
        (k0, t0), (k1, t1) = ref[0], ref[-1]
        if k1 <= k0 or t1 <= t0:
            return math.inf
        return (self.total - k) * (t1 - t0) / (k1 - k0)

    def line(self, k, sim_time, stage=""):
        """The progress line after ``k`` steps at simulated time ``sim_time`` (s)."""
        now = self.clock()
        elapsed = now - self.start
        # inside the first step (a cut cold start) its pace says nothing of the rest
        eta = self._eta(k, now) if k >= 1 else math.inf
        frac = min(k / self.total, 1.0)
        return (f"{_bar(frac)} {100 * frac:3.0f}% step {int(k)}/{self.total}"
                f"{'  ' + stage if stage else ''}  t = {sim_time:.4e} s  "
                f"elapsed {hms(elapsed)}  ETA {hms(eta)}")

    def update(self, k, sim_time, stage=""):
        """Report that ``k`` steps are done and the simulated time is ``sim_time`` (s)."""
        self.k = k
        if not self.enabled:
            return
        now = self.clock()
        marks = self._marks
        if marks[-1][0] != k:
            marks.append((k, now))
            if len(marks) > self.window + 2:    # keep mark 1 (the end of the first step)
                del marks[2:len(marks) - self.window]
        if self.tty:
            if now - self._last_draw >= self.interval or k >= self.total:
                self.draw(self.line(k, sim_time, stage))
                self.stream.flush()
                self._last_draw = now
            return
        decile = int(10 * k / self.total)
        first_tenth = int(10 * k) if k < 1 else 10     # inside the first step
        if first_tenth > self._first_tenth:
            self._first_tenth = first_tenth
            if k < 1:
                self.write_line(self.line(k, sim_time, stage))
                self._last_draw = now
                return
        if decile > self._last_decile or now - self._last_draw >= self.line_every:
            self._last_decile = max(decile, self._last_decile)
            self.write_line(self.line(k, sim_time, stage))
            self._last_draw = now


class SweepProgress(ProgressBar):
    """Progress of a sweep: a bar redrawn in place on a terminal, otherwise one line
    per finished point (at most every ``line_every`` s unless a point failed).

    Use as the ``progress`` callback of :func:`swimmer_fmu.sweep.run_sweep`: it is
    called with the sweep's status (``total``, ``skipped``, ``done``, ``failed``,
    ``running``, ``elapsed``, ``eta``, ``last``).
    """

    def __init__(self, stream=None, enabled=True, line_every=10.0, clock=None):
        super().__init__(stream, enabled, clock)
        self.line_every = line_every
        self._last = -math.inf

    @staticmethod
    def line(s):
        """The progress line of status ``s``."""
        finished = s.skipped + s.done
        frac = finished / s.total if s.total else 1.0
        return (f"{_bar(frac)} {finished}/{s.total} points done"
                f" ({s.skipped} skipped: already done), {s.failed} failed, "
                f"{s.running} in flight  elapsed {hms(s.elapsed)}  ETA {hms(s.eta)}")

    def __call__(self, s):
        if not self.enabled:
            return
        last = s.last
        if last is not None and last["status"] != "ok":
            self.write_line(f"point {last['index']} ({last['where']}) failed: "
                            f"{last['error']['type']}: {last['error']['message']}")
        now = self.clock()
        finished = s.skipped + s.done == s.total
        if self.tty:
            self.draw(self.line(s))
            if finished:
                self.end_line()
            else:
                self.stream.flush()
        elif now - self._last >= self.line_every or finished or last is None:
            self.write_line(self.line(s))
            self._last = now
