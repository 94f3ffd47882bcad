"""NI-DAQmx failures as one line that names the problem and what to do.

DaqError messages are many lines (description, property, channel, task name, status
code); the loop's fault report and the CLI print one line, so the first line and the
status code are kept, with advice for the codes a bench meets when setting up.
"""

from __future__ import annotations

DRIVER_MISSING = (
    "the NI-DAQmx driver is not installed (nidaqmx.errors.DaqNotFoundError): install "
    "NI-DAQmx from ni.com/downloads (Windows), or `python -m nidaqmx installdriver` on a "
    "supported Ubuntu/RHEL/openSUSE release, then check the board with `hil devices`")
PACKAGE_MISSING = (
    "the nidaqmx Python package is not installed: pip install 'nidaqmx==1.7.0' "
    "(or pip install -e '.[nidaq]')")

# Status code -> advice (codes from nidaqmx.error_codes.DAQmxErrors).
_ADVICE = {
    -200220: "no such device: check the name in `hil devices` or NI MAX",
    -200324: "device absent or in use: check the cable/slot and close other DAQ programs",
    -200045: "device removed: reconnect it, then rerun",
    -200170: "no such physical channel: see `hil devices` for the device's channels",
    -200431: "channel of the wrong type: --ai needs an analog input, --ao an analog output",
    -200077: "invalid value for this device (rate, range or terminal configuration)",
    -200332: "sample rate too high for this device: lower --rate-hz",
    -200331: "sample rate too low for this device: raise --rate-hz",
    -201410: "rate too fast for hardware-timed single point on this device: lower --rate-hz",
    -200996: "this device cannot do hardware-timed single point: use --nidaq-timing software",
    -209857: "this device cannot do hardware-timed single point: use --nidaq-timing software",
    -200759: "AO range outside the DAC's: lower --ao-range-v",
    -200760: "AO range outside the DAC's gains: lower --ao-range-v",
    -201105: "the channel is reserved by another task: close other DAQ programs",
    -200022: "the resource is reserved by another task: close other DAQ programs",
    -200858: "AO was started before a sample was written (driver bug: please report)",
}


def first_line(exc: BaseException) -> str:
    text = str(exc).strip()
    return text.splitlines()[0].strip() if text else type(exc).__name__


def describe_daq_error(exc: BaseException) -> str:
    """One line: the code, DAQmx's first line and, for known codes, what to do."""
    code = getattr(exc, "error_code", None)
    head = first_line(exc)
    if code is None:
        return head
    advice = _ADVICE.get(code)
    return f"DAQmx error {code}: {head}" + (f" ({advice})" if advice else "")
