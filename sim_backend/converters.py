"""ADC and DAC transfer functions: range, clipping and quantization of a real DAQ."""

from __future__ import annotations

import math
from dataclasses import dataclass


@dataclass(frozen=True)
class Converter:
    """A bipolar converter over +-range_v with `bits` of resolution.

    Codes are 0 .. 2^bits - 1 from -range_v in steps of 2 range_v / 2^bits, so 0 V is
    an exact code (the safe value is output exactly) and +range_v is one LSB beyond the
    top code, as on real bipolar DAQs.
    """

    range_v: float = 10.0
    bits: int = 16

    @property
    def lsb_v(self) -> float:
        return 2.0 * self.range_v / (1 << self.bits)

    def convert(self, v: float) -> float:
        """The voltage a converter really produces (or reports) for `v`."""
        lsb = self.lsb_v
        top = (1 << self.bits) - 1
        if math.isnan(v):
            raise ValueError("converter input is NaN")
        code = math.floor((v + self.range_v) / lsb + 0.5)
        code = 0 if code < 0 else top if code > top else code
        return code * lsb - self.range_v

    @property
    def min_v(self) -> float:
        return -self.range_v

    @property
    def max_v(self) -> float:
        return ((1 << self.bits) - 1) * self.lsb_v - self.range_v
