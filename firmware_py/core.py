"""The ECU core: CAN frames in, damper current setpoints out. No I/O, no clock of its own.

    ecu = Ecu(EcuConfig())
    ecu.handle(msg, now)        # any frame, any time value: never raises
    if ecu.cycle_due(now):      # the shell's trigger rule (sensor frames in, or the back-up timer)
        frames = ecu.tick(now)  # one control cycle: DMP_Command, plus ECU_Status when due

One :meth:`Ecu.tick` is one control cycle: staleness is counted in ticks, the command frame goes
out on every tick, the status frame at its DBC cycle time (in ``now``). State machine:

- Startup: fail-safe current on every corner until every corner is healthy (a run of
  ``recovery_frames`` good frames), or ``startup_timeout_s`` has passed since the first tick;
- Running: every corner healthy, the law on each corner;
- Degraded: some corners healthy (law), the others at the fail-safe current;
- FailSafe: no corner healthy, or an internal fault (a non-finite or failing law output), or
  forced by the tester; every corner at the fail-safe current. An internal fault clears after
  ``recovery_frames`` fault-free cycles, a tester-forced one only on ReleaseFailSafe.
"""

from __future__ import annotations

import math
from collections.abc import Callable
from types import MappingProxyType

from can_dbc import e2e
from can_dbc.codec import (
    CORNERS,
    CornerAccel,
    CornerVelocity,
    DamperCommand,
    EcuFaults,
    EcuStatus,
    FrameStatus,
    Matrix,
    default_matrix,
)

from . import trigger
from . import validity as V
from .config import EcuConfig
from .estimator import MAX_GAP_PERIODS, periods_between
from .laws import law_function
from .output import OutputLimits, setpoint_raw
from .plausibility import IMPLAUSIBLE, PlausibilityMonitor
from .states import LAW_CODES, SENSOR_STATUS_USABLE, EcuCounters, EcuState, TesterCommand

__all__ = ["Ecu", "EcuCounters", "EcuState", "LAW_CODES", "TesterCommand"]

#: InputCounterEcho before any sensor frame was accepted.
NO_INPUT_COUNTER = 15


#: BusState label of the DBC -> fault key of :attr:`Ecu.active_faults`.
_BUS_FAULT_KEYS = {
    "ErrorPassive": "bus_error_passive",
    "BusOff": "bus_off",
    "LinkDown": "link_down",
    "SendFailing": "send_failing",
}


#: Rejection reason of a frame whose value fails the range or rate check (firmware_py.plausibility).
IMPLAUSIBLE_VALUE = "implausible_value"


def _body_wheel(value) -> tuple[float, float]:
    if type(value) is CornerVelocity:
        return value.body_velocity_mps, value.wheel_velocity_mps
    return value.body_accel_mps2, value.wheel_accel_mps2


def _bind(raw_law, gains):
    """The raw (unclamped) law with its gains: the output stage clamps, exactly, in LSBs."""

    def law(v_body_mps: float, v_wheel_mps: float) -> float:
        return raw_law(v_body_mps, v_wheel_mps, gains)

    return law


