"""Non-ideal part parameters, from the datasheet figures quoted in design/circuit.md.

Three sets: `ideal` (the derivation of eps and b), `typical` (datasheet typicals) and
`worst` (datasheet limits). Offsets and bias currents are given one sign (all
positive, currents flowing into the pins): a deterministic choice, since the sign of
a real part's offset is not known in advance.
"""

from __future__ import annotations

from dataclasses import dataclass, replace


@dataclass(frozen=True)
class OpAmpParams:
    """LM741 (TI SNOSC25C / Fairchild LM741)."""

    open_loop_gain: float = 200e3  # 200 V/mV typ, 20 V/mV min
    gbw_hz: float = 1e6  # 0.44-1.5 MHz
    slew_v_per_s: float = 0.5e6  # 0.5 V/us
    v_out_max_v: float = 14.0  # +-14 V at 10 kOhm on +-15 V
    bias_current_a: float = 80e-9  # 80 nA typ, 500 nA max
    offset_current_a: float = 20e-9  # 20 nA typ, 200 nA max
    offset_voltage_v: float = 1e-3  # 1 mV typ, 5 mV max
    input_resistance_ohm: float = 2e6  # 2 MOhm typ, 0.3 MOhm min

    @property
    def inverting_input_current_a(self) -> float:
        """Current into the inverting pin: bias + half the offset current (stated sign)."""
        return self.bias_current_a + 0.5 * self.offset_current_a

    @property
    def noninverting_input_current_a(self) -> float:
        """Current into the non-inverting pin: bias - half the offset current."""
        return self.bias_current_a - 0.5 * self.offset_current_a


@dataclass(frozen=True)
class MultiplierParams:
    """AD633 (Analog Devices datasheet)."""

    scale_error: float = 0.0025  # 0.25 % typ; total error <= 2 % of full scale
    output_offset_v: float = 0.0  # not given in circuit.md; lumped into total error
    bandwidth_hz: float = 1e6  # small-signal, divided by the Z-divider gain
    slew_v_per_s: float = 20e6  # 20 V/us
    v_out_max_v: float = 11.0  # about +-11 V on +-15 V


@dataclass(frozen=True)
class PartSet:
    name: str
    opamp: OpAmpParams
    multiplier: MultiplierParams


_TYP_OA = OpAmpParams()
_TYP_M = MultiplierParams()

PART_SETS: dict[str, PartSet] = {
    "ideal": PartSet(
        "ideal",
        # Gain and bandwidth large but finite: 1e9 keeps the component model's MNA
        # matrix well conditioned (error ~ 1/A0 = 1e-9 V/V, far below ADC resolution).
        replace(_TYP_OA, open_loop_gain=1e9, gbw_hz=1e9, slew_v_per_s=1e12, v_out_max_v=1e3,
                bias_current_a=0.0, offset_current_a=0.0, offset_voltage_v=0.0,
                input_resistance_ohm=1e15),
        replace(_TYP_M, scale_error=0.0, output_offset_v=0.0, bandwidth_hz=1e9,
                slew_v_per_s=1e12, v_out_max_v=1e3),
    ),
    "typical": PartSet("typical", _TYP_OA, _TYP_M),
    # Typical dynamics (gain, bandwidth, slew, clamps, scale error) without the DC
    # errors (bias and offset currents, offset voltages): isolates the dynamic effects.
    "typical-nobias": PartSet(
        "typical-nobias",
        replace(_TYP_OA, bias_current_a=0.0, offset_current_a=0.0, offset_voltage_v=0.0),
        replace(_TYP_M, output_offset_v=0.0),
    ),
    "worst": PartSet(
        "worst",
        replace(_TYP_OA, open_loop_gain=20e3, gbw_hz=0.44e6, v_out_max_v=13.0,
                bias_current_a=500e-9, offset_current_a=200e-9, offset_voltage_v=5e-3,
                input_resistance_ohm=0.3e6),
        replace(_TYP_M, scale_error=0.02),
    ),
}


def part_set(name: str) -> PartSet:
    if name not in PART_SETS:
        raise ValueError(f"unknown part set {name!r} (choose from {', '.join(PART_SETS)})")
    return PART_SETS[name]
