"""A derived bound on |u_C - u_Python| for one control-law step in a given precision.

Forward error analysis of the exact expression tree that firmware/core/vdp_core.c
evaluates, with unit roundoff `unit` (2^-24 for the MCU's float, 2^-53 for double):
every +, -, * adds unit*|result|; sqrt adds 1 ulp, cbrt/sin/cos are assumed within
2 ulp (ulp <= 2 unit |x|); inputs (y and the states) are rounded once to the precision.
The fractional powers are not Lipschitz at 0, so their error is the smaller of the
local Lipschitz bound and the Hoelder bound (|cbrt a - cbrt b| <= 2^(2/3)|a-b|^(1/3),
|[a]^(2/3) - [b]^(2/3)| <= 2^(1/3)|a-b|^(2/3), |[a]^(1/2) - [b]^(1/2)| <= sqrt(2|a-b|)).
The comparison bound is B(float, rounded inputs) + B(double, exact inputs): neither
side is exact, the triangle inequality adds both.
"""

from __future__ import annotations

import math


class E:
    """A value and a bound on the absolute error of its computed counterpart."""

    __slots__ = ("e", "v")
    unit = 2.0**-24

    def __init__(self, v: float, e: float = 0.0) -> None:
        self.v, self.e = v, e

    def _r(self, v: float, e: float, ulps: float = 0.5) -> E:
        return E(v, e + 2.0 * ulps * E.unit * (abs(v) + e))

    def __add__(self, o: E | float) -> E:
        o = _e(o)
        return self._r(self.v + o.v, self.e + o.e)

    __radd__ = __add__

    def __sub__(self, o: E | float) -> E:
        o = _e(o)
        return self._r(self.v - o.v, self.e + o.e)

    def __rsub__(self, o: float) -> E:
        return _e(o) - self

    def __mul__(self, o: E | float) -> E:
        o = _e(o)
        return self._r(self.v * o.v, abs(self.v) * o.e + abs(o.v) * self.e + self.e * o.e)

    __rmul__ = __mul__

    def __neg__(self) -> E:
        return E(-self.v, self.e)


def _e(x: E | float) -> E:
    return x if isinstance(x, E) else E(float(x))


def const(c: float) -> E:
    """A constant stored in the working precision (gains, eps, h)."""
    return E(c, E.unit * abs(c))


def _fracpow(a: E, p: float, holder_c: float, f) -> E:
    d, x = a.e, abs(a.v)
    err = holder_c * d**p
    if x > d:
        err = min(err, p * (x - d) ** (p - 1.0) * d)
    return E(f(a.v), err)


def cbrt(a: E) -> E:
    r = _fracpow(a, 1 / 3, 2 ** (2 / 3), math.cbrt)
    return r._r(r.v, r.e, ulps=2.0)


def spow23(a: E) -> E:
    r = _fracpow(a, 2 / 3, 2 ** (1 / 3), lambda x: math.copysign(math.cbrt(x) ** 2, x))
    return r._r(r.v, r.e, ulps=4.5)  # cbrt's 2 ulp, doubled by the square, + the multiply


def spow12(a: E) -> E:
    r = _fracpow(a, 0.5, math.sqrt(2.0), lambda x: math.copysign(math.sqrt(abs(x)), x))
    return r._r(r.v, r.e, ulps=0.5)


def spow32(a: E) -> E:
    """[a]^(3/2) as |a| sqrt|a| with the sign: Lipschitz 1.5 sqrt(|a| + d)."""
    x, d = abs(a.v), a.e
    r = E(math.copysign(x * math.sqrt(x), a.v), 1.5 * math.sqrt(x + d) * d)
    return r._r(r.v, r.e, ulps=1.5)


def sine(amp: float, omega: float, offset: float, phase: float, t_s: float) -> list[E]:
    """y_d, y_d', y_d'' of one sine, phase reduced in double (exact enough), then cast."""
    th = math.fmod(omega * t_s + phase, 2 * math.pi)
    the = E(th, E.unit * (abs(th) + abs(omega * t_s) + abs(phase)))
    sn = E(math.sin(th), the.e)._r(math.sin(th), the.e, ulps=2.0)
    cs = E(math.cos(th), the.e)._r(math.cos(th), the.e, ulps=2.0)
    a, w = const(amp), const(omega)
    return [a * sn + const(offset), a * w * cs, -(a * w * w * sn)]


def u_step_bound(
    controller: str, gains: tuple[float, ...], eps: float, state: tuple[float, float, float, float],
    ref: list[E], y: float, unit: float, round_inputs: bool,
) -> float:
    """Error bound of u for one step of vdp_law_step (before the 1-Lipschitz clip)."""
    E.unit = unit
    rin = (lambda x: E(x, unit * abs(x))) if round_inputs else E
    ok1, ok2, ok3, k1, k2, k3, k4 = (const(g) for g in gains)
    x1, x2, x3, v = (rin(s) for s in state)
    yy = rin(y)
    yd, yd1, yd2 = ref
    eh1 = yy - x1
    c13 = ok2 * cbrt(eh1)
    base = yd2 + yy - const(eps) * x2 * (1.0 - yy * yy) - x3 - c13
    e1, e2b = yy - yd, x2 - yd1
    if controller == "linear":
        u0 = c13 - k1 * e1 - k2 * e2b
    elif controller == "st":
        u0 = -(k1 * e2b) - k2 * spow12(e2b + k1 * e1)
    elif controller == "stsmc":
        u0 = -(k2 * spow12(e2b + k1 * spow23(e1)))
    elif controller == "ntsmc":
        u0 = -(k2 * cbrt(e1 + k1 * spow32(e2b)))
    elif controller == "tc":
        u0 = -(k1 * cbrt(e1)) - k2 * spow12(e2b)
    else:
        raise ValueError(f"unknown controller {controller!r}")
    return (base + (u0 + v)).e


def compare_bound(controller, gains, eps, state, sine_params, t_s, y) -> float:
    """B(float, rounded inputs) + B(double, exact inputs) for one step."""
    total = 0.0
    for unit, rounded in ((2.0**-24, True), (2.0**-53, False)):
        E.unit = unit
        ref = sine(*sine_params, t_s)
        total += u_step_bound(controller, gains, eps, state, ref, y, unit, rounded)
    return total
