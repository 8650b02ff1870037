"""ECU configuration: a frozen dataclass, read from TOML, validated field by field.

Every error names the TOML field and the reason, e.g. ``control.kd: must be >= 0, got -1``.
Defaults that the CAN matrix fixes (the control rate) are read from the DBC, not repeated here.

TOML layout (every key optional; see ``firmware_py/deploy/ecu.toml``)::

    [control]   law, rate_hz, backup_margin_s, slew_rate_a_per_s, and the gains of
                firmware_py.laws.LawGains (kd, m, i_on_a, i_off_a, c_sky_nspm, ...)
    [safety]    failsafe_current_a, stale_cycles, recovery_frames, startup_timeout_s
    [inputs]    kind ("velocity" | "accel" | "auto", all corners), prefer, accel_highpass_hz,
                max_counter_jump (1: a skipped alive counter drops the frame; 2..14 accept jumps),
                and a sub-table [inputs.corners] with FL/FR/RL/RR = kind per corner
    [bus]       interface, channel, bitrate (used by ``mr-ecu run`` unless given on the command line)
"""

from __future__ import annotations

import json
import math
import tomllib
from dataclasses import dataclass, field, fields
from pathlib import Path
from typing import Any

from can_dbc.codec import CORNERS

from .laws import I_MAX_A, LAW_NAMES, LawGains

#: Input kinds of a corner sensor.
INPUT_KINDS = ("velocity", "accel", "auto")

#: Default fail-safe coil current: a moderately stiff damper (see docs/firmware.md).
FAILSAFE_CURRENT_A = 0.25
#: Control cycles without a valid frame after which a corner is stale (opendbc: 10 periods).
STALE_CYCLES = 10
#: Consecutive good frames a corner needs to be used again (and to leave Startup).
RECOVERY_FRAMES = 10
#: Longest time spent in Startup waiting for every corner.
STARTUP_TIMEOUT_S = 2.0
#: Default corner frequency of the accelerometer integrator's high-pass filters.
ACCEL_HIGHPASS_HZ = 0.02
#: Bounds that keep a configuration physically sensible.
RATE_MIN_HZ, RATE_MAX_HZ = 1.0, 2000.0
GAIN_EXPONENT_MAX = 10.0
#: Bounds of the accelerometer bias time constant, s (shorter would eat the 1 Hz body motion).
BIAS_TAU_MIN_S, BIAS_TAU_MAX_S = 0.5, 600.0
#: Largest switching band of the laws (firmware_py.laws), m/s.
SWITCH_BAND_MAX_MPS = 0.1


#: Switch band of the laws in the deployed configuration (deploy/ecu.toml), m/s: chosen by
#: benchmarks/sensors.py (docs/sensors.md). A bare EcuConfig() keeps LawGains' 0, the paper's Eq. 5
#: exactly, as `mr-sim sil` and the report do unless told otherwise (--switch-band).
ECU_SWITCH_BAND_MPS = 0.005


def ecu_default_gains() -> LawGains:
    """The gains of a bare EcuConfig(): LawGains() (Eq. 5 exactly)."""
    return LawGains()


class ConfigError(ValueError):
    """A configuration value is missing, of the wrong type or out of range (one line)."""


def dbc_control_rate_hz() -> float:
    """Control rate fixed by the CAN matrix: 1 / cycle time of DMP_Command."""
    from can_dbc.codec import default_matrix

    return 1.0 / default_matrix().cycle_time_s("DMP_Command")


@dataclass(frozen=True)
class BusConfig:
    """python-can bus settings; None = not set (python-can's own config file decides)."""

    interface: str | None = None
    channel: str | None = None
    bitrate: int | None = None

    def kwargs(self) -> dict[str, Any]:
        return {
            k: v
            for k, v in (("interface", self.interface), ("channel", self.channel), ("bitrate", self.bitrate))
            if v is not None
        }


