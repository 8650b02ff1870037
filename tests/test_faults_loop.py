"""Faults in the closed loop: the simulated car, the embedded ECU and a python-can virtual bus.

Every run is lockstep and seeded, so every figure is exact and replayable. A :class:`Probe` sits
in the loop's ``bus_filter``: it applies the faults (a :class:`sim_plant.faults.FaultInjector`,
plus a few hand-made frame manglers for what the injector has no spec for) and records every
frame put on the bus, every DMP_Command the ECU sent and every one that reached the driver.
Figures quoted in docs/reliability.md are printed (``pytest -s``).
"""

from __future__ import annotations

import math

import can
import numpy as np
import pytest
from hypothesis import HealthCheck, given, settings
from hypothesis import strategies as st

from can_dbc import e2e
from can_dbc.codec import CORNERS, CornerVelocity, FrameStatus, default_matrix
from firmware_py import EcuConfig, EcuState
from firmware_py.laws import LawGains
from sim_plant import faults as F
from sim_plant.cli_options import ControllerSpec
from sim_plant.cli_sil import run_sil
from sim_plant.metrics import rms
from sim_plant.node import COMMAND_TIMEOUT_S, SensorModel
from sim_plant.roads import Harmonic
from sim_plant.runner import simulate

M = default_matrix()
CMD_ID = M.frame_id("DMP_Command")
VEL_NAMES = tuple(f"SNS_{c}_Velocity" for c in CORNERS)
VEL_IDS = tuple(M.frame_id(n) for n in VEL_NAMES)
LSB_A = M.signal("DMP_Command", "CurrentSetpointFL_A").scale
RATE_HZ = 500.0
PERIOD_S = 1.0 / RATE_HZ
CFG = EcuConfig()
FS_A = CFG.failsafe_current_a
GAINS = LawGains()
SPEC = ControllerSpec("skyhook", GAINS)
ROAD = Harmonic(amp_left_m=0.02, amp_right_m=0.02, freq_hz=1.5, rear_delay_s=0.17)
SETTLE_S = 2.0  # RMS windows start here: whole periods of 1.5 Hz up to the end
RMS_END_S = 6.0
EPS = 1e-9
#: A silent corner is counted stale after stale_cycles cycles; while the ECU waits for it, cycles
#: come from the back-up timer (period + margin apart), and the last one may be taken off the bus
#: up to one period later in lockstep.
STALE_BOUND_S = CFG.stale_cycles * (PERIOD_S + CFG.backup_margin_s) + PERIOD_S


# --- the probe --------------------------------------------------------------------------------

class Probe:
    """Faults plus recording, with the ``filter``/``on_cycle`` hooks ``run_sil`` plugs in."""

    def __init__(self, faults=(), seed: int = 0, mangle=None):
        self.inj = F.FaultInjector(faults, seed=seed)
        self.mangle = mangle  # (msg, t_s) -> msg or None, on tx sensor frames, after the injector
        self.on_bus: list[tuple[float, can.Message]] = []  # plant -> bus, after the faults
        self.sent: list[tuple[float, object]] = []  # (t, Decoded) of each DMP_Command the ECU sent
        self.delivered: list[tuple[float, object, int]] = []  # (t, DamperCommand, counter) to the driver

    def on_cycle(self, k: int) -> None:
        self.inj.on_cycle(k)

    def filter(self, msgs, t_s: float, rx: bool = False):
        msgs = list(msgs)
        if rx:
            self.sent += [(t_s, M.decode_message(m)) for m in msgs if m.arbitration_id == CMD_ID]
        out = self.inj.filter(msgs, t_s, rx)
        if rx:
            for m in out:
                d = M.decode_message(m)
                if m.arbitration_id == CMD_ID and d.status is FrameStatus.OK:
                    self.delivered.append((t_s, d.value, d.counter))
        else:
            if self.mangle is not None:
                out = [x for x in (self.mangle(m, t_s) if m.arbitration_id in VEL_IDS else m for m in out)
                       if x is not None]
            self.on_bus += [(t_s, m) for m in out]
        return out

    # views
    def commands(self):
        """(t, currents_a, mode) of every DMP_Command sent, each checked to decode."""
        out = []
        for t, d in self.sent:
            assert d.status is FrameStatus.OK, d.status
            out.append((t, d.value.currents_a, d.value.mode))
        return out

    def sensor_frames(self, corner: int):
        """(t, msg) of the corner's velocity frames that went onto the bus."""
        return [(t, m) for t, m in self.on_bus if m.arbitration_id == VEL_IDS[corner]]


