"""One experiment from a RunConfig: law + device + loop + recording + metrics.

This is where the layers meet: the control law knows nothing of devices, devices
know nothing of the law, and the loop knows neither's internals.
"""

from __future__ import annotations

import contextlib
import math
import signal
import sys
from dataclasses import dataclass
from pathlib import Path

import numpy as np

from drivers.base import Device, DeviceError
from drivers.registry import device_factory
from hil import config as config_mod
from hil.config import RunConfig
from hil.controllers import make_controller
from hil.errors import ConfigError, HilError
from hil.gains import preset_gains, with_overrides
from hil.law import ControlLaw
from hil.loop import LoopOutcome, StopFlag, run_loop
from hil.metrics import table_v, timing_stats
from hil.observer import HosmObserver
from hil.pacing import DevicePacer, LockstepPacer, WallClockPacer, realtime_context
from hil.recording import make_run_dir, write_json, write_samples
from hil.reference import Signal, build_signal, sample
from hil.samples import COL, MemorySink


def resolved_gains(cfg: RunConfig):
    g = cfg.gains
    try:
        og, cg = preset_gains(g.preset, cfg.controller, xi=g.xi, zeta=g.zeta,
                              gain_set=g.gain_set)
        return with_overrides(og, g.observer), with_overrides(cg, g.controller)
    except ValueError as exc:
        raise ConfigError(str(exc)) from None


def signals(cfg: RunConfig) -> tuple[Signal, Signal]:
    out = []
    for what, spec in (("reference", cfg.reference), ("disturbance", cfg.disturbance)):
        try:
            out.append(build_signal(spec.kind, spec.params))
        except ValueError as exc:
            raise ConfigError(f"{what}: {exc}") from None
    return out[0], out[1]


def check_reference(cfg: RunConfig, ref: Signal, dist: Signal,
                    u_range_v: tuple[float, float], y_range_v: tuple[float, float]) -> None:
    """Refuse a reference the bench cannot follow: y_d outside the ADC range, or a
    feedforward input y_d'' + y_d - eps (1 - y_d^2) y_d' (+ w) outside the DAC range."""
    n = int(min(max(cfg.duration_s * 500.0, 2000), 100_000))
    t = np.linspace(0.0, cfg.duration_s, n)
    yd, yd1, yd2 = sample(ref, t).T
    w = sample(dist, t)[:, 0]
    lo, hi = y_range_v
    if yd.max() > hi or yd.min() < lo:
        raise ConfigError(f"reference leaves the ADC range [{lo:g}, {hi:g}] V "
                          f"(y_d from {yd.min():.3g} to {yd.max():.3g} V)")
    uff = yd2 + yd - cfg.model_eps * (1.0 - yd * yd) * yd1 + w
    lo, hi = u_range_v
    if uff.max() > hi or uff.min() < lo:
        raise ConfigError(f"reference needs u from {uff.min():.3g} to {uff.max():.3g} V, "
                          f"outside the DAC range [{lo:g}, {hi:.4g}] V: lower its amplitude "
                          f"or frequency")


def build_law(cfg: RunConfig, u_range_v: tuple[float, float]) -> ControlLaw:
    og, cg = resolved_gains(cfg)
    ref, _ = signals(cfg)
    obs = HosmObserver(og, cfg.model_eps, cfg.period_s, cfg.discretization)
    ctl = make_controller(cfg.controller, cg, cfg.period_s)
    return ControlLaw(obs, ctl, ref, cfg.model_eps, u_range_v)


def make_device(cfg: RunConfig) -> Device:
    try:
        factory = device_factory(cfg.device)
        return factory(cfg)
    except ValueError as exc:
        raise ConfigError(str(exc)) from None


def choose_pacer(cfg: RunConfig, dev: Device):
    """(paced, pacer): the device's clock if it has one; else the wall clock for
    hardware or --realtime; else virtual time (lockstep)."""
    paced = cfg.realtime or not dev.info.virtual_time
    if dev.info.paces_loop:
        return paced, DevicePacer(dev)
    if paced:
        return paced, WallClockPacer(cfg.period_s, cfg.pacing.spin_us * 1e-6)
    return paced, LockstepPacer()


@dataclass
class RunResult:
    run_dir: Path
    summary: dict
    outcome: LoopOutcome
    table: np.ndarray


@contextlib.contextmanager
def _stop_on_signals(stop: StopFlag):
    """SIGINT/SIGTERM request a stop at the next period (a second SIGINT interrupts)."""
    def handler(signum, frame):
        if signum == signal.SIGINT and stop.reason is not None:
            raise KeyboardInterrupt
        stop.request(signal.Signals(signum).name)

    old = {}
    try:
        for sig in (signal.SIGINT, signal.SIGTERM):
            old[sig] = signal.signal(sig, handler)
    except ValueError:  # not the main thread: no handlers, the caller stops us
        pass
    try:
        yield
    finally:
        for sig, h in old.items():
            signal.signal(sig, h)


class _Progress:
    """A one-line progress display on stderr for runs long enough to need it."""

    def __init__(self, n: int, enabled: bool) -> None:
        self.bar = None
        if enabled:
            from tqdm import tqdm

            self.bar = tqdm(total=n, unit="sa", unit_scale=True, mininterval=0.5, delay=1.0,
                            leave=False, file=sys.stderr, desc="run")
        self._last = 0

    def __call__(self, k: int) -> None:
        if self.bar is not None:
            self.bar.update(k - self._last)
            self._last = k

    def close(self) -> None:
        if self.bar is not None:
            self.bar.close()


