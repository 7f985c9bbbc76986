"""The anytime trace of one solve: how its best value and its bound moved with time.

A method that takes the option ``trace=True`` (``cpsat``, ``lns``, ``ls``) records its
incumbent improvements and bound changes and returns them as ``Result.meta["trace"]``: a list of
``[time_s, value, bound]`` points, ``time_s`` counted from the start of the method's call (model
building and start heuristics included), ``value`` the best objective found so far, ``bound``
the best lower bound known so far (``None`` for a method without one, e.g. ``ls``).

What a trace promises (:class:`Trace` makes it so by construction):

* ``time_s`` non-decreasing, ``value`` non-increasing, ``bound`` non-decreasing, and
  ``bound <= value`` at every point;
* the last point is the result's own ``(time_s, value, bound)``.

Tracing never changes what a method does: with and without it, a seeded run returns the same
plan (the trace only reads the incumbents). ``bench/studies/anytime.py`` charts the traces.
"""

from __future__ import annotations

import time

__all__ = ["Trace"]


class Trace:
    """Points ``[time_s, value, bound]`` of one solve, monotone by construction.

    ``t0`` is the ``time.perf_counter()`` at which the solve started. :meth:`add` keeps the
    best value and the best bound seen so far (a worse value or a lower bound is ignored, a bound
    above the value is clipped to it); :meth:`finish` appends the result's own point.
    """

    def __init__(self, t0: float):
        self.t0 = t0
        self.points: list[list[float | None]] = []
        self.value: float | None = None  # best so far
        self.bound: float | None = None  # best so far (kept even before the first incumbent)

    def add(self, value: float | None, bound: float | None = None) -> None:
        """Record the incumbent ``value`` and ``bound`` now (either may be None: unchanged)."""
        t = time.perf_counter() - self.t0
        if value is not None:
            self.value = float(value) if self.value is None else min(self.value, float(value))
        if bound is not None:
            self.bound = float(bound) if self.bound is None else max(self.bound, float(bound))
        if self.value is None:
            return  # no incumbent yet: nothing to chart
        b = None if self.bound is None else min(self.bound, self.value)
        if self.points and self.points[-1][1:] == [self.value, b]:
            return
        self.points.append([t, self.value, b])

    def finish(self, value: float | None, bound: float | None, time_s: float | None = None
               ) -> list[list[float | None]]:
        """Append the result's point (``time_s`` default: now) and return the points."""
        t = time.perf_counter() - self.t0 if time_s is None else float(time_s)
        if value is not None:
            b = None if bound is None else min(float(bound), float(value))
            self.points.append([t, float(value), b])
        return self.points