def run(faults=(), duration_s: float = 1.0, seed: int = 0, mangle=None, config: EcuConfig | None = None,
        sensor: SensorModel = SensorModel(), record_rate_hz: float = RATE_HZ):
    probe = Probe(faults, seed, mangle)
    res = run_sil(ROAD, SPEC, duration_s, RATE_HZ, injector=probe, ecu_config=config, sensor=sensor,
                  record_rate_hz=record_rate_hz)
    assert res.ecu.counters.handler_errors == 0
    return res, probe


def law_a(v_body_mps: float, v_wheel_mps: float) -> float:
    """Eq. 5 written out, clamped to [0, 0.5 A] and rounded to the DBC's LSB (reference)."""
    i = GAINS.kd * abs(v_body_mps) ** GAINS.m if v_body_mps * (v_body_mps - v_wheel_mps) > 0 else 0.0
    return math.floor(min(i, 0.5) / LSB_A + 0.5) * LSB_A


def law_per_cycle(probe: Probe, corner: int) -> dict[float, float]:
    """Time -> the reference law current of the corner's valid frame sent at that time."""
    out = {}
    for t, m in probe.sensor_frames(corner):
        d = M.decode_message(m)
        if d.status is FrameStatus.OK:
            out[round(t, 9)] = law_a(d.value.body_velocity_mps, d.value.wheel_velocity_mps)
    return out


def assert_follows_law(probe: Probe, corner: int, t_from: float, t_to: float = math.inf) -> int:
    """Every command taken off the bus in [t_from, t_to) sets the corner to the law of the frame it
    got in that cycle, or in the one before (a back-up timer cycle runs before that cycle's frames)."""
    ref = law_per_cycle(probe, corner)
    n = 0
    for t, cur, _ in probe.commands():
        if t_from - EPS <= t < t_to - EPS:
            options = [ref[k] for k in (round(t, 9), round(t - PERIOD_S, 9)) if k in ref]
            assert any(abs(cur[corner] - x) <= LSB_A / 2 for x in options), (corner, t, cur[corner], options)
            n += 1
    assert n > 0
    return n


def command_values(probe: Probe, t_from: float):
    """(t, currents, mode) of the commands from t_from on (alive counters left out)."""
    return [(round(t, 9), cur, mode) for t, cur, mode in probe.commands() if t >= t_from - EPS]


def assert_no_gap(probe: Probe, max_gap_s: float = 2 * PERIOD_S) -> None:
    """Once the ECU has started, a command comes at least every ``max_gap_s`` (back-up timer)."""
    ts = [t for t, _ in probe.sent]
    assert all(b - a <= max_gap_s + EPS for a, b in zip(ts, ts[1:])), max(b - a for a, b in zip(ts, ts[1:]))


def setpoints_in_range(probe: Probe) -> None:
    for _, cur, mode in probe.commands():
        assert all(0.0 <= i <= 0.5 and math.isfinite(i) for i in cur), cur
        assert mode in tuple(EcuState)
    for _, cmd, _ in probe.delivered:
        assert all(0.0 <= i <= 0.5 for i in cmd.currents_a)


def rms_after_settling(trace) -> float:
    return rms(trace.window(SETTLE_S, RMS_END_S)["a_g"])


_PASSIVE = {}


def passive_rms() -> float:
    if "rms" not in _PASSIVE:
        _PASSIVE["rms"] = rms_after_settling(simulate(ROAD, None, RMS_END_S, RATE_HZ, "passive"))
    return _PASSIVE["rms"]


_CLEAN = {}


def clean_trace():
    """The fault-free closed-loop run over the RMS window (run once)."""
    if "trace" not in _CLEAN:
        res, _ = run((), RMS_END_S)
        _CLEAN["trace"] = res.trace
    return _CLEAN["trace"]


def clean_rms() -> float:
    return rms_after_settling(clean_trace())


# --- hand-made manglers (faults the injector has no spec for) ----------------------------------

def _for_corner(corner, start_s, fn):
    def mangle(m, t_s):
        return fn(m) if m.arbitration_id == VEL_IDS[corner] and t_s >= start_s - EPS else m
    return mangle