@dataclass(frozen=True)
class EcuConfig:
    law: str = "skyhook"
    gains: LawGains = field(default_factory=ecu_default_gains)
    control_rate_hz: float = field(default_factory=dbc_control_rate_hz)
    backup_margin_s: float = 0.0005  # timer back-up fires at period + margin after the last cycle
    #: a cycle's sensor frames must all be this recent to trigger it (None: half a period; 0: any age)
    gather_window_s: float | None = None
    slew_rate_a_per_s: float = 0.0  # 0 = no slew limit
    failsafe_current_a: float = FAILSAFE_CURRENT_A
    stale_cycles: int = STALE_CYCLES
    recovery_frames: int = RECOVERY_FRAMES
    startup_timeout_s: float = STARTUP_TIMEOUT_S
    input_kinds: tuple[str, str, str, str] = ("auto", "auto", "auto", "auto")
    auto_prefer: str = "velocity"
    accel_highpass_hz: float = ACCEL_HIGHPASS_HZ
    #: largest alive-counter step accepted (AUTOSAR's MaxDeltaCounter): 1 = every lost frame also
    #: costs the next one; 2 lets a frame after one lost frame through, and so on
    max_counter_jump: int = 1
    # --- real sensors (docs/sensors.md) ---
    #: time constant of the accelerometer bias estimate, s (None: 1/(2*pi*accel_highpass_hz))
    accel_bias_tau_s: float | None = None
    #: plausibility checks of the sensor values (range, rate, rigid-body residual; firmware_py.plausibility).
    #: Off in the bare core (its tests feed synthetic, non-rigid corner values); on in the deployed
    #: configuration (deploy/ecu.toml) and in the closed loop (mr-sim sil)
    plausibility: bool = False
    bus: BusConfig = field(default_factory=BusConfig)

    def __post_init__(self) -> None:
        errors = list(_check(self))
        if errors:
            raise ConfigError("; ".join(errors))

    @property
    def period_s(self) -> float:
        return 1.0 / self.control_rate_hz

    @property
    def gather_window(self) -> float:
        """The effective gather window, s (see ``Ecu.cycle_due``)."""
        return self.period_s / 2 if self.gather_window_s is None else self.gather_window_s

    @classmethod
    def from_dict(cls, data: dict[str, Any]) -> EcuConfig:
        return cls(**_parse(data))

    @classmethod
    def from_toml(cls, path: str | Path) -> EcuConfig:
        try:
            with open(path, "rb") as f:
                data = tomllib.load(f)
        except OSError as exc:
            raise ConfigError(f"cannot read {path}: {exc.strerror or exc}") from None
        except tomllib.TOMLDecodeError as exc:
            raise ConfigError(f"invalid TOML: {exc}") from None
        return cls.from_dict(data)

    def replace(self, **changes: Any) -> EcuConfig:
        values = {f.name: getattr(self, f.name) for f in fields(self)}
        values.update(changes)
        return EcuConfig(**values)

    def to_toml(self) -> str:
        """The TOML text that :meth:`from_toml` reads back as this configuration (every field)."""
        q = json.dumps  # a TOML basic string is a JSON string for these plain names
        ctl = [
            f"law = {q(self.law)}",
            f"rate_hz = {self.control_rate_hz!r}",
            f"backup_margin_s = {self.backup_margin_s!r}",
            f"slew_rate_a_per_s = {self.slew_rate_a_per_s!r}",
        ]
        if self.gather_window_s is not None:
            ctl.append(f"gather_window_s = {self.gather_window_s!r}")
        ctl += [f"{name} = {float(getattr(self.gains, name))!r}" for name in _GAIN_NAMES]
        lines = [
            "[control]",
            *ctl,
            "[safety]",
            f"failsafe_current_a = {self.failsafe_current_a!r}",
            f"stale_cycles = {self.stale_cycles}",
            f"recovery_frames = {self.recovery_frames}",
            f"startup_timeout_s = {self.startup_timeout_s!r}",
            "[inputs]",
            f"prefer = {q(self.auto_prefer)}",
            f"accel_highpass_hz = {self.accel_highpass_hz!r}",
            f"max_counter_jump = {self.max_counter_jump}",
            f"plausibility = {'true' if self.plausibility else 'false'}",
        ]
        if self.accel_bias_tau_s is not None:
            lines.append(f"accel_bias_tau_s = {self.accel_bias_tau_s!r}")
        bus = [f"{k} = {q(v) if isinstance(v, str) else v}" for k, v in self.bus.kwargs().items()]
        if bus:
            lines += ["[bus]", *bus]
        lines += ["[inputs.corners]"] + [f"{c} = {q(k)}" for c, k in zip(CORNERS, self.input_kinds)]
        return "\n".join(lines) + "\n"


# --- parsing -------------------------------------------------------------------------------

_GAIN_NAMES = tuple(f.name for f in fields(LawGains))
_SECTIONS = {
    "control": {"law", "rate_hz", "backup_margin_s", "gather_window_s", "slew_rate_a_per_s", *_GAIN_NAMES},
    "safety": {"failsafe_current_a", "stale_cycles", "recovery_frames", "startup_timeout_s"},
    "inputs": {
        "kind",
        "prefer",
        "accel_highpass_hz",
        "max_counter_jump",
        "corners",
        "accel_bias_tau_s",
        "plausibility",
    },
    "bus": {"interface", "channel", "bitrate"},
}


