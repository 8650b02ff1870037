"""The shell around the core: a python-can bus, a clock, the control-rate loop, and replay.

``run_loop`` takes the bus object and the clocks as arguments, so tests drive it with a pair of
python-can ``virtual`` buses and a fake clock. A cycle is triggered by the arrival of that
cycle's sensor frames (``Ecu.cycle_due``: every live corner has a fresh frame), with the
core's back-up timer (period + margin after the last cycle) bounding the receive timeout.
The compute time of each cycle (the control step and the sends) is measured with ``perf`` and
handed to the core, which counts overruns (over one period).

Bus errors (``can.CanError``, ``OSError`` from recv or send) are reported on stderr once per
burst, counted, and retried; the loop never stops on them. When ``stop`` is set the loop sends
the core's fail-safe frame (a last DMP_Command in FailSafe mode) and returns.
"""

from __future__ import annotations

import sys
import threading
import time
from collections.abc import Callable, Iterable, Iterator
from dataclasses import dataclass
from typing import TextIO

import can

from .core import Ecu

BUS_ERRORS = (can.CanError, OSError)


@dataclass
class RunStats:
    cycles: int = 0
    received: int = 0
    sent: int = 0
    bus_errors: int = 0
    final_frame_sent: bool = False


class BusErrorReporter:
    """One stderr line at the start of a burst of bus errors, one when that direction (receive
    or send) works again; bursts are counted per direction so that a failing send next to a
    working receive does not print a line per cycle."""

    def __init__(self, stream: TextIO | None = None) -> None:
        self.stream = stream
        self.errors = 0
        self._burst: dict[str, int] = {}

    def _print(self, text: str) -> None:
        print(f"mr-ecu: {text}", file=self.stream or sys.stderr, flush=True)

    def error(self, where: str, exc: BaseException) -> None:
        self.errors += 1
        n = self._burst.get(where, 0) + 1
        self._burst[where] = n
        if n == 1:
            self._print(f"bus error on {where}: {exc or type(exc).__name__} (counting, retrying)")

    def ok(self, where: str) -> None:
        n = self._burst.get(where, 0)
        if n:
            self._print(f"bus {where} working again after {n} error(s)")
            self._burst[where] = 0


def run_loop(
    ecu: Ecu,
    bus: can.BusABC,
    stop: threading.Event,
    *,
    clock: Callable[[], float] = time.monotonic,
    perf: Callable[[], float] = time.perf_counter,
    wall: Callable[[], float] = time.time,
    max_cycles: int | None = None,
    log: Callable[[can.Message], None] | None = None,
    reporter: BusErrorReporter | None = None,
    on_cycle: Callable[[float], None] | None = None,
    error_backoff_s: float = 0.01,
) -> RunStats:
    """Drive ``ecu`` on ``bus`` until ``stop`` is set (or ``max_cycles`` cycles have run).

    After each receive the order of events is :func:`feed`'s, the one :func:`replay` follows, so
    that a log written here replays to the same commands. The log's timestamps are the instants
    the core used (the run's monotonic clock on a microsecond grid, shifted once to wall-clock
    time), for received and sent frames alike."""
    stats = RunStats()
    rep = reporter or BusErrorReporter()
    cfg = ecu.config
    max_wait = cfg.period_s + cfg.backup_margin_s

    # times on a microsecond grid, the resolution of the logs: a log replays to the same cycles
    def now_us() -> float:
        return round(clock() * 1e6) / 1e6

    to_wall = round((wall() - clock()) * 1e6) / 1e6

    def send(msg: can.Message, t: float) -> bool:
        try:
            bus.send(msg)
        except BUS_ERRORS as exc:
            rep.error("send", exc)
            stats.bus_errors = rep.errors
            return False
        rep.ok("send")
        stats.sent += 1
        if log is not None:
            out = can.Message(
                timestamp=t + to_wall,
                arbitration_id=msg.arbitration_id,
                is_extended_id=False,
                data=msg.data,
                is_rx=False,
                channel=msg.channel,
            )
            log(out)
        return True

    def cycle(t: float) -> bool:
        """One control cycle at time t; True when max_cycles is reached."""
        t0 = perf()
        for f in ecu.tick(t):
            send(f, t)
        ecu.record_cycle_time(perf() - t0)
        stats.cycles += 1
        if on_cycle is not None:
            on_cycle(t)
        return max_cycles is not None and stats.cycles >= max_cycles

    def taken(m: can.Message) -> None:  # a received frame, just before the core takes it in
        stats.received += 1
        if log is not None:
            m.timestamp = now + to_wall
            m.is_rx = True  # SocketCAN flags every frame made on this host as not received (vcan)
            log(m)

    now = now_us()
    done = False
    while not done and not stop.is_set():
        now = now_us()
        deadline = ecu.next_deadline_s()
        timeout = 0.0 if deadline is None else min(max(deadline - now, 0.0), max_wait)
        try:
            msg = bus.recv(timeout)
            rep.ok("receive")
        except BUS_ERRORS as exc:
            rep.error("receive", exc)
            stats.bus_errors = rep.errors
            msg = None
            stop.wait(error_backoff_s)
        now = now_us()
        done = feed(ecu, msg, now, cycle, on_frame=taken, max_timer_cycles=None)
    t_end = now_us()
    for f in ecu.shutdown(t_end):
        stats.final_frame_sent = send(f, t_end)
    return stats