def run(
    cfg: RunConfig, *, device: Device | None = None, progress: bool = False,
    write: bool = True, extra_sinks=(), on_block=None, stop: StopFlag | None = None,
    service=None,
) -> RunResult:
    """Run one experiment; writes the run folder unless write=False.

    `service`: telemetry, commands and consumer processes, as hil.service.ServiceOptions
    or a dict of the fields asked for (see hil.service.options_for; None: paced runs
    with a run folder get the streaming recorder and the command channel, lockstep runs
    nothing)."""
    config_mod.validate(cfg)
    ref, dist = signals(cfg)
    dev = device if device is not None else make_device(cfg)
    check_reference(cfg, ref, dist, dev.info.u_range_v, dev.info.y_range_v)
    law = build_law(cfg, dev.info.u_range_v)
    run_dir = make_run_dir(cfg.out_dir, cfg.name or f"{cfg.controller}-{cfg.device}") \
        if write else None

    paced, pacer = choose_pacer(cfg, dev)
    block_rows = max(1, round(cfg.rate_hz * (0.01 if paced else 1.0)))
    mem = MemorySink()
    stop = stop or StopFlag()
    # A progress line only where someone watches it (a terminal) and a run is long.
    bar = _Progress(cfg.n_samples, progress and cfg.duration_s >= 5.0 and sys.stderr.isatty())

    from hil import service as service_mod

    svc_opts = service_mod.options_for(paced, write, service)
    svc = None
    if svc_opts is not None:
        if run_dir is not None:  # on disk before the loop starts: a killed run keeps it
            (run_dir / "config.toml").write_text(config_mod.dumps(cfg))
        svc = service_mod.LoopService(svc_opts, cfg, dev.info, law, pacer, stop, run_dir,
                                      run_dir / "config.toml" if run_dir else None)

    def hooks(k: int):
        bar(k)
        new_w = svc.on_block(k) if svc is not None else None
        if on_block is not None:
            on_block(k)
        return new_w

    p = cfg.pacing
    rt_ctx = realtime_context(fifo=p.fifo, priority=p.fifo_priority, mlock=p.mlock, cpu=p.cpu) \
        if paced else contextlib.nullcontext(None)
    try:
        try:
            dev.open(cfg.rate_hz)
        except DeviceError as exc:
            dev.close()
            raise HilError(f"{cfg.device}: {exc}") from None
        try:
            if svc is not None:  # consumers connected before the first period
                svc.start()
                extra_sinks = (*extra_sinks, *svc.sinks())
            with _stop_on_signals(stop), rt_ctx as rt:
                outcome = (getattr(dev, "loop_runner", None) or run_loop)(  # serial: on the MCU
                    dev, law, cfg.n_samples, cfg.period_s, [mem, *extra_sinks], pacer,
                    disturbance=dist, block_rows=block_rows, stop=stop, on_block=hooks,
                    max_overruns=p.max_overruns,
                )
        finally:
            bar.close()
            dev.close()
        table = mem.table()
        svc_summary = svc.finish(outcome, table) if svc is not None else {}
    finally:
        if svc is not None:
            svc.close()
    summary = make_summary(cfg, law, dev, pacer, outcome, table, rt)
    summary.update(_json_safe(svc_summary))
    if run_dir is not None:
        if "recording" not in svc_summary:  # else streamed by the recorder (gaps filled)
            write_samples(run_dir / "samples", table)
        (run_dir / "config.toml").write_text(config_mod.dumps(cfg))
        summary["run_dir"] = str(run_dir)
        write_json(run_dir / "summary.json", summary)
    return RunResult(run_dir, summary, outcome, table)


def make_summary(cfg, law, dev, pacer, outcome: LoopOutcome, table: np.ndarray, rt) -> dict:
    og, cg = resolved_gains(cfg)
    m = cfg.metrics
    row = table_v(table, window=m.window_samples, band_v=m.settle_band_v,
                  steady_from_s=m.steady_from_s)
    summary = {
        "controller": cfg.controller,
        "device": cfg.device,
        "rate_hz": cfg.rate_hz,
        "duration_s": cfg.duration_s,
        "discretization": cfg.discretization,
        "samples_planned": cfg.n_samples,
        "samples_computed": outcome.n_samples,
        "stop_reason": outcome.stop_reason,
        "fault": outcome.fault,
        "last_u_v": outcome.last_u_v,
        "gains": {"observer": vars(og), "controller": vars(cg)},
        "table_v": row.as_dict(),
        "timing": {
            "pacing": pacer.mode,
            "overruns": outcome.overruns,
            "wall_s": round(outcome.wall_s, 6),
            "speed_vs_realtime": round(outcome.n_samples * cfg.period_s / outcome.wall_s, 3)
            if outcome.wall_s > 0 else None,
            "compute_us": timing_stats(table[:, COL["compute_us"]]),
            "lateness_us": timing_stats(table[:, COL["lateness_us"]]),
            "max_stall_ms": round(getattr(pacer, "max_stall_s", 0.0) * 1e3, 3),
            "device_late_periods": dev.late_periods,
        },
    }
    if rt is not None:
        summary["realtime"] = vars(rt)
    describe = getattr(dev, "describe", None)
    if describe is not None:
        summary["device_details"] = describe()
    return _json_safe(summary)


def _json_safe(x):
    if isinstance(x, dict):
        return {k: _json_safe(v) for k, v in x.items()}
    if isinstance(x, list | tuple):
        return [_json_safe(v) for v in x]
    if isinstance(x, float) and not math.isfinite(x):
        return None
    return x
