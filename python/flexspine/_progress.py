"""The package's one progress bar, on stderr: ``[#####.....]  50% label``.

Used by the command line (``flexspine reproduce``: one bar over its stages, ``stage``) and
by the sweep (:class:`CaseProgress`: the bar with a count, a rate and an ETA).  On a
terminal it redraws one line; otherwise it prints a line whenever another tenth is done,
so logs stay short.  docs/decisions.md says why it is the project's own and not tqdm's.
"""

from __future__ import annotations

import math
import sys
import time
from typing import Callable, Optional, TextIO

__all__ = ["ProgressBar", "CaseProgress"]

#: Characters of a redrawn terminal line (the text is cut or padded to it).
_LINE = 100


class ProgressBar:
    """A small text progress bar on ``stream`` (stderr): ``[#####.....]  50% label``.

    On a terminal it redraws one line; otherwise it prints a line whenever another tenth
    is done, so logs stay short.  ``enabled=False`` prints nothing.

    Parameters
    ----------
    stream : file-like, optional
        Where to write (default ``sys.stderr``).
    width : int
        Characters of the bar.
    enabled : bool
        False: print nothing.
    decimals : int
        Decimals of the percentage (0: `` 50%``, 1: `` 50.0%``).

    Examples
    --------
    >>> import io
    >>> out = io.StringIO()
    >>> bar = ProgressBar(stream=out, width=10)
    >>> bar.update(0.5, "half")
    >>> out.getvalue()
    '[#####.....]  50% half\\n'
    """

    def __init__(self, stream: Optional[TextIO] = None, width: int = 30, enabled: bool = True,
                 decimals: int = 0) -> None:
        self.stream = sys.stderr if stream is None else stream
        self.width = width
        self.enabled = enabled
        self.decimals = decimals
        self.tty = bool(getattr(self.stream, "isatty", lambda: False)())
        self._last_tenth = -1
        self._fraction = 0.0

    def update(self, fraction: float, label: str = "") -> None:
        """Show ``fraction`` (0..1) done with ``label``.

        Parameters
        ----------
        fraction : float
            Share done, clipped to [0, 1].
        label : str
            Text after the percentage (what is being done).

        Examples
        --------
        Off a terminal, a line is printed only when another tenth is done:

        >>> import io
        >>> out = io.StringIO()
        >>> bar = ProgressBar(stream=out, width=4)
        >>> for f in (0.1, 0.12, 0.5, 1.0):
        ...     bar.update(f, "run")
        >>> print(out.getvalue(), end="")
        [....]  10% run
        [##..]  50% run
        [####] 100% run
        """
        f = min(max(float(fraction), 0.0), 1.0)
        self._fraction = f
        if not self.enabled:
            return
        filled = int(round(f * self.width))
        bar = "#" * filled + "." * (self.width - filled)
        digits = 3 + (self.decimals + 1 if self.decimals else 0)
        text = f"[{bar}] {100 * f:{digits}.{self.decimals}f}% {label}"
        if self.tty:
            self.stream.write("\r" + text[:_LINE].ljust(_LINE))
            if f >= 1.0:
                self.stream.write("\n")
            self.stream.flush()
        else:
            tenth = int(f * 10 + 1e-9)
            if tenth > self._last_tenth:
                self._last_tenth = tenth
                self.stream.write(text + "\n")
                self.stream.flush()

    def stage(self, start: float, end: float) -> Callable[..., None]:
        """A callback ``(done, total, label)`` mapping a stage's progress onto [start, end].

        Parameters
        ----------
        start, end : float
            The share of the whole run (0..1) at the stage's beginning and end.

        Returns
        -------
        callable
            ``cb(done, total, label="")``: updates the bar to
            ``start + (end - start) * done / total``.

        Examples
        --------
        >>> import io
        >>> out = io.StringIO()
        >>> cb = ProgressBar(stream=out, width=10).stage(0.5, 1.0)
        >>> cb(1, 2, "figures")
        >>> out.getvalue()
        '[########..]  75% figures\\n'
        """
        def cb(done: int, total: int, label: str = "") -> None:
            self.update(start + (end - start) * (done / max(total, 1)), label)
        return cb


class CaseProgress:
    """Progress over cases: the package's ``ProgressBar`` with a count, a rate [cases/s] and an ETA.

    Parameters
    ----------
    total : int
        Cases of the run.
    done : int
        Cases already done (a resume); the rate counts only the new ones.
    stream : file-like, optional
        Where to write (default ``sys.stderr``).
    enabled : bool
        False: count, print nothing.

    Examples
    --------
    >>> import io
    >>> out = io.StringIO()
    >>> bar = CaseProgress(4, stream=out)
    >>> bar.update(2)
    >>> print(out.getvalue(), end="")
    [###############...............]  50.0% 2/4 cases  ... cases/s  ETA 00:00:00
    """

    def __init__(self, total: int, done: int = 0, stream: Optional[TextIO] = None, enabled: bool = True) -> None:
        self.total, self.done, self.start_done = total, done, done
        self.bar = ProgressBar(stream=stream, enabled=enabled, decimals=1)
        self.stream, self.enabled, self.tty = self.bar.stream, enabled, self.bar.tty
        self.t0 = time.perf_counter()

    def rate(self) -> float:
        """Cases per second since the start (cases done before it not counted).

        Returns
        -------
        float
            [cases/s]; 0 before any time has passed.

        Examples
        --------
        >>> bar = CaseProgress(10, done=5, enabled=False)
        >>> bar.rate()
        0.0
        >>> bar.update(5)
        >>> bar.rate() > 0
        True
        """
        el = time.perf_counter() - self.t0
        return (self.done - self.start_done) / el if el > 0 else 0.0

    def update(self, added: int) -> None:
        """Count ``added`` more finished cases and redraw.

        Parameters
        ----------
        added : int
            Cases finished since the last call (0: just draw).

        Examples
        --------
        >>> import io
        >>> out = io.StringIO()
        >>> bar = CaseProgress(2, stream=out)
        >>> bar.update(2)
        >>> bar.done, "100.0% 2/2 cases" in out.getvalue()
        (2, True)
        """
        self.done += added
        if not self.enabled:
            return
        r = self.rate()
        eta = (self.total - self.done) / r if r > 0 else float("nan")
        eta_s = "--:--" if not math.isfinite(eta) else time.strftime("%H:%M:%S", time.gmtime(eta))
        self.bar.update(self.done / max(self.total, 1),
                        f"{self.done}/{self.total} cases  {r:7.1f} cases/s  ETA {eta_s}")
