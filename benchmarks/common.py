"""Timing helpers for the benchmark command (`python -m benchmarks`).

Medians over repeats, and ratios against a baseline timed in the same process, so
that a noisy shared machine moves both sides of a ratio alike.
"""

from __future__ import annotations

import statistics
import time
from collections.abc import Callable
from dataclasses import dataclass


def median_s(fn: Callable[[], object], repeat: int = 7, number: int = 1) -> float:
    """Median wall time of `number` calls of fn, over `repeat` repeats, per call."""
    times = []
    for _ in range(repeat):
        t0 = time.perf_counter()
        for _ in range(number):
            fn()
        times.append((time.perf_counter() - t0) / number)
    return statistics.median(times)


@dataclass
class Line:
    name: str
    value: float
    unit: str
    target: str = ""
    ok: bool | None = None


class Report:
    def __init__(self) -> None:
        self.lines: list[Line] = []

    def add(self, name: str, value: float, unit: str, target: str = "",
            ok: bool | None = None) -> None:
        self.lines.append(Line(name, value, unit, target, ok))
        mark = "" if ok is None else ("  ok" if ok else "  MISSED")
        print(f"  {name:<58} {value:12.3f} {unit:<10} {target}{mark}", flush=True)
