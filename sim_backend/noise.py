"""Seeded measurement noise, drawn from numpy in blocks.

One numpy draw per sample would cost about 1 us; a block of 4096 as Python floats,
handed out by a generator, costs ~50 ns a sample. Every simulated converter (the sim
device, the NI fake) uses this one stream, so equal seeds give equal noise.
"""

from __future__ import annotations

from collections.abc import Callable, Iterator

import numpy as np

_BLOCK = 4096


def _stream(std_v: float, seed: int) -> Iterator[float]:
    rng = np.random.default_rng(seed)
    while True:
        yield from (std_v * rng.standard_normal(_BLOCK)).tolist()


def gaussian_noise(std_v: float, seed: int) -> Callable[[], float] | None:
    """A function returning the next N(0, std_v^2) sample; None when std_v is 0."""
    return _stream(std_v, seed).__next__ if std_v else None
