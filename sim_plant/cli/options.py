"""Command-line options shared by every subcommand that drives the car: road, control, output.

add_road_and_control_args(parser)      # adds the options
road = road_from_args(args)            # a sim_plant.physics.roads object
spec = controller_spec_from_args(args) # .suspension, .make() -> controller or None
params = params_from_args(args)        # ParamSet (defaults, or --params FILE)
"""

from __future__ import annotations

import argparse
from dataclasses import dataclass

from sim_plant.physics.params import ParamSet, load_params
from sim_plant.physics.roads import Harmonic, Pulse, Sweep, default_delay_s, iso8608, load_profile_csv

ROADS = ("harmonic", "pulse", "sweep", "iso8608", "profile")
CONTROLS = ("passive", "skyhook", "onoff", "karnopp", "groundhook", "hybrid", "constant")
KMH = 1 / 3.6


def _positive(value: str) -> float:
    try:
        v = float(value)
    except ValueError:
        raise argparse.ArgumentTypeError(f"not a number: {value!r}") from None
    if not v > 0:
        raise argparse.ArgumentTypeError(f"must be > 0, got {value}")
    return v


def _nonneg(value: str) -> float:
    try:
        v = float(value)
    except ValueError:
        raise argparse.ArgumentTypeError(f"not a number: {value!r}") from None
    if not v >= 0:
        raise argparse.ArgumentTypeError(f"must be >= 0, got {value}")
    return v


def add_road_and_control_args(parser: argparse.ArgumentParser) -> None:
    """Road, control, simulation and output options (the same for run, sil, ...)."""
    r = parser.add_argument_group("road")
    r.add_argument("--road", choices=ROADS, default="harmonic", help="road input (default harmonic)")
    r.add_argument("--amp-left", type=_nonneg, help="left amplitude, m (harmonic 0.02, pulse 0.02)")
    r.add_argument("--amp-right", type=_nonneg, help="right amplitude, m (harmonic 0.02, pulse 0.01)")
    r.add_argument("--freq", type=_positive, default=1.5, help="harmonic frequency, Hz (default 1.5)")
    r.add_argument("--speed", type=_positive, help="vehicle speed, km/h (default 60; 50 for iso8608/profile)")
    r.add_argument("--delay", type=_nonneg, help="rear-wheel delay, s (default (a+b)/speed)")
    r.add_argument("--w0", type=_positive, default=10.4, help="pulse: w0, rad/s (default 10.4)")
    r.add_argument("--mu", type=_positive, default=3.0, help="pulse: mu (default 3)")
    r.add_argument("--pulse-start", type=_nonneg, default=0.0, help="pulse: onset time, s (default 0)")
    r.add_argument("--sweep-amp", type=_nonneg, default=0.01, help="sweep: a_m of Eq. 6, m (default 0.01)")
    r.add_argument("--f-t", type=_positive, default=1.3, help="sweep: f_T of Eq. 6, Hz (default 1.3)")
    r.add_argument("--f-start", type=_positive, default=0.5, help="sweep: start frequency, Hz (default 0.5)")
    r.add_argument("--f-end", type=_positive, default=25.0, help="sweep: end frequency, Hz (default 25)")
    r.add_argument(
        "--sweep-time", type=_positive, help="sweep: duration of the log sweep, s (default --duration)"
    )
    r.add_argument("--class", dest="road_class", default="C", help="iso8608: road class A-H (default C)")
    r.add_argument("--seed", type=int, default=0, help="iso8608: random seed (default 0)")
    r.add_argument(
        "--right-scale", type=_nonneg, default=0.5, help="iso8608: right/left amplitude (default 0.5)"
    )
    r.add_argument(
        "--lr-correlation", type=_nonneg, default=1.0, help="iso8608: left/right correlation 0..1 (default 1)"
    )
    r.add_argument("--file", help="profile: CSV with distance_m,left_m,right_m")
    c = parser.add_argument_group("control")
    c.add_argument("--control", choices=CONTROLS, default="skyhook", help="control law (default skyhook)")
    c.add_argument("--kd", type=float, help="skyhook/hybrid gain kd, A/(m/s)^m (default 3)")
    c.add_argument("--m", type=float, help="skyhook exponent m (default 2)")
    c.add_argument("--current", type=float, help="constant: coil current, A")
    c.add_argument("--i-on", type=float, help="onoff: on current, A")
    c.add_argument("--i-off", type=float, help="onoff: off current, A")
    c.add_argument("--c-sky", type=float, help="karnopp: sky-hook damping, N s/m")
    c.add_argument("--kd-ground", type=float, help="groundhook/hybrid gain")
    c.add_argument("--alpha", type=float, help="hybrid weight of skyhook, 0..1")
    c.add_argument("--rate", type=_positive, default=1000.0, help="controller rate, Hz (default 1000)")
    s = parser.add_argument_group("simulation and output")
    s.add_argument("--duration", type=_positive, default=6.0, help="simulated time, s (default 6)")
    s.add_argument("--dt", type=_positive, help="integration step, s (default 0.25 ms, divides the period)")
    s.add_argument("--params", help="TOML file overriding [vehicle], [damper], [driver] parameters")
    s.add_argument("--out", help="write the samples to this CSV file")
    s.add_argument(
        "--record-rate", type=_positive, default=1000.0, help="samples per second in --out (default 1000)"
    )


