"""What long commands show while they run: a progress bar with an honest ETA, and the
notice of numba's one-time compilation (``mmac thesis``, ``run``, ``compare``, ``sweep``)."""

from __future__ import annotations

import os
import sys
import threading
import time


class ProgressBar:
    """A progress bar on stderr: ``bar(done, total)`` (e.g. simulated seconds), ``bar.close()``.

    On a terminal it redraws one line (at most every ``min_interval`` s); elsewhere (a
    log, CI) it prints a line at every tenth of the way. Nothing is drawn during the
    first ``delay`` seconds, so a short job stays quiet.

    The estimate of the time left uses the rate measured since the first report that
    showed progress, not since the bar was made: start-up (loading, compiling, starting
    processes) is not counted as if it were part of the work still to do.
    """

    def __init__(self, label: str, *, unit: str = "s simulated", stream=None, width: int = 28, min_interval: float = 0.2,
                 delay: float = 1.0):
        self.label, self.unit, self.width, self.min_interval, self.delay = label, unit, width, min_interval, delay
        self.stream = sys.stderr if stream is None else stream
        isatty = getattr(self.stream, "isatty", None)
        self.tty = bool(isatty and isatty())
        self.t0 = time.perf_counter()
        self._last = -float("inf")
        self._tenth = -1
        self._drawn = False
        self._anchor = None  # (time, done) of the first report with progress: the rate is measured from it

    def __call__(self, done: float, total: float) -> None:
        frac = 1.0 if total <= 0 else min(1.0, max(0.0, done / total))
        now = time.perf_counter()
        if self._anchor is None and done > 0:
            self._anchor = (now, done)
        if now - self.t0 < self.delay:
            return
        if self.tty:
            if frac < 1.0 and now - self._last < self.min_interval:
                return
            self._last = now
            self.stream.write("\r" + self._line(frac, done, total, now))
            self._drawn = True
        else:
            tenth = int(10 * frac + 1e-9)
            if tenth <= self._tenth:
                return
            self._tenth = tenth
            self.stream.write(self._line(frac, done, total, now) + "\n")
        self.stream.flush()

    def _line(self, frac, done, total, now) -> str:
        k = round(self.width * frac)
        elapsed = now - self.t0
        eta = ""
        if self._anchor is not None and frac < 1.0:
            t_a, done_a = self._anchor
            if now - t_a > 0.5 and done > done_a:  # a rate measured over some progress
                eta = f", ~{(now - t_a) / (done - done_a) * (total - done):.0f} s left"
        return (f"{self.label} [{'#' * k}{'.' * (self.width - k)}] {100 * frac:3.0f}%  "
                f"{_amount(done)}/{_amount(total)} {self.unit}, {elapsed:.0f} s{eta}")

    def close(self) -> None:
        if self.tty and self._drawn:
            self.stream.write("\n")
            self.stream.flush()


def _amount(value: float) -> str:
    """A bar's count or simulated time as people write it: 1000 and 3600 in full (``:.3g``
    printed 1e+03), 2.5 or 0.125 with three significant digits."""
    return f"{value:.0f}" if abs(value) >= 100 or value == int(value) else f"{value:.3g}"


# ====================================================================== first-run compilation
def numba_cache_warm() -> bool | None:
    """Whether numba's on-disk cache already holds mmac's compiled tick: True, False, or
    None when it cannot be told (then :class:`CompileNotice` falls back to timing).

    It reads the cache index files (``*.nbi``) of ``mmac.control.step``'s compiled
    functions: an index is valid when it was written for the current source (numba
    compares the file's stamp); a missing or stale one means compiling (about 20 s).
    """
    try:
        from numba.core.registry import CPUDispatcher

        from .control import step

        indexes = [d._cache._cache_file for d in vars(step).values()  # (an inlined helper has no cache)
                   if isinstance(d, CPUDispatcher) and getattr(d._cache, "_enabled", False)]
        present = [ix for ix in indexes if os.path.exists(ix._index_path)]
        return bool(present) and all(ix._load_index() for ix in present)
    except Exception:  # numba's cache layout is not public API: do not guess
        return None


class CompileNotice:
    """Announces numba's one-time compilation on stderr before a simulation starts.

    With a cold cache (:func:`numba_cache_warm` is False) the notice is printed at once;
    when the cache state cannot be told, it is printed if the first progress report has
    not come within ``after`` s. ``notice.wrap(progress)`` gives the progress hook that
    ends the wait at its first call; ``notice.done()`` ends it otherwise.
    """

    MESSAGE = ("mmac: compiling the numerical code with numba (first run only, about 20 s; "
               "cached for later runs)...")

    def __init__(self, *, stream=None, after: float = 3.0, warm: bool | None = None):
        self.stream = sys.stderr if stream is None else stream
        warm = numba_cache_warm() if warm is None else warm
        self.printed = False
        self._timer = None
        if warm is False:
            self._print()
        elif warm is None:
            self._timer = threading.Timer(after, self._print)
            self._timer.daemon = True
            self._timer.start()

    def _print(self) -> None:
        self.printed = True
        print(self.MESSAGE, file=self.stream, flush=True)

    def done(self) -> None:
        if self._timer is not None:
            self._timer.cancel()
            self._timer = None

    def wrap(self, progress):
        def hook(done, total):
            self.done()
            if progress is not None:
                progress(done, total)

        return hook


__all__ = ["CompileNotice", "ProgressBar", "numba_cache_warm"]