def _truncate(m):
    return can.Message(arbitration_id=m.arbitration_id, data=m.data[:-1], is_extended_id=False,
                       timestamp=m.timestamp)


def _with_status(status):
    def fn(m):
        data = bytearray(m.data)
        data[1] = (data[1] & 0x0F) | (status << 4)  # SensorStatus: high nibble of byte 1
        e2e.protect(data, M.data_id(M.db.get_message_by_frame_id(m.arbitration_id).name), e2e.counter_of(data))
        return can.Message(arbitration_id=m.arbitration_id, data=bytes(data), is_extended_id=False,
                           timestamp=m.timestamp)
    return fn


# --- invalid frames: dropped, counted by reason, never used ------------------------------------

def test_unknown_ids_error_frames_and_foreign_frames_are_counted_and_change_nothing():
    clean, p0 = run((), 1.0)
    junk = [F.Babbler(rate_per_cycle=3, frame_id=0x000), F.Babbler(rate_per_cycle=1, frame_id=0x7FF),
            F.Babbler(rate_per_cycle=1, frame_id=M.frame_id("DRV_Status")),  # random payload: bad E2E
            F.ErrorFrames(rate_per_cycle=1)]
    res, p1 = run(junk, 1.0)
    n = res.stats.cycles
    rej = res.ecu.counters.rejected
    assert rej["unknown_id"] == 4 * n
    assert rej["not_data"] == n
    # each random payload at DRV_Status is rejected (bad CRC, or by chance a bad field) or ignored
    extra_ignored = res.ecu.counters.ignored["not_input"] - clean.ecu.counters.ignored["not_input"]
    assert res.ecu.counters.rejected_total - 5 * n + extra_ignored == n
    assert rej["bad_crc"] > 0.9 * n
    assert all(not c.rejected for c in res.ecu.corners)
    # the very same setpoints and modes (the first junk frame at t = 0 runs one extra Startup
    # cycle before the first sensor frame, which shifts the commands' alive counters by one)
    assert command_values(p1, 0.01) == command_values(p0, 0.01)


BAD_FRAMES = {
    "bad_crc": dict(faults=[F.CorruptCrc(rate=1.0, corner=0, byte=3, start_s=0.4)]),
    "repeated_counter": dict(faults=[F.FreezeCounter(corner=0, start_s=0.4)]),
    "skipped_counter": dict(faults=[F.SkipCounter(corner=0, jump=1, rate=1.0, start_s=0.4)]),
    "bad_length": dict(mangle=_for_corner(0, 0.4, _truncate)),
    "out_of_range": dict(mangle=_for_corner(0, 0.4, _with_status(9))),  # SensorStatus 9 > DBC max 3
    "sensor_not_ok": dict(mangle=_for_corner(0, 0.4, _with_status(3))),  # Fault, valid E2E
}


@pytest.mark.parametrize("reason", sorted(BAD_FRAMES))
def test_invalid_frames_of_a_corner_are_dropped_by_reason_and_never_used(reason):
    res, probe = run(duration_s=1.0, **BAD_FRAMES[reason])
    bad = [m for t, m in probe.sensor_frames(0) if t >= 0.4 - EPS]
    expected = len(bad) - (reason == "repeated_counter")  # the first frozen frame is still in sequence
    assert res.ecu.corners[0].rejected == {reason: expected}
    assert res.ecu.counters.rejected == {reason: expected}
    assert all(not c.rejected for c in res.ecu.corners[1:])
    t_last_good = 0.4 - PERIOD_S * (reason != "repeated_counter")
    cmds = probe.commands()
    t_stale = next(t for t, _, mode in cmds if t > 0.4 and mode == EcuState.DEGRADED)
    print(f"\n{reason}: {expected} FL frames dropped; FL at the fail-safe current "
          f"{1e3 * (t_stale - t_last_good):.1f} ms after its last good frame")
    assert t_stale - t_last_good <= STALE_BOUND_S + EPS
    for t, cur, mode in cmds:
        if t >= t_stale - EPS:
            assert cur[0] == pytest.approx(FS_A, abs=LSB_A / 2) and mode == EcuState.DEGRADED, t
    assert_follows_law(probe, 0, 0.05, 0.4)  # before the fault, FL was controlled
    for c in (1, 2, 3):
        assert_follows_law(probe, c, 0.05)
    setpoints_in_range(probe)


