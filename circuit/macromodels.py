"""Device macro-models of the LM741 and the AD633, once for the solver, once for SPICE.

Each model is written twice, side by side, so that a change to one is seen in the
other: `expand_*` gives primitive elements for the MNA solver, `spice_*` the ngspice
subcircuit with the same values and the same laws (B-sources).

LM741 (two-pole-free, single dominant pole, the classic textbook macro-model):
  inputs: Rin between the pins, bias currents Ib +- Ios/2 into each pin;
  gain stage: a transconductance isat tanh(gm (vd + Vos)/isat) into a pole node p
  loaded by Rp || Cc.  gm/Cc = 2 pi GBW (unity-gain frequency), gm Rp = A0 (open-loop
  gain), isat/Cc = slew rate (a large vd saturates the stage: the slew limit);
  output: an ideal buffer V(out) = sat(V(p)), clamped a headroom below each rail
  (15 V - 14 V swing = 1 V typical), the clamp rounded over the last `KNEE_V`.
AD633: the core product P = (1 + scale_error)(X1 - X2)(Y1 - Y2)/10 V drives an output
  amplifier with one pole: Cs dV(s)/dt = isat tanh(gm (P + V(Z) + offset - V(s))/isat),
  gm/Cs = 2 pi BW, isat/Cs = slew rate; W = sat(V(s)).  With W fed back to Z through a
  divider the closed-loop gain is the divider's 1 + Rg/Rf and the bandwidth BW divided
  by it, as the datasheet says.
Cc = 30 pF is the LM741's own compensation capacitor; Cs = 10 pF is a scale choice
(only gm/Cs and isat/Cs matter).
"""

from __future__ import annotations

import math
from dataclasses import dataclass

from circuit.elements import (
    GROUND,
    LAW_PRODUCT_TANH,
    LAW_SAT,
    LAW_TANH_GM,
    Cap,
    Element,
    ISrc,
    Law,
    NlCurrent,
    NlVoltage,
    Res,
)
from circuit.netlist import Multiplier, OpAmp
from circuit.parts import MultiplierParams, OpAmpParams

CC_F = 30e-12  # LM741 internal compensation capacitor
CS_F = 10e-12  # AD633 output-stage pole capacitor (scale only)
KNEE_V = 0.5  # the output clamps are linear up to 0.5 V from their limit
NOMINAL_RAIL_V = 15.0  # the datasheets' output swings are quoted on +-15 V


@dataclass(frozen=True)
class OpAmpMacro:
    gm_s: float
    isat_a: float
    rp_ohm: float
    cc_f: float
    vos_v: float
    ib_p_a: float
    ib_n_a: float
    rin_ohm: float
    headroom_v: float  # output clamps at V(vcc) - headroom and V(vee) + headroom


@dataclass(frozen=True)
class MultiplierMacro:
    gm_s: float
    isat_a: float
    cs_f: float
    k_per_v: float  # (1 + scale error) / 10 V
    offset_v: float
    headroom_v: float


def opamp_macro(p: OpAmpParams) -> OpAmpMacro:
    gm = 2.0 * math.pi * p.gbw_hz * CC_F
    return OpAmpMacro(
        gm_s=gm, isat_a=p.slew_v_per_s * CC_F, rp_ohm=p.open_loop_gain / gm, cc_f=CC_F,
        vos_v=p.offset_voltage_v, ib_p_a=p.noninverting_input_current_a,
        ib_n_a=p.inverting_input_current_a, rin_ohm=p.input_resistance_ohm,
        headroom_v=NOMINAL_RAIL_V - p.v_out_max_v,
    )


def multiplier_macro(p: MultiplierParams) -> MultiplierMacro:
    return MultiplierMacro(
        gm_s=2.0 * math.pi * p.bandwidth_hz * CS_F, isat_a=p.slew_v_per_s * CS_F, cs_f=CS_F,
        k_per_v=(1.0 + p.scale_error) / 10.0, offset_v=p.output_offset_v,
        headroom_v=NOMINAL_RAIL_V - p.v_out_max_v,
    )


def _clamp(headroom_v: float, rails_v: tuple[float, float]) -> tuple[float, float, float]:
    vee, vcc = rails_v
    return (vee + headroom_v, vcc - headroom_v, KNEE_V)


