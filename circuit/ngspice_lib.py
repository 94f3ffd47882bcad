"""A thin ctypes binding of libngspice (Debian package libngspice0, ngspice 39).

Only what co-simulation needs: ngSpice_Init, ngSpice_Init_Sync, ngSpice_Command,
ngSpice_Circ, ngSpice_running. libngspice is one simulator per process, so the
binding is a process-wide singleton that forwards each callback to the one active
`Client` (set with `attach`).
"""

from __future__ import annotations

import ctypes
import ctypes.util
import threading
from collections import deque
from ctypes import (
    CFUNCTYPE,
    POINTER,
    Structure,
    c_bool,
    c_char_p,
    c_double,
    c_int,
    c_void_p,
)

LIBRARY_NAMES = ("libngspice.so.0", "libngspice.so")


class VecValues(Structure):
    _fields_ = [("name", c_char_p), ("creal", c_double), ("cimag", c_double),
                ("is_scale", c_bool), ("is_complex", c_bool)]


class VecValuesAll(Structure):
    _fields_ = [("veccount", c_int), ("vecindex", c_int), ("vecsa", POINTER(POINTER(VecValues)))]


class VecInfo(Structure):
    _fields_ = [("number", c_int), ("vecname", c_char_p), ("is_real", c_bool),
                ("pdvec", c_void_p), ("pdvecscale", c_void_p)]


class VecInfoAll(Structure):
    _fields_ = [("name", c_char_p), ("title", c_char_p), ("date", c_char_p),
                ("type", c_char_p), ("veccount", c_int), ("vecs", POINTER(POINTER(VecInfo)))]


SendChar = CFUNCTYPE(c_int, c_char_p, c_int, c_void_p)
SendStat = CFUNCTYPE(c_int, c_char_p, c_int, c_void_p)
ControlledExit = CFUNCTYPE(c_int, c_int, c_bool, c_bool, c_int, c_void_p)
SendData = CFUNCTYPE(c_int, POINTER(VecValuesAll), c_int, c_int, c_void_p)
SendInitData = CFUNCTYPE(c_int, POINTER(VecInfoAll), c_int, c_void_p)
BGThreadRunning = CFUNCTYPE(c_int, c_bool, c_int, c_void_p)
GetVSRCData = CFUNCTYPE(c_int, POINTER(c_double), c_double, c_char_p, c_int, c_void_p)
GetISRCData = CFUNCTYPE(c_int, POINTER(c_double), c_double, c_char_p, c_int, c_void_p)
GetSyncData = CFUNCTYPE(c_int, c_double, POINTER(c_double), c_double, c_int, c_int, c_int,
                        c_void_p)


class NgspiceUnavailableError(RuntimeError):
    """libngspice cannot be loaded (install the Debian package libngspice0)."""


class Client:
    """What a co-simulation implements; the default does nothing."""

    def on_init(self, names: list[str]) -> None: ...
    def on_data(self, values: ctypes._Pointer) -> None: ...
    def vsrc(self, time_s: float, name: str) -> float:
        return 0.0
    def sync(self, time_s: float, delta_s: float, location: int) -> float:
        return delta_s
    def on_thread(self, exited: bool) -> None: ...


class Ngspice:
    """The loaded library and its callbacks (keep the CFUNCTYPE objects alive)."""

    def __init__(self) -> None:
        lib = None
        errors = []
        for name in (*LIBRARY_NAMES, ctypes.util.find_library("ngspice")):
            if not name:
                continue
            try:
                lib = ctypes.CDLL(name)
                break
            except OSError as exc:
                errors.append(str(exc))
        if lib is None:
            raise NgspiceUnavailableError("libngspice not found (apt-get install libngspice0): "
                                     + "; ".join(errors))
        self.lib = lib
        lib.ngSpice_Command.argtypes = [c_char_p]
        lib.ngSpice_Command.restype = c_int
        lib.ngSpice_Circ.argtypes = [POINTER(c_char_p)]
        lib.ngSpice_Circ.restype = c_int
        lib.ngSpice_running.restype = c_bool
        self.client: Client = Client()
        self.output: deque[str] = deque(maxlen=200)
        self.exited = False
        self._cb = (
            SendChar(self._send_char), SendStat(self._send_stat), ControlledExit(self._exit),
            SendData(self._send_data), SendInitData(self._send_init),
            BGThreadRunning(self._bg_running),
        )
        self._sync_cb = (GetVSRCData(self._vsrc), GetISRCData(self._isrc),
                         GetSyncData(self._sync))
        lib.ngSpice_Init(*self._cb, None)
        ident = c_int(0)
        lib.ngSpice_Init_Sync(*self._sync_cb, ctypes.byref(ident), None)
        self.lock = threading.Lock()  # one co-simulation at a time

    # -- callbacks (ngspice's thread) ---------------------------------------------------
    def _send_char(self, text, ident, user):
        self.output.append(text.decode(errors="replace"))
        return 0

    def _send_stat(self, text, ident, user):
        return 0

    def _exit(self, status, unload, quit_, ident, user):
        self.exited = True
        return 0

    def _send_data(self, values, count, ident, user):
        self.client.on_data(values)
        return 0

    def _send_init(self, info, ident, user):
        v = info.contents
        self.client.on_init([v.vecs[i].contents.vecname.decode() for i in range(v.veccount)])
        return 0

    def _bg_running(self, exited, ident, user):
        self.client.on_thread(bool(exited))
        return 0

    def _vsrc(self, value, time, name, ident, user):
        value[0] = self.client.vsrc(time, name.decode())
        return 0

    def _isrc(self, value, time, name, ident, user):
        value[0] = 0.0
        return 0

    def _sync(self, time, delta, old_delta, redo, ident, location, user):
        delta[0] = self.client.sync(time, delta[0], location)
        return 0

    # -- commands -----------------------------------------------------------------------
    def command(self, text: str) -> int:
        return self.lib.ngSpice_Command(text.encode())

    def circuit(self, netlist: str) -> None:
        lines = [ln.encode() for ln in netlist.splitlines() if ln.strip()]
        arr = (c_char_p * (len(lines) + 1))(*lines, None)
        if self.lib.ngSpice_Circ(arr) != 0:
            raise RuntimeError("ngspice rejected the netlist: " + self.last_output())

    def running(self) -> bool:
        return bool(self.lib.ngSpice_running())

    def last_output(self, n: int = 8) -> str:
        return " | ".join(list(self.output)[-n:])


_INSTANCE: Ngspice | None = None
_INSTANCE_ERROR: str | None = None


def ngspice() -> Ngspice:
    """The process's libngspice; raises NgspiceUnavailableError if it cannot be loaded."""
    global _INSTANCE, _INSTANCE_ERROR
    if _INSTANCE is None:
        if _INSTANCE_ERROR is not None:
            raise NgspiceUnavailableError(_INSTANCE_ERROR)
        try:
            _INSTANCE = Ngspice()
        except NgspiceUnavailableError as exc:
            _INSTANCE_ERROR = str(exc)
            raise
    return _INSTANCE


def unavailable_reason() -> str | None:
    """None if libngspice loads, else why not (for test skips)."""
    try:
        ngspice()
    except NgspiceUnavailableError as exc:
        return str(exc)
    return None