def replay(
    ecu: Ecu, messages: Iterable[can.Message], *, max_timer_cycles: int = 10_000
) -> Iterator[can.Message]:
    """The frames ``ecu`` would have sent for a recorded stream, time from the log's timestamps.

    Frames with the ECU's own IDs are the recorded output: their times pass (timer cycles, the
    first cycle), their contents are not taken in (a second ECU in the recording is therefore not
    replayed as one).
    Like the run loop: each frame is handled at its timestamp and a cycle runs when the core
    says it is due; the back-up timer's cycles in a gap are emitted at their deadlines (at most
    ``max_timer_cycles`` in a row, so an hour-long gap does not become two million cycles)."""
    t0 = None  # the core runs on time since the first frame: small numbers keep microseconds exact
    for msg in messages:
        if t0 is None:
            t0 = msg.timestamp
        # the recorded ECU's output is no input of this one, but its time still passes
        taken = None if ecu.sends_id(msg.arbitration_id) else msg
        for f in step(ecu, taken, msg.timestamp - t0, max_timer_cycles):
            yield _shift(f, t0)


def feed(
    ecu: Ecu,
    msg: can.Message | None,
    t: float,
    cycle: Callable[[float], bool],
    *,
    on_frame: Callable[[can.Message], None] | None = None,
    max_timer_cycles: int | None = 10_000,
) -> bool:
    """The ECU shell's order of events at time ``t``, one implementation for the run loop,
    :func:`replay` and the embedded closed loop (``sim_plant.closedloop.sil``): first the back-up timer's
    overdue cycles, each at its deadline; then the frame (``msg``; None when the receive timed
    out), handed to ``on_frame`` and then to the core; then a cycle if the frame made one due
    (or before the very first cycle). ``cycle(t)`` runs one control cycle and returns True to
    stop; ``feed`` returns True when it did."""
    n = 0
    while ecu.timer_due(t) and (max_timer_cycles is None or n < max_timer_cycles):
        n += 1
        if cycle(ecu.next_deadline_s()):
            return True
    if msg is not None:
        if on_frame is not None:
            on_frame(msg)
        ecu.handle(msg, t)
    return ecu.cycle_due(t) and cycle(t)


def step(ecu: Ecu, msg: can.Message | None, t: float, max_timer_cycles: int = 10_000) -> list[can.Message]:
    """:func:`feed` for one frame (or none) at time ``t``; the frames the ECU sends meanwhile."""
    out: list[can.Message] = []

    def cycle(tc: float) -> bool:
        out.extend(_tx(ecu.tick(tc)))
        return False

    feed(ecu, msg, t, cycle, max_timer_cycles=max_timer_cycles)
    return out


def _shift(msg: can.Message, t0: float) -> can.Message:
    msg.timestamp += t0
    return msg


def _tx(frames: list) -> list:
    for f in frames:
        f.is_rx = False
    return frames