def test_every_fl_frame_corrupted_from_the_start_holds_fl_at_the_failsafe_current():
    res, probe = run([F.CorruptCrc(rate=1.0, corner=0)], 2.2)
    n = res.stats.cycles
    assert res.ecu.counters.rejected == {"bad_crc": n}
    cmds = probe.commands()
    assert all(cur[0] == pytest.approx(FS_A, abs=LSB_A / 2) for _, cur, _ in cmds)
    t_up = CFG.startup_timeout_s
    assert {mode for t, _, mode in cmds if t < t_up - EPS} == {EcuState.STARTUP}
    assert {mode for t, _, mode in cmds if t >= t_up - EPS} == {EcuState.DEGRADED}
    for c in (1, 2, 3):
        assert_follows_law(probe, c, t_up)
    # the driver applied exactly that: the trace holds FL at the fail-safe current throughout
    i1 = res.trace["i_1"][1:]
    assert np.allclose(i1, FS_A, atol=LSB_A / 2)


# --- a stale corner: detection time, the others keep control, recovery -------------------------

def _first(cmds, t_from, pred):
    return next(t for t, cur, mode in cmds if t >= t_from - EPS and pred(cur, mode))


@pytest.mark.parametrize("stale_cycles", [10, 25])
def test_silent_corner_reaches_failsafe_within_the_timeout_and_recovers(stale_cycles):
    t0, t1 = 0.5, 0.8
    cfg = CFG.replace(stale_cycles=stale_cycles)
    res, probe = run([F.SensorSilent(corner=1, start_s=t0, end_s=t1)], 1.0, config=cfg)
    cmds = probe.commands()
    fr = probe.sensor_frames(1)
    t_last = max(t for t, _ in fr if t < t0)
    t_fs = _first(cmds, t0, lambda cur, mode: mode == EcuState.DEGRADED)
    detect_s = t_fs - t_last
    print(f"\nstale_cycles={stale_cycles}: FR fail-safe {detect_s * 1e3:.1f} ms after its last frame "
          f"({(t_fs - t0) * 1e3:.1f} ms after the first missing one); {stale_cycles} cycles of "
          f"{1e3 * PERIOD_S:g} ms would be {1e3 * stale_cycles * PERIOD_S:g} ms")
    bound = stale_cycles * (PERIOD_S + cfg.backup_margin_s) + PERIOD_S
    assert stale_cycles * PERIOD_S - EPS <= detect_s <= bound + EPS
    for t, cur, mode in cmds:
        if t_fs - EPS <= t < t1 - EPS:
            assert mode == EcuState.DEGRADED and cur[1] == pytest.approx(FS_A, abs=LSB_A / 2)
        if t0 - EPS <= t < t_fs - EPS:
            assert mode == EcuState.RUNNING  # held on the last value until the timeout
    # the driver applied it one cycle later (the trace sample at t covers the cycle before t)
    tr = res.trace.window(t_fs + PERIOD_S, t1)
    assert np.allclose(tr["i_2"], FS_A, atol=LSB_A / 2)
    for c in (0, 2, 3):
        assert_follows_law(probe, c, 0.05)
    # recovery: exactly recovery_frames good frames after the sensor comes back
    t_back = _first(cmds, t1, lambda cur, mode: mode == EcuState.RUNNING)
    back = [t for t, _ in fr if t1 - EPS <= t <= t_back + EPS]
    print(f"  recovered {(t_back - t1) * 1e3:.1f} ms after the sensor came back, on good frame {len(back)}")
    assert len(back) == CFG.recovery_frames
    assert_follows_law(probe, 1, t_back)
    setpoints_in_range(probe)


def test_an_ecu_that_hears_nothing_still_commands_the_failsafe_current():
    res, probe = run([F.DropRandom(rate=1.0, direction="tx")], 0.5)  # nothing reaches the ECU
    assert probe.sent and all(cur == (FS_A,) * 4 for _, cur, _ in probe.commands())


# --- random frame loss: MR against passive ------------------------------------------------------

