"""The command channel: validation in a gateway process, the swap in the loop.

    hil ctl  --REQ-->  gateway (REP, 127.0.0.1 or CURVE)  --REQ-->  loop (REP, 127.0.0.1)

Validating a new reference means sampling it over the run (`check_reference`, 5-50 ms
of Python): done in the loop's thread it would cost tens of periods, and done in a
thread of the loop's process it would hold the GIL for 5 ms slices. So a separate
gateway process validates every request against the run's configuration (hil.config,
hil.reference, hil.gains, DAC/ADC limits) and forwards only valid, complete parameter
sets; the loop polls its own socket with zero timeout at block boundaries (every 10 ms,
between two periods), builds the new objects (microseconds) and swaps them in whole.
A bad request gets an error reply from the gateway and never reaches the loop.

Requests (msgpack maps): {"cmd": "status" | "stop"}, {"cmd": "set_reference",
"reference": {"kind": ..., params}}, {"cmd": "set_disturbance", "disturbance": {...}},
{"cmd": "set_gains", "controller": {k: v}, "observer": {k: v}}, {"cmd":
"switch_controller", "controller": name, "gains": {k: v}}. Replies: {"ok": True, ...}
or {"ok": False, "error": "one line"}.
"""

from __future__ import annotations

import argparse
import dataclasses
import math
import os
import sys
import threading
from dataclasses import replace

import msgpack
import zmq

from hil import config as config_mod
from hil.config import RunConfig
from hil.errors import ConfigError, HilError

COMMANDS = ("status", "stop", "set_reference", "set_disturbance", "set_gains",
            "switch_controller")
LOOP_TIMEOUT_MS = 3000
MAX_REQUESTS_PER_BLOCK = 4


def _numbers(what: str, params: dict) -> None:
    for k, v in params.items():
        if k == "components" and isinstance(v, list):
            for c in v:
                if not isinstance(c, dict):
                    raise ConfigError(f"{what}: components must be tables")
                _numbers(what, c)
        elif isinstance(v, bool) or not isinstance(v, int | float):
            raise ConfigError(f"{what}: {k} must be a number, got {v!r}")
        elif not math.isfinite(v):
            raise ConfigError(f"{what}: {k} must be finite, got {v}")


def _table(req: dict, key: str) -> dict:
    value = req.get(key, {})
    if not isinstance(value, dict) or not all(isinstance(k, str) for k in value):
        raise ConfigError(f"{key} must be a map of name to number")
    return value


class Validator:
    """The gateway's copy of the run's parameters; turns requests into loop operations."""

    def __init__(self, cfg: RunConfig, u_range_v, y_range_v) -> None:
        self.cfg = cfg
        self.u_range_v, self.y_range_v = tuple(u_range_v), tuple(y_range_v)

    def check(self, req) -> tuple[dict, RunConfig]:
        """(operation for the loop, configuration after it); ConfigError if invalid."""
        from hil.experiment import check_reference, resolved_gains, signals

        if not isinstance(req, dict) or not isinstance(req.get("cmd"), str):
            raise ConfigError("malformed request: expected a map with a 'cmd' string")
        cmd = req["cmd"]
        if cmd not in COMMANDS:
            raise ConfigError(f"unknown command {cmd!r} (known: {', '.join(COMMANDS)})")
        allowed = {"status": set(), "stop": set(), "set_reference": {"reference"},
                   "set_disturbance": {"disturbance"}, "set_gains": {"controller", "observer"},
                   "switch_controller": {"controller", "gains"}}[cmd]
        extra = set(req) - allowed - {"cmd"}
        if extra:
            raise ConfigError(f"{cmd}: unexpected field(s) {', '.join(sorted(extra))}")
        cfg = self.cfg
        if cmd in ("status", "stop"):
            return {"op": cmd}, cfg
        if cmd in ("set_reference", "set_disturbance"):
            key = cmd[4:]
            spec = req.get(key)
            if not isinstance(spec, dict) or not isinstance(spec.get("kind"), str):
                raise ConfigError(f"{cmd}: {key} must be a map with a 'kind'")
            params = {k: v for k, v in spec.items() if k != "kind"}
            _numbers(key, params)
            new = config_mod.from_dict({key: dict(spec)}, cfg)
            ref, dist = signals(new)
            check_reference(new, ref, dist, self.u_range_v, self.y_range_v)
            sc = getattr(new, key)
            return {"op": key, "kind": sc.kind, "params": sc.params}, new
        if cmd == "set_gains":
            ctl, obs = _table(req, "controller"), _table(req, "observer")
            if not ctl and not obs:
                raise ConfigError("set_gains: give controller and/or observer gains")
            _numbers("gains", {**ctl, **obs})
            new = config_mod.from_dict({"gains": {"controller": ctl, "observer": obs}}, cfg)
        else:
            name = req.get("controller")
            if not isinstance(name, str):
                raise ConfigError("switch_controller: controller must be a name")
            gains = _table(req, "gains")
            _numbers("gains", gains)
            base = replace(cfg, gains=replace(cfg.gains, controller={}))
            new = config_mod.from_dict({"controller": name,
                                        "gains": {"controller": gains}}, base)
        og, cg = resolved_gains(new)
        op = {"op": "controller" if cmd == "switch_controller" else "gains",
              "controller": new.controller, "controller_gains": vars(cg),
              "observer_gains": vars(og)}
        return op, new


