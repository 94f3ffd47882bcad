"""ngspice as the board: the exported netlist run in libngspice, in lockstep with the loop.

A `BoardModel`, so `SimDevice` wraps it unchanged. The transient runs in ngspice's
background thread; each `advance(u, dt)` hands it the next DAC value and target time
and blocks until the transient has landed exactly on that instant:
  GetSyncData  shortens ngspice's next step so no step crosses the target time;
  SendData     at the accepted point on the target: records x1 = V(a2), x2 = -V(a1),
               wakes the caller, and waits for the next target;
  GetVSRCData  gives the held DAC value to the `external` source `vu` (zero-order hold:
               the new value applies to every point after the target instant).
"""

from __future__ import annotations

import contextlib
import math
import threading

from circuit.netlist import BOARD, Board
from circuit.ngspice_lib import Client, ngspice
from circuit.parts import PartSet, part_set
from circuit.spice import SpiceOptions, export_netlist

_TIME_TOL = 1e-7  # relative to the period: a point this close to a sample instant is on it
_WAIT_S = 60.0  # ngspice silent this long while the caller waits: report, do not hang


class NgspiceError(RuntimeError):
    """ngspice stopped or failed during co-simulation."""


class NgspiceBoard(Client):
    """A `BoardModel` whose physics is ngspice's transient of the exported netlist."""

    name = "ngspice"

    def __init__(self, board: Board = BOARD, parts: PartSet | str = "typical",
                 options: SpiceOptions | None = None, tstop_s: float = 1e5,
                 step_hint_s: float = 2.5e-4, tmax_s: float | None = None) -> None:
        self.board = board
        self.parts = part_set(parts) if isinstance(parts, str) else parts
        self.options = options or SpiceOptions()
        self.tstop_s = tstop_s
        self.step_hint_s = step_hint_s  # the sample period: ngspice's tstep (and tmax)
        self.tmax_s = tmax_s
        self.x1_v = 0.0
        self.x2_v = 0.0
        self.spice_points = 0  # accepted ngspice time points so far
        self._ng = None
        self._go = threading.Lock()
        self._done = threading.Lock()
        self._running = False
        self._quit = False
        self._failed = ""
        self._t_target = 0.0
        self._tol = _TIME_TOL * step_hint_s
        self._u = 0.0
        self._u_next = 0.0
        self._i_a2 = self._i_a1 = self._i_time = -1

    # -- BoardModel ---------------------------------------------------------------------
    def reset(self, x1_v: float = 0.0, x2_v: float = 0.0) -> None:
        self.close()
        ng = ngspice()
        if not ng.lock.acquire(blocking=False):
            raise NgspiceError("another ngspice co-simulation is running in this process")
        self._ng = ng
        ng.client = self
        netlist = export_netlist(
            self.board, self.parts, x1_0_v=x1_v, x2_0_v=x2_v, dac_source="external",
            tstop_s=self.tstop_s, tstep_s=self.step_hint_s, tmax_s=self.tmax_s,
            options=self.options, save=(self.board.output_node, self.board.x2_node),
        )
        self._tol = _TIME_TOL * self.step_hint_s
        self._quit, self._failed = False, ""
        self._t_target, self._u, self._u_next = 0.0, 0.0, 0.0
        self.spice_points = 0
        self.x1_v, self.x2_v = float(x1_v), float(x2_v)
        self._go.acquire(blocking=False)  # both locks start taken
        self._done.acquire(blocking=False)
        ng.circuit(netlist)
        self._running = True
        ng.command("bg_run")
        self._wait()  # until the t = 0 point

    def advance(self, u_v: float, dt_s: float) -> None:
        if dt_s <= 0.0:
            return
        if not self._running:
            raise NgspiceError("ngspice board not started (reset first)")
        self._u_next = float(u_v)
        self._t_target += dt_s
        self._go.release()
        self._wait()

    # -- ngspice callbacks (its thread) ------------------------------------------------
    def on_init(self, names: list[str]) -> None:
        low = [n.lower() for n in names]

        def find(node: str) -> int:
            for cand in (node, f"v({node})"):
                if cand in low:
                    return low.index(cand)
            return -1

        self._i_time = low.index("time") if "time" in low else -1
        self._i_a2, self._i_a1 = find(self.board.output_node), find(self.board.x2_node)

    def on_data(self, values) -> None:
        if self._quit:
            return
        v = values.contents
        self.spice_points += 1
        t = v.vecsa[self._i_time].contents.creal
        if t < self._t_target - self._tol:
            return
        self.x1_v = v.vecsa[self._i_a2].contents.creal
        self.x2_v = -v.vecsa[self._i_a1].contents.creal
        self._done.release()
        self._go.acquire()
        self._u = self._u_next

    def vsrc(self, time_s: float, name: str) -> float:
        return self._u

    def sync(self, time_s: float, delta_s: float, location: int) -> float:
        left = self._t_target - time_s
        if left > self._tol and delta_s > left:
            return left
        return delta_s

    def on_thread(self, exited: bool) -> None:
        if exited and self._running and not self._quit:
            self._failed = "ngspice's transient ended: " + self._ng.last_output()
            self._done.release()

    # -- lifecycle ----------------------------------------------------------------------
    def _wait(self) -> None:
        if not self._done.acquire(timeout=_WAIT_S):
            self._failed = f"no answer from ngspice in {_WAIT_S:g} s"
        if self._failed:
            msg = self._failed
            self.close()
            raise NgspiceError(msg)

    def close(self) -> None:
        """Stop the background transient and free the circuit. Idempotent."""
        ng = self._ng
        if ng is None:
            return
        self._quit = True
        with contextlib.suppress(RuntimeError):  # unlocked already
            self._go.release()  # wake ngspice's thread if it waits for a target
        if ng.running():
            ng.command("bg_halt")
        ng.command("remcirc")
        ng.command("destroy all")
        ng.client = Client()
        self._running = False
        self._ng = None
        ng.lock.release()

    def __enter__(self) -> NgspiceBoard:
        return self

    def __exit__(self, *exc) -> None:
        self.close()


