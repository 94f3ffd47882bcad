"""What every model of the board offers: the DAC input held over an interval, y out.

A board model is continuous-time physics; `sim_backend` turns one into a DAQ.
"""

from __future__ import annotations

from typing import Protocol


class BoardModel(Protocol):
    """A plant stepped with its input held (zero-order hold)."""

    name: str

    def reset(self, x1_v: float = 0.0, x2_v: float = 0.0) -> None:
        """Initial conditions: x1 (A2 output, y) and x2 (minus A1 output)."""

    def advance(self, u_v: float, dt_s: float) -> None:
        """Integrate `dt_s` seconds with the DAC input held at `u_v`."""

    @property
    def x1_v(self) -> float:
        """y, the board output to the ADC."""

    @property
    def x2_v(self) -> float:
        """The second state (for the recording: the observer's x2_hat is checked on it)."""
