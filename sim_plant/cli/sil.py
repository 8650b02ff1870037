"""``mr-sim sil``: the car and the real firmware in a closed loop over CAN.

    mr-sim sil --bus virtual                          # embedded default: ECU in this process
    mr-sim sil --bus socketcan --channel vcan0        # `mr-ecu run` started as its own process
    mr-sim sil --bus socketcan --channel vcan0 --ecu external   # an ECU already on the bus
              --pace lockstep|realtime --log bus.log

Same road, control and output options as ``mr-sim run``; the control options become the ECU's
configuration. :func:`run_sil` is the same thing from Python.
"""

from __future__ import annotations

import argparse
import os
import subprocess
import sys
import tempfile
import time
import uuid
from dataclasses import dataclass

import can

from sim_plant.cli.options import (
    add_road_and_control_args,
    controller_spec_from_args,
    params_from_args,
    road_from_args,
)
from sim_plant.closedloop import sil
from sim_plant.closedloop.node import COMMAND_TIMEOUT_S, DamperDriver, PlantNode, SensorModel
from sim_plant.offline.runner import step_grid
from sim_plant.physics.plant import Plant

BUSES = ("virtual", "socketcan")
ECU_MODES = ("embedded", "spawn", "external")


@dataclass
class SilResult:
    trace: object  # sim_plant.physics.trace.Trace
    stats: sil.SilStats
    ecu: object | None  # the embedded firmware_py.Ecu (None when the ECU ran elsewhere)
    node: PlantNode


def ecu_config_for(spec, rate_hz: float, base=None):
    """The firmware configuration that a ``--control`` spec describes."""
    from firmware_py import EcuConfig

    if spec.name == "passive":
        raise ValueError("--control passive needs no ECU: use `mr-sim run --control passive`")
    cfg = base or EcuConfig(plausibility=True)  # as deployed (firmware_py/deploy/ecu.toml)
    return cfg.replace(law=spec.name, gains=spec.gains, control_rate_hz=float(rate_hz))


#: Timer cycles (one period plus the margin apart) before a corner is stale, for an ECU process
#: in lockstep with the plant: 250 is a second of plant pause at 500 Hz.
LOCKSTEP_STALE_CYCLES = 250


def lockstep_ecu_config(cfg):
    """The configuration of an ECU process paced by a lockstep plant. In lockstep the plant, not
    the wall clock, sets the pace, but the ECU process keeps its own wall clock: its back-up timer
    is set to the longest the ECU allows (one period beyond the cycle), so that it rarely races
    the plant, and a pause of the plant (a descheduled process, a slow guest) must not look like
    silent sensors, so staleness takes LOCKSTEP_STALE_CYCLES timer cycles. Only the bench's timing
    changes: the law, limits and validity checks are the configured ones."""
    return cfg.replace(
        backup_margin_s=cfg.period_s, stale_cycles=max(cfg.stale_cycles, LOCKSTEP_STALE_CYCLES)
    )


def spawn_ecu(
    cfg, interface: str, channel: str, log_path: str | None = None, extra_env: dict | None = None
) -> subprocess.Popen:
    """Start ``mr-ecu run`` in its own process on the given bus."""
    fd, path = tempfile.mkstemp(prefix="mr-ecu-", suffix=".toml")
    with os.fdopen(fd, "w") as f:
        f.write(cfg.to_toml())
    cmd = [
        sys.executable,
        "-m",
        "firmware_py.cli",
        "run",
        "--config",
        path,
        "--interface",
        interface,
        "--channel",
        channel,
    ]
    if log_path:
        cmd += ["--log", log_path]
    env = dict(os.environ, **(extra_env or {}))
    return subprocess.Popen(cmd, stdin=subprocess.DEVNULL, env=env)


def wait_for_ecu(bus: can.BusABC, timeout_s: float = 20.0, clock=time.monotonic) -> bool:
    """Block until the ECU shows up on the bus (any ECU frame), or the timeout passes."""
    from can_dbc.codec import default_matrix

    m = default_matrix()
    ecu_ids = {m.frame_id("DMP_Command"), m.frame_id("ECU_Status")}
    deadline = clock() + timeout_s
    while (left := deadline - clock()) > 0:
        msg = bus.recv(min(left, 0.5))
        if msg is not None and msg.arbitration_id in ecu_ids:
            return True
    return False