class Ecu:
    """The suspension ECU. ``law`` overrides the configured one (a raw ``f(v_body, v_wheel)``)."""

    def __init__(
        self,
        config: EcuConfig | None = None,
        *,
        matrix: Matrix | None = None,
        law: Callable[[float, float], float] | None = None,
    ) -> None:
        self.config = cfg = config if config is not None else EcuConfig()
        self.matrix = m = matrix if matrix is not None else default_matrix()
        self._law = law if law is not None else _bind(law_function(cfg.law), cfg.gains)
        self.limits = OutputLimits.from_signal(
            m.signal("DMP_Command", "CurrentSetpointFL_A"), cfg.slew_rate_a_per_s, cfg.control_rate_hz
        )
        self._fs_raw = self.limits.raw_of(cfg.failsafe_current_a)
        self._status_period_s = m.cycle_time_s("ECU_Status") or 0.1
        self._own_ids = {m.frame_id("DMP_Command"), m.frame_id("ECU_Status")}
        self._tst_id = m.frame_id("TST_Command")
        self._sat_code = m.value_of("SNS_FL_Accel", "SensorStatus", "Saturated")
        # sample period of each sensor frame: its DBC cycle time (the control period if none)
        self._sample_s = {
            m.frame_id(f"SNS_{c}_{k}"): m.cycle_time_s(f"SNS_{c}_{k}") or cfg.period_s
            for c in CORNERS
            for k in ("Velocity", "Accel")
        }
        self._corners = tuple(V.Corner(i, k, cfg.auto_prefer, cfg) for i, k in enumerate(cfg.input_kinds))
        self._source_of_id: dict[int, tuple[V.Corner, str]] = {}
        for c in self._corners:
            for kind, suffix in (("velocity", "Velocity"), ("accel", "Accel")):
                self._source_of_id[m.frame_id(f"SNS_{CORNERS[c.index]}_{suffix}")] = (c, kind)
        # sensors faster than the control rate: one cycle per control period, not one per burst
        fastest_s = min(self._sample_s.values())
        self._min_spacing_s = cfg.period_s - fastest_s / 2 if fastest_s < cfg.period_s else 0.0
        self._plaus = PlausibilityMonitor(cfg.period_s) if cfg.plausibility else None
        self._verdicts: tuple = (None,) * 4
        self._tracker = e2e.CounterTracker(self.config.max_counter_jump)
        self._state = EcuState.STARTUP
        self._left_startup = False
        self._t_start: float | None = None
        self._last_cycle_s: float | None = None
        self._next_status_s: float | None = None
        self._raw = [self._fs_raw] * 4
        self._cmd_counter = 0
        self._status_counter = 0
        self._input_counter = NO_INPUT_COUNTER
        self._forced = False
        self._fault_active = False
        self._fault_latched = False
        self._fault_free_run = 0
        self._reset_counts()
        self._cycles = 0
        self._tester_requests = 0
        self._heard_cycle: dict[int, int] = {}  # frame ID -> cycle in which a frame of it last came
        self._faults_counter = 0
        fault_codes = m.value_table("ECU_Faults", "CornerFaultFL")
        self._fault_code = fault_codes  # CornerFault label -> raw value, from the DBC
        self._bus_code = m.value_table("ECU_Faults", "BusState")
        self._bus_state = self._bus_code["Ok"]
        self._missed_cycles = 0

    # --- counters -----------------------------------------------------------------------------
    def _reset_counts(self) -> None:
        self._rejected: dict[str, int] = {}
        self._rejected_total = 0
        self._ignored: dict[str, int] = {}
        self._overruns = 0
        self._internal_faults = 0
        self._handler_errors = 0
        self._saturated = 0
        self._last_cycle_time_s: float | None = None
        self._max_cycle_time_s = 0.0
        for c in getattr(self, "_corners", ()):
            c.rejected.clear()
            c.ignored = 0

    def _reject(self, reason: str, corner: V.Corner | None, source: V.Source | None = None) -> None:
        self._rejected[reason] = self._rejected.get(reason, 0) + 1
        self._rejected_total += 1
        if corner is not None:
            corner.rejected[reason] = corner.rejected.get(reason, 0) + 1
            corner.invalid_since_status = True
        if source is not None:
            source.good_run = 0

    def _ignore(self, reason: str) -> None:
        self._ignored[reason] = self._ignored.get(reason, 0) + 1

    # --- input --------------------------------------------------------------------------------
    def handle(self, msg, now: float) -> None:
        """Check one received frame and take it in (or count why not). Never raises."""
        try:
            self._handle(msg, now)
        except Exception:  # a defect, not an input: count it and fall back to fail-safe
            self._handler_errors += 1
            self._fault_active = self._fault_latched = True
            self._fault_free_run = 0

    def _handle(self, msg, now: float) -> None:
        dec = self.matrix.decode_message(msg)
        status = dec.status
        if status is not FrameStatus.OK:
            hit = (
                self._source_of_id.get(getattr(msg, "arbitration_id", None))
                if status not in (FrameStatus.UNKNOWN_ID, FrameStatus.NOT_DATA)
                else None
            )
            if hit is None:
                self._reject(V.REASON_OF_STATUS[status], None)
            else:
                corner, kind = hit
                self._reject(V.REASON_OF_STATUS[status], corner, corner.sources.get(kind))
            return
        value = dec.value
        frame_id = msg.arbitration_id
        hit = self._source_of_id.get(frame_id)
        if hit is not None:
            corner, kind = hit
            src = corner.sources.get(kind)
            if src is None:
                corner.ignored += 1
                self._ignore(V.IGNORED_OTHER_KIND)
                return
            if not self._counter_ok(frame_id, dec.counter, corner, src):
                return
            if value.sensor_status not in SENSOR_STATUS_USABLE:
                self._reject(V.SENSOR_NOT_OK, corner, src)
                return
            sat = value.sensor_status == self._sat_code
            if sat:
                self._saturated += 1
            if self._plaus is not None and not self._plaus.check_sample(
                corner.index, kind, *_body_wheel(value), now, sat
            ):
                self._reject(IMPLAUSIBLE_VALUE, corner, src)
                return
            self._accept(corner, src, value, now, dec.counter, self._sample_s.get(frame_id))
            self._input_counter = dec.counter
        elif frame_id == self._tst_id:
            if self._counter_ok(frame_id, dec.counter, None, None, allow_skip=True):
                self._tester(value)
        elif frame_id in self._own_ids:
            self._ignore(V.IGNORED_OWN_ID)
        else:
            self._ignore(V.IGNORED_NOT_INPUT)

    def _counter_ok(self, frame_id: int, counter: int, corner, src, allow_skip: bool = False) -> bool:
        last_heard = self._heard_cycle.get(frame_id)
        self._heard_cycle[frame_id] = self._cycles
        if last_heard is not None and self._cycles - last_heard >= self.config.stale_cycles:
            # after a silence (no frame at all, valid or not) the sender's counter may have wrapped
            # to any value (15 lost frames look like a repeat): re-synchronise on this frame, as E2E
            # receivers do after a timeout. A sender repeating a frozen counter is not silent.
            self._tracker.forget(frame_id)
        st = self._tracker.update(frame_id, counter)
        if st is e2e.CounterStatus.REPEATED:
            self._reject(V.REPEATED_COUNTER, corner, src)
            return False
        if st is e2e.CounterStatus.SKIPPED and not allow_skip:
            self._reject(V.SKIPPED_COUNTER, corner, src)
            return False
        if st is e2e.CounterStatus.INVALID:  # the codec already drops 15; kept for completeness
            self._reject(V.BAD_COUNTER, corner, src)
            return False
        return True

    def _accept(self, corner: V.Corner, src: V.Source, value, now: float, counter: int, sample_s) -> None:
        if type(value) is CornerVelocity:
            src.body_mps = value.body_velocity_mps
            src.wheel_mps = value.wheel_velocity_mps
        elif type(value) is CornerAccel:
            # integrate over the true interval: counter step x the frame's DBC cycle time
            eb, ew = src.est_body, src.est_wheel
            dt = None
            if (
                src.missed_cycles >= self.config.stale_cycles
                and src.good_run == 0
                or src.last_counter is None
            ):
                # cold start of the integrator: from the last velocity frame if there is one
                vel = corner.sources.get("velocity")
                known = vel is not None and vel.frames > 0
                eb.seed(vel.body_mps if known else 0.0)
                ew.seed(vel.wheel_mps if known else 0.0)
            else:
                last_t = src.last_sample_time_s
                n = periods_between(
                    counter - src.last_counter, None if last_t is None else now - last_t, sample_s
                )
                if n > MAX_GAP_PERIODS:
                    eb.seed(0.0)
                    ew.seed(0.0)
                else:
                    dt = n * sample_s
            sat = value.sensor_status == self._sat_code
            src.body_mps = eb.step(value.body_accel_mps2, dt, saturated=sat)
            src.wheel_mps = ew.step(value.wheel_accel_mps2, dt, saturated=sat)
            src.last_counter = counter
            src.last_sample_time_s = now if now == now else None
        src.fresh = True
        src.good_run += 1
        src.frames += 1
        if now == now:  # NaN time: the frame counts, its time is not recorded
            src.last_valid_time_s = now

    def _tester(self, req) -> None:
        self._tester_requests += 1
        cmd = req.command
        if cmd == TesterCommand.RESET_COUNTERS:
            self.reset_counters()
        elif cmd == TesterCommand.FORCE_FAILSAFE:
            self.force_failsafe()
        elif cmd == TesterCommand.RELEASE_FAILSAFE:
            self.release_failsafe()

    # --- tester functions (TST_Command today; the diagnostic interface calls these) -----------
    def force_failsafe(self) -> None:
        """Every corner at the fail-safe current until :meth:`release_failsafe`."""
        self._forced = True

    def release_failsafe(self) -> None:
        """End a forced fail-safe (the ECU then leaves FailSafe only if nothing else holds it)."""
        self._forced = False

    def reset_counters(self) -> None:
        """Clear the diagnostic counters; a latched internal fault clears unless still active."""
        self._reset_counts()
        self._fault_latched = self._fault_active

    # --- cycle --------------------------------------------------------------------------------
    def cycle_due(self, now: float) -> bool:
        """Trigger rule of the shell (:mod:`firmware_py.trigger`): every corner that is not stale
        has a fresh frame within the gather window, or the back-up timer has run out."""
        cfg = self.config
        return trigger.cycle_due(
            (c.sources.values() for c in self._corners),
            self._last_cycle_s,
            now,
            period_s=cfg.period_s,
            margin_s=cfg.backup_margin_s,
            stale_cycles=cfg.stale_cycles,
            gather_window_s=cfg.gather_window,
            min_spacing_s=self._min_spacing_s,
        )

    def timer_due(self, now: float) -> bool:
        """The back-up timer has run out: period + margin have passed since the last cycle."""
        return trigger.timer_due(self._last_cycle_s, now, self.config.period_s, self.config.backup_margin_s)

    def next_deadline_s(self) -> float | None:
        """Time the back-up timer runs out (None before the first cycle: due at once)."""
        if self._last_cycle_s is None:
            return None
        return self._last_cycle_s + self.config.period_s + self.config.backup_margin_s

    def record_cycle_time(self, duration_s: float) -> None:
        """The shell's measured compute time of a cycle; over one period counts as an overrun."""
        if duration_s == duration_s:
            self._last_cycle_time_s = duration_s
            if duration_s > self._max_cycle_time_s:
                self._max_cycle_time_s = duration_s
            if duration_s > self.config.period_s:
                self._overruns += 1

    def tick(self, now: float) -> list:
        """One control cycle at time ``now``: [DMP_Command] or [DMP_Command, ECU_Status]."""
        try:
            return self._tick(now)
        except Exception:
            self._handler_errors += 1
            self._fault_active = self._fault_latched = True
            self._fault_free_run = 0
            self._state = EcuState.FAILSAFE
            self._raw = [self._fs_raw] * 4
            return [self._command_message(now)]

    def _tick(self, now: float) -> list:
        cfg = self.config
        finite_now = now == now and now not in (math.inf, -math.inf)
        self._cycles += 1
        if finite_now:
            if self._t_start is None or now < self._t_start:
                self._t_start = now
            self._last_cycle_s = now
        healthy = 0
        for c in self._corners:
            c.active = None
            for kind in c.order:
                s = c.sources[kind]
                s.end_cycle(cfg.stale_cycles, cfg.recovery_frames)
                if c.active is None and s.usable:
                    c.active = s
            healthy += c.active is not None
        if self._plaus is not None:
            healthy -= self._plausibility()
        # state without the internal fault
        if self._forced:
            base = EcuState.FAILSAFE
        elif (
            not self._left_startup
            and healthy < 4
            and not (
                finite_now
                and self._t_start is not None
                and trigger.us(now - self._t_start) >= trigger.us(cfg.startup_timeout_s)
            )
        ):
            base = EcuState.STARTUP
        else:
            self._left_startup = True
            base = (
                EcuState.RUNNING if healthy == 4 else EcuState.FAILSAFE if healthy == 0 else EcuState.DEGRADED
            )
        raw = [self._fs_raw] * 4
        if base is EcuState.RUNNING or base is EcuState.DEGRADED:
            fault = False
            law, lim, prev = self._law, self.limits, self._raw
            for c in self._corners:
                s = c.active
                if s is None:
                    continue
                try:
                    r = setpoint_raw(law(s.body_mps, s.wheel_mps), prev[c.index], lim)
                except Exception:  # e.g. OverflowError from a power: an internal fault
                    r = None
                if r is None:
                    fault = True
                else:
                    raw[c.index] = r
            if fault:
                self._internal_faults += 1
                self._fault_active = self._fault_latched = True
                self._fault_free_run = 0
            elif self._fault_active:
                self._fault_free_run += 1
                if self._fault_free_run >= cfg.recovery_frames:
                    self._fault_active = False
        if self._fault_active:
            base = EcuState.FAILSAFE
            raw = [self._fs_raw] * 4
        self._state = base
        self._raw = raw
        out = [self._command_message(now)]
        if finite_now and self._status_due(now):
            out.append(self._status_message(now))
            out.append(self._faults_message(now))
        return out

    def _plausibility(self) -> int:
        """This cycle's plausibility verdicts (firmware_py.plausibility); a flagged corner loses its
        active source (fail-safe current). Returns how many healthy corners that took."""
        values = []
        for c in self._corners:
            s = next((c.sources[k] for k in c.order if c.sources[k].usable), None)
            values.append(None if s is None else (s.kind, s.body_mps))
        self._verdicts = self._plaus.update(values)
        removed = 0
        for c, v in zip(self._corners, self._verdicts):
            if v is not None:
                c.invalid_since_status = True
                if c.active is not None:
                    c.active = None
                    removed += 1
        return removed

    def _status_due(self, now: float) -> bool:
        due, self._next_status_s = trigger.periodic_due(self._next_status_s, self._status_period_s, now)
        return due

    # --- output -------------------------------------------------------------------------------
    def _command_message(self, now: float):
        lsb = self.limits.lsb_a
        cmd = DamperCommand(tuple(r * lsb for r in self._raw), int(self._state), self._input_counter)
        msg = self.matrix.message_for(cmd, self._cmd_counter, now if now == now else 0.0)
        self._cmd_counter = e2e.next_counter(self._cmd_counter)
        return msg

    def _status_message(self, now: float):
        st = EcuStatus(
            int(self._state),
            tuple(self._stale(c) for c in self._corners),
            tuple(c.invalid_since_status for c in self._corners),
            LAW_CODES.get(self.config.law, 0),
            self._fault_active or self._fault_latched,
            self._forced,
            self._rejected_total,
            self._overruns,
        )
        for c in self._corners:
            c.invalid_since_status = False
        msg = self.matrix.message_for(st, self._status_counter, now)
        self._status_counter = e2e.next_counter(self._status_counter)
        return msg

    def _corner_fault(self, c: V.Corner) -> int:
        """CornerFault value (DBC value table) of the fault that holds corner ``c``, 0 when none."""
        if self._stale(c):
            return self._fault_code["SensorLost"]
        v = self._verdicts[c.index]
        if v is not None:
            return self._fault_code["SensorImplausible" if v == IMPLAUSIBLE else "SensorSaturated"]
        if c.active is None:
            return self._fault_code["SensorInvalid"]
        return self._fault_code["None"]

    def _faults_message(self, now: float):
        fl = EcuFaults(
            self._bus_state,
            tuple(self._corner_fault(c) for c in self._corners),  # type: ignore[arg-type]
            False,
            False,
            self._missed_cycles,
        )
        msg = self.matrix.message_for(fl, self._faults_counter, now)
        self._faults_counter = e2e.next_counter(self._faults_counter)
        return msg

    # --- what the shell tells the core --------------------------------------------------------
    def note_bus_state(self, code: int) -> None:
        """The shell's view of the bus (BusState value of the DBC), reported in ECU_Faults."""
        self._bus_state = int(code)

    def note_missed_cycles(self, n: int) -> None:
        """Control cycles the shell did not run (a stall, a clock jump): counted, never replayed."""
        if n > 0:
            self._missed_cycles += int(n)

    @property
    def active_faults(self) -> frozenset[str]:
        """The faults present now, as keys ``kind`` or ``kind:CORNER`` (``sensor_lost:FL``,
        ``sensor_invalid:RR``, ``internal_fault``, ``bus_off``, ...): what the fault memory and
        ECU_Faults are made from. Each key names one row of docs/safety.md."""
        out: set[str] = set()
        for c in self._corners:
            name = CORNERS[c.index]
            v = self._verdicts[c.index]
            if self._stale(c):
                out.add(f"sensor_lost:{name}")
            elif v is not None:
                out.add(f"sensor_{'implausible' if v == IMPLAUSIBLE else 'saturated'}:{name}")
            elif c.active is None and self._left_startup:
                out.add(f"sensor_invalid:{name}")
        if self._fault_active:
            out.add("internal_fault")
        if self._forced:
            out.add("tester_failsafe")
        for label, key in _BUS_FAULT_KEYS.items():
            if self._bus_state == self._bus_code.get(label):
                out.add(key)
        return frozenset(out)

    @property
    def plausibility(self):
        """The plausibility monitor (firmware_py.plausibility; its ``counters`` and
        ``residual_mps``), None when ``inputs.plausibility`` is off."""
        return self._plaus

    @property
    def missed_cycles(self) -> int:
        return self._missed_cycles

    @property
    def bus_state(self) -> int:
        return self._bus_state

    def shutdown(self, now: float) -> list:
        """The last frame before stopping: DMP_Command at the fail-safe current, FailSafe mode."""
        self._state = EcuState.FAILSAFE
        self._raw = [self._fs_raw] * 4
        return [self._command_message(now)]

    # --- read-only state ----------------------------------------------------------------------
    def _stale(self, c: V.Corner) -> bool:
        n = self.config.stale_cycles
        return all(s.missed_cycles >= n for s in c.sources.values())

    @property
    def state(self) -> EcuState:
        return self._state

    @property
    def setpoints_a(self) -> tuple[float, float, float, float]:
        lsb = self.limits.lsb_a
        return tuple(r * lsb for r in self._raw)  # type: ignore[return-value]

    @property
    def setpoints_raw(self) -> tuple[int, int, int, int]:
        return tuple(self._raw)  # type: ignore[return-value]

    @property
    def internal_fault(self) -> bool:
        return self._fault_active

    @property
    def tester_failsafe(self) -> bool:
        return self._forced

    @property
    def corners(self) -> tuple[V.CornerStatus, ...]:
        n = self.config.stale_cycles
        out = []
        for c in self._corners:
            times = [s.last_valid_time_s for s in c.sources.values() if s.last_valid_time_s is not None]
            a = c.active
            out.append(
                V.CornerStatus(
                    c.index,
                    c.input_kind,
                    a.kind if a else None,
                    a is not None,
                    self._stale(c),
                    max(times) if times else None,
                    V.frozen_counts(c.rejected),
                    c.ignored,
                    tuple(V.source_status(s, n) for s in c.sources.values()),
                    a.body_mps if a else 0.0,
                    a.wheel_mps if a else 0.0,
                )
            )
        return tuple(out)

    @property
    def counters(self) -> EcuCounters:
        return EcuCounters(
            self._cycles,
            self._rejected_total,
            V.frozen_counts(self._rejected),
            MappingProxyType(dict(self._ignored)),
            self._overruns,
            self._internal_faults,
            self._handler_errors,
            self._tester_requests,
            self._saturated,
            self._last_cycle_time_s,
            self._max_cycle_time_s,
        )
