"""Devices by name. Entries are import paths, so a vendor package (nidaqmx, serial)
is imported only when its device is chosen."""

from __future__ import annotations

import importlib
from collections.abc import Callable
from dataclasses import dataclass

from drivers.base import Device


@dataclass(frozen=True)
class DeviceEntry:
    factory: str  # "module:callable(config) -> Device"
    description: str


DEVICES: dict[str, DeviceEntry] = {
    "sim": DeviceEntry("sim_backend.device:make_sim_device",
                       "simulated board: a model of the circuit behind a +-10 V 16-bit DAQ"),
    "ngspice": DeviceEntry("drivers.ngspice:make_ngspice_device",
                           "the exported netlist in libngspice as the plant (lockstep "
                           "co-simulation), behind the same DAQ model as sim"),
    "mock": DeviceEntry("drivers.mock:make_mock_device",
                        "scripted y values for unit tests; records every write"),
    "nidaq": DeviceEntry("drivers.nidaq:make_nidaq_device", "NI-DAQmx board: AI y, AO u, HWTSP"),
}


def register(name: str, factory: str, description: str) -> None:
    DEVICES[name] = DeviceEntry(factory, description)


def device_factory(name: str) -> Callable[..., Device]:
    if name not in DEVICES:
        raise ValueError(f"unknown device {name!r} (choose from {', '.join(DEVICES)})")
    module, _, attr = DEVICES[name].factory.partition(":")
    return getattr(importlib.import_module(module), attr)
register("serial", "drivers.serial_device:make_serial_device", "MCU firmware over a serial link")
