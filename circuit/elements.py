"""Primitive circuit elements: what the device macro-models expand into.

The component-level solver stamps these into a modified-nodal-analysis (MNA) matrix;
the SPICE export writes the same macro-models as subcircuits (circuit/macromodels.py
keeps the two side by side). Nonlinear elements are controlled sources whose value is
one of three laws of a few controlling voltages.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

GROUND = "0"

# Laws of the nonlinear controlled sources (codes shared with the numba kernel).
LAW_TANH_GM = 0  # isat tanh(gm (c0 + off) / isat): an input stage with slew limit
LAW_PRODUCT_TANH = 1  # isat tanh(gm (k c0 c1 + c2 + off) / isat): AD633 core + output stage
LAW_SAT = 2  # c0 clamped smoothly into [lo, hi], linear up to `knee` from either limit


@dataclass(frozen=True)
class Law:
    kind: int
    params: tuple[float, ...]  # TANH_GM: (isat, gm, off); PRODUCT: (isat, gm, k, off);
    # SAT: (lo, hi, knee)
    controls: tuple[tuple[str, str], ...]  # each control is V(p) - V(n)


@dataclass(frozen=True)
class Res:
    name: str
    a: str
    b: str
    ohm: float


@dataclass(frozen=True)
class Cap:
    """`state` caps hold the board's states (C1, C2); the others are macro-model poles."""

    name: str
    a: str
    b: str
    farad: float
    state: bool = False


@dataclass(frozen=True)
class VSrc:
    """V(a) - V(b) = volt, or the DAC value when `dac`."""

    name: str
    a: str
    b: str
    volt: float = 0.0
    dac: bool = False


@dataclass(frozen=True)
class ISrc:
    """A constant current `amp` flowing from node a through the source to node b."""

    name: str
    a: str
    b: str
    amp: float


@dataclass(frozen=True)
class NlCurrent:
    """Current law(c) flowing from node a through the source to node b."""

    name: str
    a: str
    b: str
    law: Law


@dataclass(frozen=True)
class NlVoltage:
    """V(a) - V(b) = law(c): an ideal controlled voltage source."""

    name: str
    a: str
    b: str
    law: Law


Element = Res | Cap | VSrc | ISrc | NlCurrent | NlVoltage


def sat(x: float, lo: float, hi: float, knee: float) -> float:
    """Identity inside [lo + knee, hi - knee], tanh-rounded to lo and hi outside (C1)."""
    if x > hi - knee:
        return hi - knee + knee * math.tanh((x - hi + knee) / knee)
    if x < lo + knee:
        return lo + knee + knee * math.tanh((x - lo - knee) / knee)
    return x