def test_ten_percent_sensor_frame_loss_still_beats_passive():
    res, _ = run([F.DropRandom(rate=0.1, frames=VEL_NAMES)], RMS_END_S, seed=1)
    lossy, clean, passive = rms_after_settling(res.trace), clean_rms(), passive_rms()
    rej = res.ecu.counters.rejected
    print(f"\n10 % loss: rms a_g MR {lossy:.4f} (no loss {clean:.4f}), passive {passive:.4f} m/s^2; "
          f"ECU rejected {dict(rej)}")
    assert lossy < passive
    # a lost frame makes the next one skip the counter: it is dropped too (counted)
    assert set(rej) == {"skipped_counter"} and rej["skipped_counter"] > 0


# --- a babbling node ---------------------------------------------------------------------------

def test_babbler_flood_keeps_every_cycle_and_the_range():
    clean, p0 = run((), 1.0)
    res, p1 = run([F.Babbler(rate_per_cycle=50, frame_id=0x000)], 1.0, seed=3)
    n = res.stats.cycles
    assert res.stats.missed_commands == 0 and res.node.driver.counters.timeouts == 0
    assert {round(t, 9) for t, _ in p1.sent} == {round(k * PERIOD_S, 9) for k in range(n)}  # every cycle
    assert res.ecu.counters.rejected == {"unknown_id": 50 * n}
    assert command_values(p1, 0.01) == command_values(p0, 0.01)  # as without the flood (see above)
    setpoints_in_range(p1)


# --- commands lost on the way to the driver ----------------------------------------------------

def reference_driver(probe: Probe, times):
    """Currents the driver may apply at each time: the last accepted command until the command
    timeout has passed since it, then 0 A (independent of sim_plant.node). A command is accepted
    unless its alive counter repeats the last accepted one within the timeout (after the timeout
    the driver re-synchronises on any counter, since 15*k lost commands wrap the 4-bit counter
    onto itself). Returns (held, zero allowed, held allowed): exactly at
    the timeout both are allowed, as floating-point time decides."""
    held, may_zero, may_hold, k, last_t, last, last_ctr = [], [], [], 0, None, (0.0,) * 4, None
    dl = probe.delivered
    for t in times:
        while k < len(dl) and dl[k][0] <= t + EPS:
            resync = last_t is None or dl[k][0] - last_t >= COMMAND_TIMEOUT_S - EPS  # after a timeout
            if dl[k][2] != last_ctr or resync:
                last_t, last, last_ctr = dl[k][0], dl[k][1].currents_a, dl[k][2]
            k += 1
        age = math.inf if last_t is None else t - last_t
        held.append(last)
        may_zero.append(age >= COMMAND_TIMEOUT_S - EPS)
        may_hold.append(age <= COMMAND_TIMEOUT_S + EPS)
    return np.array(held), np.array(may_zero), np.array(may_hold)


def assert_driver_rule(cur, times, probe: Probe) -> None:
    held, may_zero, may_hold = reference_driver(probe, times)
    is_held = np.all(cur == held, axis=1)
    is_zero = np.all(cur == 0.0, axis=1)
    assert np.all((is_held & may_hold) | (is_zero & may_zero)), times[~((is_held & may_hold) | (is_zero & may_zero))]


def applied(res):
    """(t, currents) applied by the driver in each cycle: the trace sample at t+period covers it."""
    tr = res.trace
    t = tr["t"][1:] - PERIOD_S
    return t, np.column_stack([tr[f"i_{k}"][1:] for k in range(1, 5)])


def test_command_burst_longer_than_the_timeout_drops_the_driver_to_zero_then_it_recovers():
    t0, t1 = 0.5, 0.55
    res, probe = run([F.CommandLost(rate=1.0, start_s=t0, end_s=t1)], 0.8)
    t, cur = applied(res)
    assert_driver_rule(cur, t, probe)
    last_ok = max(tt for tt, _, _ in probe.delivered if tt < t0)
    in_burst = (t > last_ok + EPS) & (t < t1 - EPS)
    zero = t[in_burst & np.all(cur == 0.0, axis=1)]
    first_back_t, first_back = next((tt, c) for tt, c, _ in probe.delivered if tt >= t1 - EPS)
    print(f"\ncommand burst {1e3 * (t1 - t0):.0f} ms: driver at 0 A {1e3 * (zero[0] - last_ok):.1f} ms after "
          f"the last command, until the first command after the burst at t = {first_back_t:.3f} s")
    assert zero[0] - last_ok <= COMMAND_TIMEOUT_S + EPS
    assert np.all(np.all(cur[in_burst & (t >= zero[0])] == 0.0, axis=1))  # stays at 0 A in the burst
    k = int(np.argmin(np.abs(t - first_back_t)))
    assert tuple(cur[k]) == first_back.currents_a  # control taken back at once
    # after its timeout the driver re-synchronises on the next counter: the jump is not "lost"
    assert res.node.driver.counters.timeouts == 1 and res.node.driver.counters.lost == 0


