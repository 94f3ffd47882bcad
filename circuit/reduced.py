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

import numba

from circuit.netlist import BOARD, Board, reference_voltage_v, squarer_gain
from circuit.parts import PartSet, part_set

_MAX_STEP_S = 1e-3  # RK4 substep cap for long intervals (the board's fastest mode is ~1 rad/s)


class TwoStatePlant:
    """x1' = g x2 + d,  x2' = a + b x1 + (c - e x1^2) x2 + k u, stepped by RK4.

    Both models below are this form; only their coefficients differ.
    """

    name = ""

    def __init__(self, *, g: float, d: float, a: float, b: float, c: float, e: float,
                 k: float) -> None:
        self.coef = (g, d, a, b, c, e, k)
        self.x1_v = 0.0  # plain attributes: read every period
        self.x2_v = 0.0

    def reset(self, x1_v: float = 0.0, x2_v: float = 0.0) -> None:
        self.x1_v, self.x2_v = float(x1_v), float(x2_v)

    def derivative(self, x1: float, x2: float, u: float) -> tuple[float, float]:
        g, d, a, b, c, e, k = self.coef
        return g * x2 + d, a + b * x1 + (c - e * x1 * x1) * x2 + k * u

    def advance(self, u_v: float, dt_s: float) -> None:
        if dt_s > 0.0:
            g, d, a, b, c, e, k = self.coef
            self.x1_v, self.x2_v = _rk4_zoh(self.x1_v, self.x2_v, u_v, dt_s, g, d, a, b, c, e, k)


@numba.njit(cache=True)
def _rk4_zoh(x1: float, x2: float, u: float, dt: float, g: float, d: float, a: float,
             b: float, c: float, e: float, k: float) -> tuple[float, float]:
    """RK4 over dt with u held, in substeps of at most _MAX_STEP_S.

    Compiled: it runs once or twice per period, and in Python its 40 flops cost as much
    as the whole control law (numba: 0.3 us per call, Python: 1 us).
    """
    n = 1 if dt <= _MAX_STEP_S else math.ceil(dt / _MAX_STEP_S)
    h = dt / n
    hh = 0.5 * h
    f0 = a + k * u
    for _ in range(n):
        p1 = g * x2 + d
        q1 = f0 + b * x1 + (c - e * x1 * x1) * x2
        y1, y2 = x1 + hh * p1, x2 + hh * q1
        p2 = g * y2 + d
        q2 = f0 + b * y1 + (c - e * y1 * y1) * y2
        y1, y2 = x1 + hh * p2, x2 + hh * q2
        p3 = g * y2 + d
        q3 = f0 + b * y1 + (c - e * y1 * y1) * y2
        y1, y2 = x1 + h * p3, x2 + h * q3
        p4 = g * y2 + d
        q4 = f0 + b * y1 + (c - e * y1 * y1) * y2
        x1 += h / 6.0 * (p1 + 2.0 * p2 + 2.0 * p3 + p4)
        x2 += h / 6.0 * (q1 + 2.0 * q2 + 2.0 * q3 + q4)
    return x1, x2


class IdealPlant(TwoStatePlant):
    """The paper's model (1): x2' = -x1 + eps (1 - b x1^2) x2 + u (eps = 0.1, b = 1)."""

    name = "ideal"

    def __init__(self, eps: float = 0.1, b: float = 1.0) -> None:
        super().__init__(g=1.0, d=0.0, a=0.0, b=-1.0, c=eps, e=eps * b, k=1.0)


class ReducedBoard(TwoStatePlant):
    """The board with infinite-gain op-amps plus their offsets, input currents and
    input resistance, and the multipliers' scale and offset errors.

    States are the integrator outputs x1 = a2 and x2 = -a1; with `parts` = ideal it
    reduces exactly to x2' = -x1 + eps (1 - b x1^2) x2 + u with eps, b from R7..R10.
    """

    name = "reduced"

    def __init__(self, board: Board = BOARD, parts: PartSet | str = "ideal") -> None:
        p = part_set(parts) if isinstance(parts, str) else parts
        self.board, self.parts = board, p
        r = board.r
        c1, c2 = board.c("C1"), board.c("C2")
        oa, m = p.opamp, p.multiplier
        vos = oa.offset_voltage_v
        # Current out of each inverting node: the pin's bias current, plus Vos across
        # the input resistance (the inputs differ by Vos; the + input is grounded).
        ib = oa.inverting_input_current_a + vos / oa.input_resistance_ohm
        # A1: a1' = -(1/C1) [sum (V_i - Vn1)/R_i - Ib], with Vn1 = Vos (infinite gain).
        g1, g2, g3 = (1.0 / (r(n) * c1) for n in ("R1", "R2", "R3"))
        d1 = (vos * (1 / r("R1") + 1 / r("R2") + 1 / r("R3")) + ib) / c1
        # A2: a2' = -(1/C2) [(a1 - Vos)/R4 - Ib].
        g4 = 1.0 / (r("R4") * c2)
        d2 = (vos / r("R4") + ib) / c2
        # A3 inverter: a3 = Vos - R6 [(a2 - Vos)/R5 - Ib] = p3 x1 + q3.
        p3 = -r("R6") / r("R5")
        q3 = vos * (1.0 + r("R6") / r("R5")) + r("R6") * ib
        # M1: W1 = (1 + R8/R7) ((1 + err) x1^2 / 10 + off) = m1 x1^2 + o1.
        gain = squarer_gain(board)
        m1 = gain * (1.0 + m.scale_error) / 10.0
        o1 = gain * m.output_offset_v
        # M2: W2 = (1 + err) (Vc - W1) (0 - a1) / 10 + off = n2 (Vc - W1) x2 + o2.
        n2 = (1.0 + m.scale_error) / 10.0
        o2 = m.output_offset_v
        vc = reference_voltage_v(board)
        # x2' = -a1' = g1 a3 + g2 W2 + g3 u - d1.
        super().__init__(
            g=g4, d=d2, a=g1 * q3 + g2 * o2 - d1, b=g1 * p3, c=g2 * n2 * (vc - o1),
            e=g2 * n2 * m1, k=g3,
        )
