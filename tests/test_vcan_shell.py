"""The ECU shell on a real SocketCAN vcan, `mr-ecu run` in its own process: a stall
(SIGSTOP / SIGCONT), the link taken down and up again, a second ECU on the same bus.

Run with ``scripts/with-vcan .venv/bin/python -m pytest -m vcan -k shell``. Each test prints the
figures it measured (``-s``), the ones docs/safety.md quotes.
"""

from __future__ import annotations

import os
import signal
import subprocess
import time

import can
import pytest
from vcan_support import (
    CMD_ID,
    FAULTS_ID,
    PERIOD_S,
    Capture,
    Ecu,
    Listener,
    M,
    decode,
    need,
    send_bursts,
    wait_for_frame,
)

from firmware_py import EcuConfig
from firmware_py.config import BusConfig

pytestmark = pytest.mark.vcan

MIN_GAP_S = PERIOD_S / 2


def test_shell_a_stopped_ecu_resumes_at_its_cycle_time_and_counts_the_cycles_it_missed(
    vcan_channel, tmp_path
):
    cap = Capture(vcan_channel, tmp_path / "stall.log")
    cap.start()
    ecu = Ecu(vcan_channel, EcuConfig())
    times = {}

    def on_burst(k, t):  # k: the burst's index on the 2 ms grid (late bursts are skipped)
        # wall-clock times, as candump stamps: the ECU is stopped at the latest once kill()
        # returned, and until SIGCONT is sent at the earliest
        if k >= 400 and "stop" not in times:
            ecu.proc.send_signal(signal.SIGSTOP)
            times["stop"] = time.time()
        elif k >= 550 and "cont" not in times:
            times["cont"] = time.time()
            ecu.proc.send_signal(signal.SIGCONT)

    try:
        wait_for_frame(vcan_channel, CMD_ID)
        send_bursts(vcan_channel, 1.6, on_burst)
    finally:
        frames = cap.stop()
        assert ecu.stop() == 0
    cmds = decode(frames, CMD_ID)[:-1]  # the last is the goodbye after SIGTERM
    stamps = [t for t, _ in cmds]
    spacing = [b - a for a, b in zip(stamps, stamps[1:])]
    # the gap in the commands that spans the time the ECU was stopped
    i = next(j for j in range(len(spacing)) if stamps[j] <= times["stop"] and stamps[j + 1] >= times["cont"])
    gap_s = spacing[i]
    t_resume = stamps[i + 1]
    # never two commands closer than half a period, before, during or after the stall
    assert min(spacing) >= MIN_GAP_S - 20e-6, min(spacing)  # candump's stamps: kernel receive time
    stalled_s = times["cont"] - times["stop"]
    # no burst after it: at most one command per half period
    burst = [t for t in stamps if t_resume <= t < t_resume + 0.020]
    assert len(burst) <= 0.020 / MIN_GAP_S + 1, len(burst)
    # the fresh frames were used: Running right after the stall, no fail-safe episode
    modes_after = [c.mode for t, c in cmds if t_resume <= t < t_resume + 0.050]
    assert modes_after and all(m == 1 for m in modes_after), modes_after
    # ECU_Faults counts what was missed across the gap: the 2 ms steps in it, less the one it ran
    # ECU_Faults counts what was missed: at least the 2 ms steps of the gap less the one it ran,
    # at most those of every gap in the command stream between the two ECU_Faults frames (after a
    # stall the ECU first handles the frames queued meanwhile, which takes time of its own)
    faults = decode(frames, FAULTS_ID)
    t_before, before = max((t, f.missed_cycles) for t, f in faults if t < stamps[i] + 1e-6)
    t_after, after = min((t, f.missed_cycles) for t, f in faults if t > t_resume)
    lower = gap_s / PERIOD_S - 1
    window = [g for g, t in zip(spacing, stamps) if t_before <= t < t_after]
    upper = sum(g / PERIOD_S - 1 for g in window if g > 1.5 * PERIOD_S)
    assert lower - 3 <= after - before <= upper + 3, (after - before, lower, upper)
    drain_s = max(g for g, t in zip(spacing, stamps) if t_resume <= t < t_resume + 0.5)
    print(
        f"\nstall {stalled_s * 1e3:.0f} ms (SIGSTOP..SIGCONT): command gap {gap_s * 1e3:.1f} ms, "
        f"{after - before} cycles counted missed ({lower:.0f} in the gap, {upper:.0f} in all gaps), "
        f"longest gap in the 0.5 s after {drain_s * 1e3:.1f} ms (the queued frames), {len(burst)} "
        f"commands in the 20 ms after, closest two commands {min(spacing) * 1e3:.3f} ms apart"
    )