def run_sil(
    road,
    spec,
    duration_s: float,
    rate_hz: float = 500.0,
    *,
    params=None,
    bus: str = "virtual",
    channel: str | None = None,
    ecu_mode: str | None = None,
    pace: str = "lockstep",
    log_path: str | None = None,
    ecu_config=None,
    sensor: SensorModel = SensorModel(),
    command_timeout_s: float = COMMAND_TIMEOUT_S,
    dt_s: float | None = None,
    record_rate_hz: float | None = 1000.0,
    injector=None,
    lockstep_timeout_s: float = 0.5,
    ecu_log_path: str | None = None,
    on_cycle=None,
) -> SilResult:
    """Closed loop of the car and the firmware over a python-can bus; see the module doc."""
    from sim_plant.physics.params import DamperParams, DriverParams, ParamSet, VehicleParams

    params = params or ParamSet(VehicleParams(), DamperParams(), DriverParams())
    if bus not in BUSES:
        raise ValueError(f"--bus must be one of {', '.join(BUSES)}, got {bus!r}")
    ecu_mode = ecu_mode or ("embedded" if bus == "virtual" else "spawn")
    if ecu_mode not in ECU_MODES:
        raise ValueError(f"--ecu must be one of {', '.join(ECU_MODES)}, got {ecu_mode!r}")
    if bus == "virtual" and ecu_mode != "embedded":
        raise ValueError("the virtual bus lives in this process: it takes only --ecu embedded")
    if bus == "virtual" and pace != "lockstep":
        raise ValueError("--pace realtime needs the ECU in its own process: use --bus socketcan")
    cfg = ecu_config_for(spec, rate_hz, ecu_config)
    dt_s, subs, rec_every, _ = step_grid(duration_s, rate_hz, dt_s, record_rate_hz)
    plant = Plant(road, "mr", params.vehicle, params.damper, params.driver, dt_s, rec_every * dt_s)
    node = PlantNode(plant, sensor, DamperDriver(command_timeout_s))
    hooks = {}
    if injector is not None:
        hooks = {"bus_filter": injector.filter, "on_cycle": injector.on_cycle}
    if on_cycle is not None:
        inner = hooks.get("on_cycle")
        hooks["on_cycle"] = on_cycle if inner is None else (lambda k: (inner(k), on_cycle(k)))

    if bus == "virtual":
        from firmware_py import Ecu

        chan = channel or f"mr-sil-{uuid.uuid4().hex}"
        with (
            can.Bus(interface="virtual", channel=chan) as plant_bus,
            can.Bus(interface="virtual", channel=chan) as ecu_bus,
        ):
            ecu = Ecu(cfg, matrix=node.sensors.matrix)  # the sensors' cycle times (sensor_matrix)
            stats = sil.run(
                node,
                plant_bus,
                duration_s,
                rate_hz=rate_hz,
                pace="lockstep",
                ecu=sil.EmbeddedEcu(ecu, ecu_bus),
                log_path=log_path,
                **hooks,
            )
        return SilResult(plant.trace(), stats, ecu, node)

    channel = channel or "vcan0"
    if pace == "lockstep":
        cfg = lockstep_ecu_config(cfg)
    proc = None
    with can.Bus(interface="socketcan", channel=channel, receive_own_messages=False) as plant_bus:
        try:
            if ecu_mode == "spawn":
                proc = spawn_ecu(cfg, "socketcan", channel, ecu_log_path)
            if not wait_for_ecu(plant_bus):
                raise OSError(f"no ECU answered on {channel}")
            stats = sil.run(
                node,
                plant_bus,
                duration_s,
                rate_hz=rate_hz,
                pace=pace,
                log_path=log_path,
                lockstep_timeout_s=lockstep_timeout_s,
                **hooks,
            )
        finally:
            if proc is not None:
                proc.terminate()
                try:
                    proc.wait(10)
                except subprocess.TimeoutExpired:
                    proc.kill()
                    proc.wait()
    return SilResult(plant.trace(), stats, None, node)


def add_parser(subparsers) -> argparse.ArgumentParser:
    p = subparsers.add_parser(
        "sil",
        help="closed loop: the car and the firmware over CAN",
        description="Closed loop of the simulated car and the real firmware over CAN.",
        allow_abbrev=False,
    )
    add_road_and_control_args(p)
    p.set_defaults(rate=500.0)
    b = p.add_argument_group("bus")
    b.add_argument("--bus", choices=BUSES, default="virtual", help="python-can interface (default virtual)")
    b.add_argument("--channel", help="bus channel (socketcan default vcan0)")
    b.add_argument(
        "--ecu",
        dest="ecu_mode",
        choices=ECU_MODES,
        help="embedded (virtual), spawn `mr-ecu run` (socketcan default), or external",
    )
    b.add_argument("--pace", choices=sil.PACINGS, default="lockstep", help="lockstep (default) or realtime")
    b.add_argument("--log", help="log every frame (python-can format by extension: .log .asc .blf)")
    b.add_argument("--ecu-config", help="base ECU configuration (TOML); --control options override the law")
    b.add_argument(
        "--sensor-kind",
        default="velocity",
        help="velocity | accel, for all corners or per corner as FL,FR,RL,RR (e.g. velocity,accel,...)",
    )
    b.add_argument(
        "--fault", action="append", default=[], help="inject a fault (repeatable), e.g. drop:rate=0.1"
    )
    n = p.add_argument_group("sensor imperfections (seeded by --seed)")
    n.add_argument("--velocity-noise", type=float, default=0.0, help="velocity sensors: white noise std, m/s")
    n.add_argument("--velocity-bias", type=float, default=0.0, help="velocity sensors: bias, m/s")
    n.add_argument("--accel-noise", type=float, default=0.0, help="accelerometers: white noise std, m/s^2")
    n.add_argument("--accel-bias", type=float, default=0.0, help="accelerometers: bias, m/s^2")
    n.add_argument(
        "--accel-bias-drift", type=float, default=0.0, help="accelerometers: bias drift, m/s^2 per s"
    )
    n.add_argument(
        "--random-bias-signs",
        action="store_true",
        help="each corner and axis gets the bias with its own seeded sign (independent sensors)",
    )
    n.add_argument(
        "--sensor-rate",
        type=float,
        help="sensors free-running at this rate, Hz (whole ms per frame; the DBC's cycle time follows)",
    )
    n.add_argument(
        "--sensor-phase",
        help="first sample time per corner, s: one value or FL,FR,RL,RR (free-running sensors)",
    )
    n.add_argument(
        "--switch-band",
        type=float,
        default=0.0,
        help="chatter remedy of the switching laws, m/s (0: the paper's Eq. 5 exactly; docs/sensors.md)",
    )
    return p