def expand_opamp(a: OpAmp, m: OpAmpMacro, rails_v: tuple[float, float],
                 v_pole0: float = 0.0) -> list[Element]:
    """Primitive elements of one op-amp; internal node `<name>.p`."""
    p = f"{a.name}.p"
    return [
        Res(f"{a.name}.rin", a.inp, a.inn, m.rin_ohm),
        ISrc(f"{a.name}.ibp", a.inp, GROUND, m.ib_p_a),
        ISrc(f"{a.name}.ibn", a.inn, GROUND, m.ib_n_a),
        NlCurrent(f"{a.name}.gm", GROUND, p,
                  Law(LAW_TANH_GM, (m.isat_a, m.gm_s, m.vos_v), ((a.inp, a.inn),))),
        Res(f"{a.name}.rp", p, GROUND, m.rp_ohm),
        Cap(f"{a.name}.cc", p, GROUND, m.cc_f),
        NlVoltage(f"{a.name}.out", a.out, GROUND,
                  Law(LAW_SAT, _clamp(m.headroom_v, rails_v), ((p, GROUND),))),
    ]


def expand_multiplier(x: Multiplier, m: MultiplierMacro,
                      rails_v: tuple[float, float]) -> list[Element]:
    """Primitive elements of one AD633; internal node `<name>.s`."""
    s = f"{x.name}.s"
    core = Law(LAW_PRODUCT_TANH, (m.isat_a, m.gm_s, m.k_per_v, m.offset_v),
               ((x.x1, x.x2), (x.y1, x.y2), (x.z, s)))
    return [
        NlCurrent(f"{x.name}.gm", GROUND, s, core),
        Cap(f"{x.name}.cs", s, GROUND, m.cs_f),
        NlVoltage(f"{x.name}.out", x.w, GROUND,
                  Law(LAW_SAT, _clamp(m.headroom_v, rails_v), ((s, GROUND),))),
    ]


def _g(x: float) -> str:
    return repr(float(x))


def _spice_sat(x: str, headroom_v: float) -> str:
    hi = f"(v(vcc)-{_g(headroom_v + KNEE_V)})"
    lo = f"(v(vee)+{_g(headroom_v + KNEE_V)})"
    k = _g(KNEE_V)
    return (f"{x} > {hi} ? {hi}+{k}*tanh(({x}-{hi})/{k}) : "
            f"({x} < {lo} ? {lo}+{k}*tanh(({x}-{lo})/{k}) : {x})")


def spice_opamp(name: str, m: OpAmpMacro) -> list[str]:
    """`.subckt name inp inn out vcc vee params: vp0=0` (vp0: initial pole voltage)."""
    return [
        f".subckt {name} inp inn out vcc vee params: vp0=0",
        "* LM741 macro-model: see circuit/macromodels.py",
        f"rin inp inn {_g(m.rin_ohm)}",
        f"ibp inp 0 dc {_g(m.ib_p_a)}",
        f"ibn inn 0 dc {_g(m.ib_n_a)}",
        f"bgm 0 p i = {_g(m.isat_a)}*tanh({_g(m.gm_s / m.isat_a)}*(v(inp)-v(inn)+{_g(m.vos_v)}))",
        f"rp p 0 {_g(m.rp_ohm)}",
        f"cc p 0 {_g(m.cc_f)} ic={{vp0}}",
        f"bout out 0 v = {_spice_sat('v(p)', m.headroom_v)}",
        f".ends {name}",
    ]


def spice_multiplier(name: str, m: MultiplierMacro) -> list[str]:
    """`.subckt name x1 x2 y1 y2 z w vcc vee params: vs0=0`."""
    core = f"{_g(m.k_per_v)}*(v(x1)-v(x2))*(v(y1)-v(y2))+v(z)-v(s)+{_g(m.offset_v)}"
    return [
        f".subckt {name} x1 x2 y1 y2 z w vcc vee params: vs0=0",
        "* AD633 macro-model: see circuit/macromodels.py",
        f"bgm 0 s i = {_g(m.isat_a)}*tanh({_g(m.gm_s / m.isat_a)}*({core}))",
        f"cs s 0 {_g(m.cs_f)} ic={{vs0}}",
        f"bout w 0 v = {_spice_sat('v(s)', m.headroom_v)}",
        f".ends {name}",
    ]
