"""A thin ctypes shim for the DAQmx calls nidaqmx 1.7.0 does not wrap.

DAQmxWaitForNextSampleClock (with its isLate flag) and the real-time properties
ConvLateErrorsToWarnings, ReportMissedSamp and WaitForNextSampClkWaitMode. It uses the
library nidaqmx has already loaded (`nidaqmx._lib.lib_importer.windll`, the handle
nidaqmx itself calls through), so there is one DAQmx in the process and nidaqmx's task
handles (`task._handle`) are valid here. Negative status codes go through nidaqmx's
own check_for_error, so the caller sees the real nidaqmx error types.

Signatures from NIDAQmx.h:
  int32 DAQmxWaitForNextSampleClock(TaskHandle, float64 timeout, bool32 *isLate)
  int32 DAQmxSetRealTimeConvLateErrorsToWarnings(TaskHandle, bool32)
  int32 DAQmxSetRealTimeReportMissedSamp(TaskHandle, bool32)
  int32 DAQmxSetRealTimeWaitForNextSampClkWaitMode(TaskHandle, int32)
"""

from __future__ import annotations

import ctypes
from collections.abc import Callable

# A late period, as an error (ConvLateErrorsToWarnings off) or as a warning (on):
# -209802 WaitForNextSampleClock detected a missed sample clock, -209801 write and
# -209800 read not complete before the next sample clock (nidaqmx.error_codes).
LATE_CODES = frozenset({-209802, -209801, -209800, 209802, 209801, 209800})

_TASK = ctypes.c_void_p  # TaskHandle is void* since NI-DAQmx 8.9 (nidaqmx._lib.TaskHandle)
_BOOL32 = ctypes.c_uint


class DaqmxShim:
    """The unwrapped calls, bound to one loaded DAQmx library."""

    def __init__(self, lib, check_for_error: Callable[[int], None]) -> None:
        self._lib = lib  # nidaqmx's DaqFunctionImporter (or any object with the C functions)
        self._check = check_for_error

    @classmethod
    def from_nidaqmx(cls) -> DaqmxShim:
        """The shim on nidaqmx's own library handle (raises DaqNotFoundError without it)."""
        from nidaqmx._lib import lib_importer
        from nidaqmx._library_interpreter import LibraryInterpreter

        return cls(lib_importer.windll, LibraryInterpreter().check_for_error)

    def _fn(self, name: str, argtypes: list) -> Callable[..., int]:
        fn = getattr(self._lib, name)
        if fn.argtypes is None:
            fn.argtypes = argtypes
            fn.restype = ctypes.c_int32
        return fn

    def _set(self, name: str, ctype, task_handle, value) -> None:
        code = self._fn(name, [_TASK, ctype])(task_handle, value)
        if code < 0:
            self._check(code)

    def set_conv_late_errors_to_warnings(self, task_handle, on: bool) -> None:
        self._set("DAQmxSetRealTimeConvLateErrorsToWarnings", _BOOL32, task_handle, int(on))

    def set_report_missed_samp(self, task_handle, on: bool) -> None:
        self._set("DAQmxSetRealTimeReportMissedSamp", _BOOL32, task_handle, int(on))

    def set_wait_mode(self, task_handle, mode: int) -> None:
        self._set("DAQmxSetRealTimeWaitForNextSampClkWaitMode", ctypes.c_int32, task_handle,
                  mode)

    def make_waiter(self, task_handle, timeout_s: float) -> Callable[[], bool]:
        """A per-period call: block until the next sample clock; True if the period was late.

        The isLate flag and its byref are allocated once here, not per call. A late
        status (error or warning) is a late period, never an exception; any other
        negative status raises the nidaqmx error.
        """
        fn = self._fn("DAQmxWaitForNextSampleClock",
                      [_TASK, ctypes.c_double, ctypes.POINTER(_BOOL32)])
        is_late = _BOOL32(0)
        ref = ctypes.byref(is_late)
        check, late_codes = self._check, LATE_CODES

        def wait_next_sample_clock() -> bool:
            code = fn(task_handle, timeout_s, ref)
            if code:
                if code in late_codes:
                    return True
                if code < 0:
                    check(code)
            return is_late.value != 0

        return wait_next_sample_clock
