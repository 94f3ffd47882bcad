"""Two-state models of the board: the paper's ideal ODE and the reduced board model.

The reduced board model takes every coefficient from the netlist (R1..R10, C1, C2,
the rail) and adds the op-amp input offsets and bias currents and the multiplier
scale and offset errors, with ideal (infinite-gain, infinitely fast) op-amps. What it
leaves out (finite gain, poles, slew, clamps) the component-level model keeps.
Both are integrated by classical RK4 over each held-input interval: at the 250 us
sample period of 4 kHz the local error is ~1e-16 V, far below ADC resolution.
"""

from __future__ import annotations

import math

from circuit.netlist import BOARD, Board, reference_voltage_v, squarer_gain
from circuit.parts import PartSet, part_set

_MAX_STEP_S = 1e-3  # RK4 substep cap for long intervals (the board's fastest mode is ~1 rad/s)


class _Rk4Plant:
    """Shared RK4 stepping of a 2-state plant given `_f(x1, x2, u) -> (x1', x2')`."""

    name = ""

    def __init__(self) -> None:
        self._x1 = 0.0
        self._x2 = 0.0

    def reset(self, x1_v: float = 0.0, x2_v: float = 0.0) -> None:
        self._x1, self._x2 = float(x1_v), float(x2_v)

    @property
    def x1_v(self) -> float:
        return self._x1

    @property
    def x2_v(self) -> float:
        return self._x2

    def advance(self, u_v: float, dt_s: float) -> None:
        if dt_s <= 0.0:
            return
        n = max(1, math.ceil(dt_s / _MAX_STEP_S))
        h = dt_s / n
        f = self._f
        x1, x2 = self._x1, self._x2
        for _ in range(n):
            a1, a2 = f(x1, x2, u_v)
            b1, b2 = f(x1 + 0.5 * h * a1, x2 + 0.5 * h * a2, u_v)
            c1, c2 = f(x1 + 0.5 * h * b1, x2 + 0.5 * h * b2, u_v)
            d1, d2 = f(x1 + h * c1, x2 + h * c2, u_v)
            x1 += h / 6.0 * (a1 + 2.0 * b1 + 2.0 * c1 + d1)
            x2 += h / 6.0 * (a2 + 2.0 * b2 + 2.0 * c2 + d2)
        self._x1, self._x2 = x1, x2

    def _f(self, x1: float, x2: float, u: float) -> tuple[float, float]:
        raise NotImplementedError


class IdealPlant(_Rk4Plant):
    """The paper's model (1): x2' = -x1 + eps (1 - b x1^2) x2 + u (eps = 0.1, b = 1)."""

    name = "ideal"

    def __init__(self, eps: float = 0.1, b: float = 1.0) -> None:
        super().__init__()
        self.eps, self.b = eps, b

    def _f(self, x1: float, x2: float, u: float) -> tuple[float, float]:
        return x2, -x1 + self.eps * (1.0 - self.b * x1 * x1) * x2 + u


class ReducedBoard(_Rk4Plant):
    """The board with ideal-gain op-amps plus their offsets and bias currents.

    States are the integrator outputs a2 = x1 and a1 = -x2; with `parts` = ideal it
    reduces exactly to x2' = -x1 + eps (1 - b x1^2) x2 + u with eps, b from R7..R10.
    """

    name = "reduced"

    def __init__(self, board: Board = BOARD, parts: PartSet | str = "ideal") -> None:
        super().__init__()
        p = part_set(parts) if isinstance(parts, str) else parts
        self.board, self.parts = board, p
        r = board.r
        c1, c2 = board.c("C1"), board.c("C2")
        oa, m = p.opamp, p.multiplier
        vos, ib = oa.offset_voltage_v, oa.inverting_input_current_a
        # A1: a1' = -(1/C1) [sum (V_i - Vn1)/R_i - Ib], Vn1 = Vos (infinite gain).
        self._g1 = 1.0 / (r("R1") * c1)
        self._g2 = 1.0 / (r("R2") * c1)
        self._g3 = 1.0 / (r("R3") * c1)
        self._d1 = (vos * (1 / r("R1") + 1 / r("R2") + 1 / r("R3")) + ib) / c1
        # A2: a2' = -(1/C2) [(a1 - Vos)/R4 - Ib].
        self._g4 = 1.0 / (r("R4") * c2)
        self._d2 = (vos / r("R4") + ib) / c2
        # A3 inverter: a3 = Vos - R6 [(a2 - Vos)/R5 - Ib].
        self._p3 = -r("R6") / r("R5")
        self._q3 = vos * (1.0 + r("R6") / r("R5")) + r("R6") * ib
        # M1: W1 = (1 + R8/R7) ((1 + err) x1^2/10 + offset); M2: W2 = (1+err)(Vc - W1)(-a1)/10 + off.
        g = squarer_gain(board)
        self._m1 = g * (1.0 + m.scale_error) / 10.0
        self._o1 = g * m.output_offset_v
        self._n2 = (1.0 + m.scale_error) / 10.0
        self._o2 = m.output_offset_v
        self._vc = reference_voltage_v(board)

    def _f(self, x1: float, x2: float, u: float) -> tuple[float, float]:
        a1 = -x2
        a3 = self._p3 * x1 + self._q3
        w1 = self._m1 * x1 * x1 + self._o1
        w2 = self._n2 * (self._vc - w1) * x2 + self._o2
        da1 = -(self._g1 * a3 + self._g2 * w2 + self._g3 * u) + self._d1
        return -self._g4 * a1 + self._d2, -da1