def road_from_args(args: argparse.Namespace, params: ParamSet | None = None):
    """The road object the options describe."""
    wheelbase = (params or params_from_args(args)).vehicle.wheelbase_m
    random_like = args.road in ("iso8608", "profile")
    speed_mps = (args.speed if args.speed is not None else (50.0 if random_like else 60.0)) * KMH
    delay = args.delay if args.delay is not None else default_delay_s(speed_mps, wheelbase)
    if args.road == "harmonic":
        left = 0.02 if args.amp_left is None else args.amp_left
        right = 0.02 if args.amp_right is None else args.amp_right
        return Harmonic(left, right, args.freq, delay)
    if args.road == "pulse":
        left = 0.02 if args.amp_left is None else args.amp_left
        right = 0.01 if args.amp_right is None else args.amp_right
        return Pulse(left, right, args.w0, args.mu, delay, args.pulse_start)
    if args.road == "sweep":
        sweep_s = args.sweep_time if args.sweep_time is not None else args.duration
        return Sweep(args.f_start, args.f_end, sweep_s, args.sweep_amp, args.f_t, delay)
    if args.road == "iso8608":
        return iso8608(
            args.road_class,
            speed_mps,
            args.seed,
            delay,
            args.right_scale,
            args.lr_correlation,
            wheelbase_m=wheelbase,
        )
    if not args.file:
        raise ValueError("--road profile needs --file FILE.csv")
    return load_profile_csv(args.file, speed_mps, delay, wheelbase)


@dataclass(frozen=True)
class ControllerSpec:
    """Which law, with which gains, on which suspension."""

    name: str
    gains: object | None  # firmware_py.laws.LawGains, or None for passive

    @property
    def suspension(self) -> str:
        return "passive" if self.name == "passive" else "mr"

    def make(self):
        """The controller callable (firmware_py.laws.make_law), or None for passive."""
        if self.name == "passive":
            return None
        from firmware_py.laws import make_law

        return make_law(self.name, self.gains)


_GAIN_OPTIONS = {
    "kd": "kd",
    "m": "m",
    "current": "constant_a",
    "i_on": "i_on_a",
    "i_off": "i_off_a",
    "c_sky": "c_sky_nspm",
    "kd_ground": "kd_ground",
    "alpha": "alpha",
}


def controller_spec_from_args(args: argparse.Namespace) -> ControllerSpec:
    if args.control == "passive":
        return ControllerSpec("passive", None)
    from firmware_py.laws import LawGains

    if args.control == "constant" and args.current is None:
        raise ValueError("--control constant needs --current A")
    changes = {
        field: getattr(args, opt) for opt, field in _GAIN_OPTIONS.items() if getattr(args, opt) is not None
    }
    return ControllerSpec(args.control, LawGains().replace(**changes))


def params_from_args(args: argparse.Namespace) -> ParamSet:
    if getattr(args, "params", None):
        return load_params(args.params)
    from sim_plant.physics.params import DamperParams, DriverParams, VehicleParams

    return ParamSet(VehicleParams(), DamperParams(), DriverParams())