class _HeldInput(Client):
    """Open loop in the caller's thread: the DAC samples are known in advance."""

    def __init__(self, board: Board, u_v, period_s: float) -> None:
        self.u, self.h, self.n = list(map(float, u_v)), period_s, len(u_v)
        self.x1 = [0.0] * (self.n + 1)
        self.x2 = [0.0] * (self.n + 1)
        self.board = board
        self.tol = _TIME_TOL * period_s
        self.points = 0

    def on_init(self, names: list[str]) -> None:
        low = [n.lower() for n in names]
        self.i_t = low.index("time")
        self.i_a2 = low.index(f"v({self.board.output_node})") if \
            f"v({self.board.output_node})" in low else low.index(self.board.output_node)
        self.i_a1 = low.index(f"v({self.board.x2_node})") if \
            f"v({self.board.x2_node})" in low else low.index(self.board.x2_node)

    def on_data(self, values) -> None:
        v = values.contents
        self.points += 1
        t = v.vecsa[self.i_t].contents.creal
        k = round(t / self.h)
        if abs(t - k * self.h) <= self.tol and 0 <= k <= self.n:
            self.x1[k] = v.vecsa[self.i_a2].contents.creal
            self.x2[k] = -v.vecsa[self.i_a1].contents.creal

    def vsrc(self, time_s: float, name: str) -> float:
        # sample k's value holds on (t_k, t_k+1]
        k = math.ceil(time_s / self.h - 1e-9) - 1
        return self.u[min(max(k, 0), self.n - 1)]

    def sync(self, time_s: float, delta_s: float, location: int) -> float:
        nxt = (math.floor(time_s / self.h + 1e-9) + 1) * self.h
        left = nxt - time_s
        return left if left > self.tol and delta_s > left else delta_s


def ngspice_transient(
    u_v, period_s: float, *, board: Board = BOARD, parts: PartSet | str = "typical",
    x1_0_v: float = 0.0, x2_0_v: float = 0.0, options: SpiceOptions | None = None,
    tmax_s: float | None = None,
) -> tuple[list[float], list[float], int]:
    """(x1, x2 at t = 0, h, ..., n h; accepted ngspice points) for DAC samples u_v held
    over each period, run in this thread (no handoff: the open-loop input is known)."""
    ng = ngspice()
    if not ng.lock.acquire(blocking=False):
        raise NgspiceError("another ngspice co-simulation is running in this process")
    client = _HeldInput(board, u_v, period_s)
    client.x1[0], client.x2[0] = float(x1_0_v), float(x2_0_v)  # ngspice emits no t = 0 point
    try:
        ng.client = client
        ng.circuit(export_netlist(
            board, parts, x1_0_v=x1_0_v, x2_0_v=x2_0_v, dac_source="external",
            tstop_s=len(client.u) * period_s, tstep_s=period_s, tmax_s=tmax_s, options=options,
            save=(board.output_node, board.x2_node)))
        ng.command("run")
        if client.points == 0:
            raise NgspiceError("ngspice produced no time points: " + ng.last_output())
    finally:
        ng.command("remcirc")
        ng.command("destroy all")
        ng.client = Client()
        ng.lock.release()
    return client.x1, client.x2, client.points
