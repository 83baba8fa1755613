"""Shared pieces: the per-tool result record, timing, and the error metrics.

Every tool adapter returns a `ToolRun` (plain Python numbers and lists), so that the
metrics below are computed the same way for every tool.
"""

from __future__ import annotations

import dataclasses
import statistics
import time
import traceback

import numpy as np


@dataclasses.dataclass
class CyclePoint:
    p: float
    period: float
    amplitude: float  # max_t |y_0(t)| (lateral displacement / x): the same for every tool
    multipliers: list  # complex, any order, trivial one included
    y0: list | None = None  # a point of the orbit (exact problems: radius = |(y0[0], y0[1])|)


@dataclasses.dataclass
class ToolRun:
    """What one full pipeline run of one tool on one problem produced."""

    hopf_p: float | None = None
    fold_p: float | None = None
    fold_period: float | None = None
    fold_amplitude: float | None = None
    fold_multiplier: complex | None = None  # the critical nontrivial multiplier at the fold
    fold_y0: list | None = None  # a point of the fold cycle
    points: list = dataclasses.field(default_factory=list)  # CyclePoint
    failures: list = dataclasses.field(default_factory=list)  # strings
    notes: list = dataclasses.field(default_factory=list)


@dataclasses.dataclass
class Timed:
    run: ToolRun | None
    first_s: float | None
    warm_s: list
    error: str | None = None

    @property
    def warm_median(self):
        return statistics.median(self.warm_s) if self.warm_s else None


def timed_runs(fn, repeats: int) -> Timed:
    """Call `fn()` once (first call: compilation included) and `repeats` more times (warm).

    The last run's result is kept. An exception ends the series and is recorded.
    """
    times, run = [], None
    for k in range(1 + repeats):
        t0 = time.perf_counter()
        try:
            run = fn()
        except Exception as e:  # a failure is a result, not a crash
            tb = traceback.format_exc(limit=3)
            msg = f"{type(e).__name__}: {e}".splitlines()[0][:300]
            return Timed(run, times[0] if times else None, times[1:], f"{msg}\n{tb}")
        times.append(time.perf_counter() - t0)
    return Timed(run, times[0], times[1:])


def nontrivial(mult):
    """Drop the multiplier closest to 1 (the trivial one), sort the rest by decreasing modulus."""
    m = np.asarray(mult, dtype=complex)
    if m.size == 0:
        return m
    k = int(np.argmin(np.abs(m - 1)))
    m = np.delete(m, k)
    return m[np.argsort(-np.abs(m))]


def critical_at_fold(mult):
    """At a fold of cycles a second multiplier is 1: the nontrivial one closest to 1."""
    m = nontrivial(mult)
    if m.size == 0:
        return None
    return complex(m[np.argmin(np.abs(m - 1))])


def fmt(x, digits=2):
    if x is None or (isinstance(x, float) and not np.isfinite(x)):
        return "-"
    if isinstance(x, str):
        return x
    if isinstance(x, (int, np.integer)):
        return str(int(x))
    ax = abs(x)
    if ax != 0 and (ax < 1e-3 or ax >= 1e4):
        return f"{x:.{digits}e}"
    return f"{x:.{digits + 1}g}"
