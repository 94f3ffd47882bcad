"""A mock device for unit tests of the loop: scripted y, every write recorded.

It is not a simulation (that is `sim_backend`); it stands in for a DAQ at the protocol
boundary and can be told to fail at a given period, as a broken link would.
"""

from __future__ import annotations

from collections.abc import Callable

from drivers.base import DeviceBase, DeviceError, DeviceInfo


class MockDevice(DeviceBase):
    def __init__(
        self, y_of_k: Callable[[int], float] = lambda k: 0.0, *, fail_at: int | None = None,
        fail_in: str = "read", paces_loop: bool = False,
    ) -> None:
        self.info = DeviceInfo("mock", paces_loop=paces_loop, virtual_time=not paces_loop)
        self.y_of_k = y_of_k
        self.fail_at, self.fail_in = fail_at, fail_in
        self.calls: list[str] = []
        self.writes: list[float] = []
        self.k = 0

    def open(self, rate_hz: float) -> None:
        self.calls.append("open")

    def start(self) -> None:
        self.calls.append("start")

    def read_y_v(self) -> float:
        if self.fail_in == "read" and self.k == self.fail_at:
            raise DeviceError(f"mock: read failed at period {self.k}")
        y = self.y_of_k(self.k)
        self.k += 1
        return y

    def write_u_v(self, u_v: float) -> float:
        if self.fail_in == "write" and self.k - 1 == self.fail_at:
            raise DeviceError(f"mock: write failed at period {self.k - 1}")
        lo, hi = self.info.u_range_v
        u = min(max(u_v, lo), hi)
        self.writes.append(u)
        return u

    def stop(self) -> None:
        self.calls.append("stop")
        self.writes.append(self.info.safe_u_v)

    def close(self) -> None:
        self.calls.append("close")


def make_mock_device(cfg) -> MockDevice:
    return MockDevice()