# -- the loop's side ------------------------------------------------------------------


def _plain(x):
    if dataclasses.is_dataclass(x):
        return {"type": type(x).__name__, **{k: _plain(v) for k, v in vars(x).items()}}
    if isinstance(x, tuple | list):
        return [_plain(v) for v in x]
    if isinstance(x, float) and not math.isfinite(x):
        return None
    return x


class LoopControl:
    """Answers the gateway at block boundaries and swaps parameters in whole.

    Also a BlockSink: it keeps the newest row for `status` (a view, no copy)."""

    def __init__(self, ctx: zmq.Context, law, period_s: float, stop, *, pacer=None,
                 publisher=None, n_planned: int = 0) -> None:
        from hil.telemetry import bind_socket

        self.sock = ctx.socket(zmq.REP)
        self.sock.setsockopt(zmq.LINGER, 0)
        self.endpoint = bind_socket(self.sock, "127.0.0.1", 0)
        self.law, self.h, self.stop = law, period_s, stop
        self.pacer, self.pub, self.n_planned = pacer, publisher, n_planned
        self.last_row = None
        self.applied: list[dict] = []  # (t_s, what) of every change, for the summary
        self.disturbance = None  # the Signal in force when changed by a command

    def push(self, block, first_index: int) -> None:
        self.last_row = block[-1]

    def close(self) -> None:
        self.sock.close()

    def poll(self, k: int):
        """Handle waiting requests; returns a new disturbance Signal or None."""
        new_dist = None
        for _ in range(MAX_REQUESTS_PER_BLOCK):
            if not self.sock.poll(0, zmq.POLLIN):  # median 8 us here vs 13 for EVENTS
                break
            raw = self.sock.recv(zmq.NOBLOCK)
            try:
                reply, dist = self._apply(msgpack.unpackb(raw), k)
                new_dist = dist if dist is not None else new_dist
            except Exception as exc:  # never let a request end the loop
                reply = {"ok": False, "error": f"loop refused: {type(exc).__name__}: {exc}"}
            self.sock.send(msgpack.packb(reply, default=str), zmq.NOBLOCK)
        return new_dist

    def _apply(self, m: dict, k: int):
        from hil.controllers import make_controller
        from hil.gains import ControllerGains, ObserverGains
        from hil.observer import HosmObserver
        from hil.reference import build_signal

        op, t, law = m["op"], k * self.h, self.law
        dist = None
        if op == "status":
            return {"ok": True, **self.status(k)}, None
        if op == "stop":
            self.stop.request("stop command")
            what = "stop requested"
        elif op == "reference":
            law.reference = build_signal(m["kind"], m["params"])
            what = f"reference -> {m['kind']} {m['params']}"
        elif op == "disturbance":
            dist = self.disturbance = build_signal(m["kind"], m["params"])
            what = f"disturbance -> {m['kind']} {m['params']}"
        elif op in ("gains", "controller"):
            old_obs = law.observer
            og = ObserverGains(**m["observer_gains"])
            if (og.k1, og.k2, og.k3) != (old_obs.k1, old_obs.k2, old_obs.k3):
                obs = HosmObserver(og, old_obs.eps, old_obs.h_s,
                                   "taylor" if old_obs.taylor else "euler")
                obs.reset(old_obs.x1, old_obs.x2, old_obs.x3)
                law.observer = obs
            new = make_controller(m["controller"], ControllerGains(**m["controller_gains"]),
                                  self.h)
            self._bumpless(law.controller, new, t)
            what = (f"controller {type(law.controller).name} -> {new.name}" if op == "controller"
                    else "gains changed") + f" ({m['controller_gains']})"
            law.controller = new
        else:
            raise ValueError(f"unknown operation {op!r}")
        self.applied.append({"t_s": t, "change": what})
        if self.pub is not None:
            self.pub.event(t, what)
        return {"ok": True, "applied_at_s": t, "change": what}, dist

    def _bumpless(self, old, new, t_s: float) -> None:
        """Give `new` the integral state that makes its output equal the old one's at y
        predicted for the next sample (last y + h x2_hat): u does not jump at the switch
        beyond the controllers' own per-period change."""
        y = float(self.last_row[3]) if self.last_row is not None else 0.0
        y += self.h * self.law.observer.x2
        _, e1, e2b, c13 = self.law.shared_terms(t_s, y)
        u_term = old.terms(e1, e2b, c13)[0] + old.v
        new.match_output(u_term, e1, e2b, c13)
        new.s = old.s

    def status(self, k: int) -> dict:
        law, row = self.law, self.last_row
        ctl, obs = law.controller, law.observer
        return {
            "t_s": k * self.h, "samples": k, "samples_planned": self.n_planned,
            "controller": ctl.name,
            "gains": {"controller": {n: getattr(ctl, n) for n in ("k1", "k2", "k3", "k4")},
                      "observer": {n: getattr(obs, n) for n in ("k1", "k2", "k3")}},
            "overruns": self.pacer.overruns if self.pacer is not None else 0,
            "last_y_v": None if row is None else _plain(float(row[3])),
            "last_u_cmd_v": None if row is None else _plain(float(row[4])),
            "last_u_dac_v": None if row is None else _plain(float(row[5])),
            "reference": _plain(law.reference),
            "disturbance": _plain(self.disturbance) if self.disturbance is not None else None,
            "stop_requested": self.stop.reason,
        }