def _table(data: Any, path: str) -> dict[str, Any]:
    if not isinstance(data, dict):
        raise ConfigError(f"{path}: must be a table, got {type(data).__name__}")
    allowed = _SECTIONS.get(path, set(CORNERS)) if path else set(_SECTIONS)
    for key in data:
        if key not in allowed:
            where = f"{path}.{key}" if path else key
            raise ConfigError(f"{where}: unknown key (allowed: {', '.join(sorted(allowed))})")
    return data


def _num(v: Any, path: str) -> float:
    if isinstance(v, bool) or not isinstance(v, (int, float)):
        raise ConfigError(f"{path}: must be a number, got {v!r}")
    return float(v)


def _int(v: Any, path: str) -> int:
    if isinstance(v, bool) or not isinstance(v, int):
        raise ConfigError(f"{path}: must be an integer, got {v!r}")
    return v


def _str(v: Any, path: str) -> str:
    if not isinstance(v, str):
        raise ConfigError(f"{path}: must be a string, got {v!r}")
    return v


def _parse(data: dict[str, Any]) -> dict[str, Any]:
    root = _table(data, "")
    ctl = _table(root.get("control", {}), "control")
    saf = _table(root.get("safety", {}), "safety")
    inp = _table(root.get("inputs", {}), "inputs")
    bus = _table(root.get("bus", {}), "bus")
    out: dict[str, Any] = {}
    if "law" in ctl:
        out["law"] = _str(ctl["law"], "control.law")
    for key, name in (
        ("rate_hz", "control_rate_hz"),
        ("backup_margin_s", "backup_margin_s"),
        ("gather_window_s", "gather_window_s"),
        ("slew_rate_a_per_s", "slew_rate_a_per_s"),
    ):
        if key in ctl:
            out[name] = _num(ctl[key], f"control.{key}")
    gains = {g: _num(ctl[g], f"control.{g}") for g in _GAIN_NAMES if g in ctl}
    if gains:
        out["gains"] = ecu_default_gains().replace(**gains)
    for key in ("failsafe_current_a", "startup_timeout_s"):
        if key in saf:
            out[key] = _num(saf[key], f"safety.{key}")
    for key in ("stale_cycles", "recovery_frames"):
        if key in saf:
            out[key] = _int(saf[key], f"safety.{key}")
    kind = _str(inp.get("kind", "auto"), "inputs.kind")
    corners = _table(inp.get("corners", {}), "inputs.corners")
    out["input_kinds"] = tuple(_str(corners.get(c, kind), f"inputs.corners.{c}") for c in CORNERS)
    if "kind" in inp and kind not in INPUT_KINDS:
        raise ConfigError(f"inputs.kind: must be one of {', '.join(INPUT_KINDS)}, got {kind!r}")
    if "prefer" in inp:
        out["auto_prefer"] = _str(inp["prefer"], "inputs.prefer")
    if "accel_highpass_hz" in inp:
        out["accel_highpass_hz"] = _num(inp["accel_highpass_hz"], "inputs.accel_highpass_hz")
    if "max_counter_jump" in inp:
        out["max_counter_jump"] = _int(inp["max_counter_jump"], "inputs.max_counter_jump")
    if "accel_bias_tau_s" in inp:
        out["accel_bias_tau_s"] = _num(inp["accel_bias_tau_s"], "inputs.accel_bias_tau_s")
    if "plausibility" in inp:
        if not isinstance(inp["plausibility"], bool):
            raise ConfigError(f"inputs.plausibility: must be true or false, got {inp['plausibility']!r}")
        out["plausibility"] = inp["plausibility"]
    out["bus"] = BusConfig(
        interface=_str(bus["interface"], "bus.interface") if "interface" in bus else None,
        channel=str(bus["channel"]) if "channel" in bus else None,
        bitrate=_int(bus["bitrate"], "bus.bitrate") if "bitrate" in bus else None,
    )
    return out


# --- validation ------------------------------------------------------------------------------


def _range(name: str, x: float, lo: float | None = None, hi: float | None = None, *, lo_open: bool = False):
    if not isinstance(x, (int, float)) or isinstance(x, bool) or not math.isfinite(x):
        return f"{name}: must be a finite number, got {x!r}"
    if lo is not None and (x <= lo if lo_open else x < lo):
        return f"{name}: must be {'>' if lo_open else '>='} {lo:g}, got {x:g}"
    if hi is not None and x > hi:
        return f"{name}: must be <= {hi:g}, got {x:g}"
    return None


