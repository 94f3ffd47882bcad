"""What a bench engineer measures on a trace of x1: limit-cycle amplitude and period,
and eps from the small-amplitude growth rate."""

from __future__ import annotations

import numpy as np


def peaks(x: np.ndarray, h_s: float) -> tuple[np.ndarray, np.ndarray]:
    """(times, values) of the local maxima, refined by a parabola through 3 samples."""
    i = np.where((x[1:-1] > x[:-2]) & (x[1:-1] >= x[2:]))[0] + 1
    a, b, c = x[i - 1], x[i], x[i + 1]
    den = a - 2.0 * b + c
    off = np.where(den != 0.0, 0.5 * (a - c) / np.where(den != 0.0, den, 1.0), 0.0)
    return (i + off) * h_s, b - 0.25 * (a - c) * off


def upward_crossings(x: np.ndarray, h_s: float) -> np.ndarray:
    """Times where x crosses 0 upwards, linearly interpolated."""
    i = np.where((x[:-1] < 0.0) & (x[1:] >= 0.0))[0]
    return (i + x[i] / (x[i] - x[i + 1])) * h_s


def limit_cycle(x: np.ndarray, h_s: float, cycles: int = 4) -> tuple[float, float]:
    """(amplitude V, period s) averaged over the last `cycles` cycles of a settled trace."""
    tc = upward_crossings(x, h_s)
    _, pv = peaks(x, h_s)
    if len(tc) < cycles + 1 or len(pv) < cycles:
        raise ValueError("trace too short: fewer than the requested cycles")
    period = (tc[-1] - tc[-1 - cycles]) / cycles
    return float(np.mean(pv[-cycles:])), float(period)


def growth_eps(x: np.ndarray, h_s: float) -> float:
    """eps from x'' - eps x' + x = 0 at small amplitude: peaks grow as exp(eps t / 2)."""
    tp, pv = peaks(x, h_s)
    keep = pv > 0.0
    if keep.sum() < 3:
        raise ValueError("need at least 3 positive peaks")
    slope = np.polyfit(tp[keep], np.log(pv[keep]), 1)[0]
    return float(2.0 * slope)