def _ip(*args: str) -> None:
    subprocess.run([need("ip"), "link", "set", *args], check=True, timeout=30)


def test_shell_link_down_is_reported_stops_the_watchdog_and_up_again_resumes(vcan_channel):
    if os.geteuid() != 0:
        pytest.fail("taking the link down needs root (the vcan guest runs as root)")
    cfg = EcuConfig(bus=BusConfig(dead_restart_s=0.5))
    listener = Listener(vcan_channel)
    ecu = Ecu(vcan_channel, cfg, watchdog_usec=400_000)  # pings every 0.2 s while healthy
    times = {}

    def on_burst(k, t):  # k: the burst's index on the 2 ms grid (late bursts are skipped)
        if k >= 250 and "down" not in times:
            times["down"] = t
            _ip(vcan_channel, "down")
        elif k >= 1000 and "up" not in times:
            _ip(vcan_channel, "up")
            times["up"] = time.monotonic()

    try:
        wait_for_frame(vcan_channel, CMD_ID)
        try:
            sent = send_bursts(vcan_channel, 3.0, on_burst)
        finally:
            _ip(vcan_channel, "up")
        t_ok = ecu.wait_line("-> Ok")
    finally:
        frames = listener.stop()
        assert ecu.stop() == 0
    assert sent["send_errors"] > 0  # the sender saw the link down too
    t_down, t_up = times["down"], times["up"]
    t_seen = ecu.first_line("-> LinkDown")
    t_held = ecu.first_line("watchdog no longer fed")
    assert t_seen is not None and t_held is not None, ecu.lines
    detect_s = t_seen - t_down
    assert 0 <= detect_s < 0.5, detect_s
    # the watchdog: fed before, not fed from dead_restart_s after the link went down until it
    # was up again, fed again after
    pings = [t for t, d in ecu.notify if d == b"WATCHDOG=1"]
    assert any(t < t_down for t in pings)
    assert t_held - t_down >= cfg.bus.dead_restart_s - 0.01, t_held - t_down
    silent = [t for t in pings if t_held + 0.01 < t < t_up]
    assert not silent, silent
    assert any(t > t_up for t in pings)
    assert t_ok >= t_up - 0.01 and t_ok - t_up < 0.5, t_ok - t_up
    # on the bus after the link is up: commands again, and ECU_Faults says Ok
    after = [m for t, m in frames if t > t_ok]
    assert sum(m.arbitration_id == CMD_ID for m in after) > 50, [
        (round(t - t_down, 3), ln) for t, ln in ecu.lines
    ]
    faults = decode(after, FAULTS_ID)
    assert faults and faults[-1][1].bus_state == M.value_of("ECU_Faults", "BusState", "Ok")
    print(
        f"\nlink down: reported after {detect_s * 1e3:.0f} ms, watchdog held after "
        f"{(t_held - t_down) * 1e3:.0f} ms (dead_restart_s {cfg.bus.dead_restart_s:g} s); link up: Ok after "
        f"{(t_ok - t_up) * 1e3:.0f} ms"
    )


@pytest.mark.xfail(
    reason="detecting a second sender of the ECU's own frame IDs is the core's part (SecondEcu in "
    "ECU_Faults), not in this version of firmware_py.core",
    strict=False,
)
def test_shell_two_ecus_on_one_bus_each_report_second_ecu(vcan_channel, tmp_path):
    logs = [tmp_path / "ecu1.log", tmp_path / "ecu2.log"]
    ecus = [Ecu(vcan_channel, EcuConfig(), log_path=p) for p in logs]
    try:
        wait_for_frame(vcan_channel, CMD_ID)
        send_bursts(vcan_channel, 1.0)
    finally:
        for e in ecus:
            assert e.stop() == 0
    for p in logs:
        reader = can.LogReader(str(p))
        own = [m for m in reader if not m.is_rx]
        faults = decode(own, FAULTS_ID)
        assert faults and faults[-1][1].second_ecu, p