# -- the gateway process ----------------------------------------------------------------


class _LoopLink:
    """Lazy Pirate REQ to the loop: a request that times out closes and reopens the socket."""

    def __init__(self, ctx: zmq.Context, endpoint: str) -> None:
        self.ctx, self.endpoint = ctx, endpoint
        self.sock = self._open()

    def _open(self) -> zmq.Socket:
        s = self.ctx.socket(zmq.REQ)
        s.setsockopt(zmq.LINGER, 0)
        s.connect(self.endpoint)
        return s

    def call(self, op: dict) -> dict:
        self.sock.send(msgpack.packb(op))
        if self.sock.poll(LOOP_TIMEOUT_MS, zmq.POLLIN):
            return msgpack.unpackb(self.sock.recv())
        self.sock.close()
        self.sock = self._open()
        return {"ok": False, "error": "the loop did not answer (not running, or finished)"}


def handle(validator: Validator, link: _LoopLink, raw: bytes) -> dict:
    try:
        req = msgpack.unpackb(raw)
    except Exception:
        return {"ok": False, "error": "malformed request: not msgpack"}
    try:
        op, new_cfg = validator.check(req)
    except HilError as exc:
        return {"ok": False, "error": str(exc)}
    except (ValueError, TypeError) as exc:
        return {"ok": False, "error": f"invalid request: {exc}"}
    reply = link.call(op)
    if reply.get("ok"):
        validator.cfg = new_cfg
    return reply


def _parent_alive(pid: int | None) -> bool:
    return pid is None or os.getppid() == pid


def serve(argv: list[str] | None = None) -> int:
    """`python -m hil.commands ...`: the gateway, started by the loop's process."""
    p = argparse.ArgumentParser(prog="hil-gateway")
    p.add_argument("--config", required=True)
    p.add_argument("--u-range", type=float, nargs=2, required=True)
    p.add_argument("--y-range", type=float, nargs=2, required=True)
    p.add_argument("--loop", required=True, help="the loop's internal command endpoint")
    p.add_argument("--host", default="127.0.0.1")
    p.add_argument("--port", type=int, default=0)
    p.add_argument("--curve-dir")
    p.add_argument("--telemetry-from", help="loop's telemetry endpoint to re-publish")
    p.add_argument("--telemetry-host")
    p.add_argument("--telemetry-port", type=int, default=0)
    p.add_argument("--parent-pid", type=int)
    a = p.parse_args(argv)
    from hil import curve
    from hil.telemetry import SOCKET_BUF_BYTES, bind_socket

    try:
        cfg = config_mod.load(a.config)
    except HilError as exc:
        print(f"hil gateway: error: {exc}", file=sys.stderr)
        return 2
    ctx = zmq.Context()
    if a.curve_dir:
        curve.start_authenticator(ctx, a.curve_dir)
    rep = ctx.socket(zmq.REP)
    rep.setsockopt(zmq.LINGER, 0)
    server_opts = curve.server_options(a.curve_dir) if a.curve_dir else {}
    for opt, v in server_opts.items():
        rep.setsockopt(opt, v)
    try:
        cmd_ep = bind_socket(rep, a.host, a.port)
    except zmq.ZMQError as exc:
        print(f"CMD-ERROR cannot bind the command socket {a.host}:{a.port}: {exc}", flush=True)
        return 2
    tel_ep = ""
    if a.telemetry_from:  # re-publish the loop's blocks beyond localhost, under CURVE
        xsub, xpub = ctx.socket(zmq.XSUB), ctx.socket(zmq.XPUB)
        xsub.setsockopt(zmq.RCVBUF, SOCKET_BUF_BYTES)
        for opt, v in server_opts.items():
            xpub.setsockopt(opt, v)
        xsub.connect(a.telemetry_from)
        try:
            tel_ep = bind_socket(xpub, a.telemetry_host, a.telemetry_port)
        except zmq.ZMQError as exc:
            print(f"CMD-ERROR cannot bind the telemetry socket: {exc}", flush=True)
            return 2
        threading.Thread(target=zmq.proxy, args=(xsub, xpub), daemon=True).start()
    print(f"CMD {cmd_ep} {tel_ep}", flush=True)
    validator = Validator(cfg, a.u_range, a.y_range)
    link = _LoopLink(ctx, a.loop)
    while _parent_alive(a.parent_pid):
        if rep.poll(200, zmq.POLLIN):
            raw = rep.recv()
            rep.send(msgpack.packb(handle(validator, link, raw), default=str))
    return 0


if __name__ == "__main__":
    sys.exit(serve())