def test_commands_lost_at_a_high_rate_driver_follows_the_timeout_rule():
    res, probe = run([F.CommandLost(rate=0.8)], 1.5, seed=7)
    t, cur = applied(res)
    assert_driver_rule(cur, t, probe)
    zero_cycles = int(np.sum(np.all(cur == 0.0, axis=1) & (t > 0.1)))
    drv = res.node.driver.counters
    print(f"\n80 % commands lost: {drv.timeouts} timeouts, {zero_cycles} cycles at 0 A of {len(t)}, "
          f"{drv.accepted} commands taken, rejected {drv.rejected} (counter wrapped after 15*k losses)")
    assert res.node.driver.counters.timeouts > 0 and zero_cycles > 0
    setpoints_in_range(probe)


# --- sensor quality, stuck sensors, delay and reordering -----------------------------------------

def test_sensor_noise_and_bias_cost_and_range():
    noisy = SensorModel(velocity_noise_mps=0.02, velocity_bias_mps=0.01, seed=5)
    res, probe = run((), RMS_END_S, sensor=noisy)
    r, clean, passive = rms_after_settling(res.trace), clean_rms(), passive_rms()
    print(f"\nnoise 0.02 m/s + bias 0.01 m/s: rms a_g {r:.4f} (clean {clean:.4f}, passive {passive:.4f}); "
          f"{100 * (r / clean - 1):+.1f} %")
    assert res.ecu.counters.rejected_total == 0 and r < passive
    setpoints_in_range(probe)


@pytest.mark.parametrize("body,wheel", [(None, None), (0.0, 0.0), (0.4, 0.0)])
def test_stuck_sensor_with_valid_e2e_is_not_detected_known_limit(body, wheel):
    """A sensor that keeps sending a plausible constant with good CRC and counter is used: the ECU
    has no plausibility check across corners or against the model (a known limit)."""
    res, probe = run([F.StuckSensor(corner=0, body=body, wheel=wheel, start_s=0.5)], RMS_END_S)
    assert res.ecu.counters.rejected_total == 0
    cmds = [(t, cur, mode) for t, cur, mode in probe.commands() if t >= 0.5 - EPS]
    assert {mode for _, _, mode in cmds} == {EcuState.RUNNING}
    stuck = M.decode_message(probe.sensor_frames(0)[250][1]).value  # the frame at 0.5 s
    assert isinstance(stuck, CornerVelocity)
    held_a = law_a(stuck.body_velocity_mps, stuck.wheel_velocity_mps)
    assert all(cur[0] == pytest.approx(held_a, abs=LSB_A / 2) for _, cur, _ in cmds)
    for c in (1, 2, 3):
        assert_follows_law(probe, c, 0.05)
    w, w0 = clean_trace().window(SETTLE_S, RMS_END_S), res.trace.window(SETTLE_S, RMS_END_S)
    print(f"\nFL stuck at v_body={stuck.body_velocity_mps:.4f} m/s, v_wheel={stuck.wheel_velocity_mps:.4f} m/s "
          f"(FL held at {held_a:.4f} A): rms a_g {rms(w0['a_g']):.4f} m/s^2 (clean {rms(w['a_g']):.4f}, "
          f"{100 * (rms(w0['a_g']) / rms(w['a_g']) - 1):+.1f} %); pitch {rms(w0['a_theta']):.4f} (clean "
          f"{rms(w['a_theta']):.4f}), roll {rms(w0['a_phi']):.4f} (clean {rms(w['a_phi']):.4f}) rad/s^2")


@pytest.mark.parametrize("delay_s", [0.002, 0.010, 0.030])
def test_delayed_sensor_frames_are_used_late_not_rejected(delay_s):
    res, probe = run([F.Delay(delay_s=delay_s, frames=VEL_NAMES)], RMS_END_S)
    assert res.ecu.counters.rejected_total == 0
    assert {mode for t, _, mode in probe.commands() if t > delay_s + 0.05} == {EcuState.RUNNING}
    r = rms_after_settling(res.trace)
    print(f"\nsensor frames {1e3 * delay_s:.0f} ms late: rms a_g {r:.4f} (clean {clean_rms():.4f}, passive "
          f"{passive_rms():.4f}); {100 * (r / clean_rms() - 1):+.1f} %")
    setpoints_in_range(probe)