def _sensor_model(args) -> SensorModel:
    text = args.sensor_kind
    kinds = [k.strip() for k in text.split(",")]
    if len(kinds) == 1:
        kinds = kinds * 4
    if len(kinds) != 4:
        raise ValueError(f"--sensor-kind takes one kind or four (FL,FR,RL,RR), got {text!r}")
    for name in ("velocity_noise", "accel_noise"):
        if not getattr(args, name) >= 0:
            raise ValueError(f"--{name.replace('_', '-')} must be >= 0, got {getattr(args, name)}")
    phase = (0.0,) * 4
    text = getattr(args, "sensor_phase", None)
    if text:
        try:
            ph = [float(x) for x in text.split(",")]
        except ValueError:
            raise ValueError(f"--sensor-phase takes numbers, got {text!r}") from None
        phase = tuple(ph * 4 if len(ph) == 1 else ph)
        if len(phase) != 4:
            raise ValueError(f"--sensor-phase takes one value or four (FL,FR,RL,RR), got {text!r}")
    rate = getattr(args, "sensor_rate", None)
    if rate is None and phase != (0.0,) * 4:
        raise ValueError("--sensor-phase needs --sensor-rate")
    return SensorModel(
        kinds=tuple(kinds),
        velocity_noise_mps=args.velocity_noise,
        velocity_bias_mps=args.velocity_bias,
        accel_noise_mps2=args.accel_noise,
        accel_bias_mps2=args.accel_bias,
        seed=args.seed,
        accel_bias_drift_mps2_per_s=getattr(args, "accel_bias_drift", 0.0),
        random_bias_signs=getattr(args, "random_bias_signs", False),
        rate_hz=rate,
        phase_s=phase,
    )


def run(args: argparse.Namespace) -> int:
    from sim_plant.offline.metrics import summary

    params = params_from_args(args)
    road = road_from_args(args, params)
    spec = controller_spec_from_args(args)
    if args.switch_band and spec.gains is not None:
        spec = type(spec)(spec.name, spec.gains.replace(switch_band_mps=args.switch_band))
    base = None
    if args.ecu_config:
        from firmware_py import EcuConfig

        base = EcuConfig.from_toml(args.ecu_config)
    injector = None
    if args.fault:
        from sim_plant.closedloop.faults import FaultInjector, parse_faults

        injector = FaultInjector(parse_faults(args.fault), seed=args.seed)
    res = run_sil(
        road,
        spec,
        args.duration,
        args.rate,
        params=params,
        bus=args.bus,
        channel=args.channel,
        ecu_mode=args.ecu_mode,
        pace=args.pace,
        log_path=args.log,
        ecu_config=base,
        sensor=_sensor_model(args),
        dt_s=args.dt,
        record_rate_hz=args.record_rate,
        injector=injector,
    )
    if args.out:
        res.trace.to_csv(args.out)
    st = res.stats
    s = summary(res.trace, vehicle=params.vehicle)
    print(
        f"{args.road} road, {spec.name} over {args.bus} ({args.pace}), {args.duration:g} s at {args.rate:g} Hz "
        f"in {st.wall_s:.2f} s wall ({st.cycles * (1 / args.rate) / max(st.wall_s, 1e-9):.1f}x real time)"
    )
    print(
        f"  cycles {st.cycles}  commands {st.commands}  missed {st.missed_commands}  "
        f"frames sent {st.frames_sent}  received {st.frames_received}"
    )
    print(f"  rms a_g {s['rms_a_g']:.4f} m/s^2   peak a_g {s['peak_a_g']:.4f} m/s^2")
    if injector is not None:
        print(f"  faults: {injector.counters.summary()}")
    mon = res.ecu.plausibility if res.ecu is not None else None
    if mon is not None:
        c = mon.counters
        print(
            f"  plausibility: {c.detections} corner flags, {c.residual_alarms} residual alarms, "
            f"{c.implausible_samples} implausible samples, {c.saturated_episodes} saturations; "
            f"peak residual {mon.peak_residual_mps:.4f} m/s"
        )
    if args.out:
        print(f"  wrote {len(res.trace)} rows to {args.out}")
    return 0
