"""`--device ngspice`: the exported netlist run in libngspice as the plant, in the loop.

The same bench as `--device sim` (ADC/DAC range and quantization, noise, I/O delay,
lockstep virtual time): a `SimDevice` around an `NgspiceBoard` instead of a Python
board model, so the two devices differ only in who integrates the circuit.
[device_options]: reltol (default 1e-6) and tmax_s (largest ngspice step, default
one period) trade speed for accuracy.
"""

from __future__ import annotations

from circuit.netlist import BOARD
from circuit.ngspice_board import NgspiceBoard
from circuit.ngspice_lib import unavailable_reason
from circuit.spice import SpiceOptions
from drivers.base import DeviceError
from sim_backend.converters import Converter
from sim_backend.device import SimDevice

_OPTIONS = ("reltol", "tmax_s")


class NgspiceDevice(SimDevice):
    """A `SimDevice` whose board is ngspice; closing it stops ngspice's thread."""

    model: NgspiceBoard

    def open(self, rate_hz: float) -> None:
        reason = unavailable_reason()
        if reason is not None:
            raise DeviceError(reason)
        super().open(rate_hz)
        self.model.step_hint_s = self.period_s

    def stop(self) -> None:
        super().stop()
        self.model.close()

    def close(self) -> None:
        self.model.close()


def make_ngspice_device(cfg) -> NgspiceDevice:
    s = cfg.sim
    opts = dict(cfg.device_options)
    unknown = set(opts) - set(_OPTIONS)
    if unknown:
        raise ValueError(f"unknown ngspice device option(s) {sorted(unknown)} "
                         f"(known: {', '.join(_OPTIONS)})")
    spice = SpiceOptions(reltol=float(opts.get("reltol", SpiceOptions.reltol)))
    model = NgspiceBoard(BOARD.with_rails(s.rail_v), s.parts, options=spice,
                         tstop_s=cfg.duration_s + 1.0, step_hint_s=cfg.period_s,
                         tmax_s=opts.get("tmax_s"))
    return NgspiceDevice(
        model, adc=Converter(s.range_v, s.adc_bits), dac=Converter(s.range_v, s.dac_bits),
        noise_std_v=s.noise_std_v, io_delay_periods=s.io_delay_periods, seed=s.seed,
        x0_v=(s.x1_0_v, s.x2_0_v), name="ngspice",
    )