def test_reordered_sensor_frames():
    res, probe = run([F.Reorder(probability=0.3, frames=VEL_NAMES)], RMS_END_S, seed=2)
    r = rms_after_settling(res.trace)
    print(f"\n30 % adjacent swaps: {res.stats.missed_commands} of {res.stats.cycles} cycles without a new "
          f"command (a held frame delays the cycle to the back-up timer), ECU rejected "
          f"{dict(res.ecu.counters.rejected)}; rms a_g {r:.4f} (clean {clean_rms():.4f}); "
          f"{100 * (r / clean_rms() - 1):+.1f} %")
    assert res.ecu.counters.rejected_total == 0 and res.node.driver.counters.timeouts == 0
    assert_no_gap(probe)
    assert r < passive_rms()
    setpoints_in_range(probe)


# --- any combination of faults: no exception, no NaN, no setpoint out of range --------------------

frames_st = st.lists(st.sampled_from(VEL_NAMES + ("DMP_Command", "ECU_Status", "DRV_Status")), max_size=3,
                     unique=True).map(tuple)
window = st.tuples(st.floats(0.0, 0.4), st.floats(0.05, 1.0)).map(lambda w: dict(start_s=w[0],
                                                                                  end_s=w[0] + w[1]))
unit = st.floats(0.0, 1.0)
corner = st.integers(0, 3)
spec_st = st.one_of(
    st.builds(F.DropRandom, rate=unit, frames=frames_st),
    st.builds(lambda w, e, n: F.DropBurst(every_s=e, count=n, **w), window, st.floats(0.01, 0.3),
              st.integers(1, 20)),
    st.builds(lambda w, d: F.Delay(delay_s=d, **w), window, st.floats(0.0, 0.05)),
    st.builds(F.Reorder, probability=unit),
    st.builds(lambda w, r, b: F.CorruptCrc(rate=r, byte=b, **w), window, unit, st.integers(0, 7)),
    st.builds(lambda w, c: F.FreezeCounter(corner=c, **w), window, corner),
    st.builds(lambda w, c, j, r: F.SkipCounter(corner=c, jump=j, rate=r, **w), window, corner,
              st.integers(1, 13), unit),
    st.builds(lambda c, b, wv: F.StuckSensor(corner=c, body=b, wheel=wv), corner,
              st.none() | st.floats(-3.2768, 3.2767), st.none() | st.floats(-6.5536, 6.5534)),
    st.builds(lambda w, c: F.SensorSilent(corner=c, **w), window, corner),
    st.builds(lambda w, r: F.CommandLost(rate=r, **w), window, unit),
    st.builds(lambda r, i, n: F.Babbler(rate_per_cycle=r, frame_id=i, dlc=n), st.floats(0.0, 5.0),
              st.integers(0, 0x7FF), st.integers(0, 8)),
    st.builds(F.ErrorFrames, rate_per_cycle=st.floats(0.0, 2.0)),
)


@settings(derandomize=True, max_examples=50, deadline=None, database=None,
          suppress_health_check=[HealthCheck.too_slow])
@given(st.lists(spec_st, min_size=1, max_size=5), st.integers(0, 2**16),
       st.sampled_from(("velocity", "accel")))
def test_no_combination_of_faults_breaks_the_output(specs, seed, kind):
    sensor = SensorModel(kinds=(kind,) * 4, velocity_noise_mps=0.01, accel_noise_mps2=0.1, seed=seed)
    res, probe = run(specs, 0.6, seed=seed, sensor=sensor)
    assert res.ecu.counters.handler_errors == 0
    if probe.sent:  # once started, the back-up timer keeps commands coming, whatever comes in
        assert_no_gap(probe)
    setpoints_in_range(probe)
    cur = np.column_stack([res.trace[f"i_{k}"] for k in range(1, 5)])
    assert np.all(np.isfinite(cur)) and np.all((cur >= 0.0) & (cur <= 0.5))
    assert np.all(np.isfinite(res.trace["a_g"]))