def _check(c: EcuConfig):
    """Yield one message per invalid field (TOML names)."""
    from can_dbc.codec import default_matrix

    if c.law not in LAW_NAMES:
        yield f"control.law: must be one of {', '.join(LAW_NAMES)}, got {c.law!r}"
    if (
        isinstance(c.max_counter_jump, bool)
        or not isinstance(c.max_counter_jump, int)
        or not 1 <= c.max_counter_jump <= 14
    ):
        yield f"inputs.max_counter_jump: must be a whole number 1..14, got {c.max_counter_jump!r}"
    g = c.gains
    checks = [
        _range("control.rate_hz", c.control_rate_hz, RATE_MIN_HZ, RATE_MAX_HZ),
        _range("control.kd", g.kd, 0.0),
        _range("control.kd_ground", g.kd_ground, 0.0),
        _range("control.m", g.m, 0.0, GAIN_EXPONENT_MAX, lo_open=True),
        _range("control.i_on_a", g.i_on_a, 0.0, I_MAX_A),
        _range("control.i_off_a", g.i_off_a, 0.0, I_MAX_A),
        _range("control.constant_a", g.constant_a, 0.0, I_MAX_A),
        _range("control.alpha", g.alpha, 0.0, 1.0),
        _range("control.c_sky_nspm", g.c_sky_nspm, 0.0),
        _range("control.c_min_nspm", g.c_min_nspm, 0.0),
        _range("control.c_max_nspm", g.c_max_nspm, 0.0),
        _range("safety.failsafe_current_a", c.failsafe_current_a, 0.0, I_MAX_A),
        _range("safety.startup_timeout_s", c.startup_timeout_s, 0.0, 600.0),
    ]
    yield from (e for e in checks if e)
    if math.isfinite(g.c_max_nspm) and math.isfinite(g.c_min_nspm) and g.c_max_nspm <= g.c_min_nspm:
        yield f"control.c_max_nspm: must be > c_min_nspm ({g.c_min_nspm:g}), got {g.c_max_nspm:g}"
    rate_ok = _range("control.rate_hz", c.control_rate_hz, RATE_MIN_HZ, RATE_MAX_HZ) is None
    if rate_ok:
        e = _range("control.backup_margin_s", c.backup_margin_s, 0.0, c.period_s)
        if e:
            yield e
        if c.gather_window_s is not None:
            e = _range("control.gather_window_s", c.gather_window_s, 0.0, c.period_s)
            if e:
                yield e
        lsb = default_matrix().signal("DMP_Command", "CurrentSetpointFL_A").scale
        min_slew = lsb * c.control_rate_hz
        e = _range("control.slew_rate_a_per_s", c.slew_rate_a_per_s, 0.0)
        if e:
            yield e
        elif 0.0 < c.slew_rate_a_per_s < min_slew:
            yield (
                f"control.slew_rate_a_per_s: must be 0 (off) or >= {min_slew:g} (one {lsb:g} A step "
                f"per cycle), got {c.slew_rate_a_per_s:g}"
            )
        e = _range(
            "inputs.accel_highpass_hz", c.accel_highpass_hz, 0.0, c.control_rate_hz / 20.0, lo_open=True
        )
        if e:
            yield e
    for name, v, lo in (
        ("safety.stale_cycles", c.stale_cycles, 1),
        ("safety.recovery_frames", c.recovery_frames, 1),
    ):
        if isinstance(v, bool) or not isinstance(v, int):
            yield f"{name}: must be an integer, got {v!r}"
        elif not lo <= v <= 100_000:
            yield f"{name}: must be in {lo}..100000, got {v}"
    if len(c.input_kinds) != 4:
        yield f"inputs.corners: need 4 corner kinds, got {len(c.input_kinds)}"
    for corner, kind in zip(CORNERS, c.input_kinds):
        if kind not in INPUT_KINDS:
            yield f"inputs.corners.{corner}: must be one of {', '.join(INPUT_KINDS)}, got {kind!r}"
    # --- real sensors ---
    if c.accel_bias_tau_s is not None:
        e = _range("inputs.accel_bias_tau_s", c.accel_bias_tau_s, BIAS_TAU_MIN_S, BIAS_TAU_MAX_S)
        if e:
            yield e
    if not isinstance(c.plausibility, bool):
        yield f"inputs.plausibility: must be true or false, got {c.plausibility!r}"
    e = _range("control.switch_band_mps", g.switch_band_mps, 0.0, SWITCH_BAND_MAX_MPS)
    if e:
        yield e
    if c.auto_prefer not in ("velocity", "accel"):
        yield f"inputs.prefer: must be velocity or accel, got {c.auto_prefer!r}"
    if c.bus.bitrate is not None and not 10_000 <= c.bus.bitrate <= 1_000_000:
        yield f"bus.bitrate: must be in 10000..1000000, got {c.bus.bitrate}"
