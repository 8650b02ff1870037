"""Reproducible fault injection on the bus between the plant node and the ECU.

A :class:`FaultInjector` holds a list of fault specs (small frozen dataclasses) and applies
them, in list order, to every batch of frames passing one way: ``tx`` (plant -> bus) or ``rx``
(bus -> plant). It is pure: time is passed in, randomness comes from ``random.Random`` seeded
per fault, there is no clock. It plugs into the closed loop as

    inj = FaultInjector([DropRandom(0.1), StuckSensor(corner=0, body=0.2)], seed=1)
    sil.run(node, bus, 5.0, bus_filter=inj.filter, on_cycle=inj.on_cycle)

and works on plain lists of ``can.Message`` alike. Every spec takes the keyword-only target
fields of :class:`FaultSpec`: an active window ``[start_s, end_s)``, DBC frame names, a
corner index (its sensor frames) and a direction. What it did is in ``inj.counters``.

Noise and bias of the sensors themselves are in :class:`sim_plant.node.SensorModel`.
"""

from __future__ import annotations

import math
import random
from dataclasses import dataclass, fields, replace

import can

from can_dbc import e2e
from can_dbc.codec import CORNERS, CornerAccel, CornerVelocity, FrameStatus, Matrix, default_matrix

DIRECTIONS = ("any", "tx", "rx")
_EPS_S = 1e-9  # time comparisons: simulated time accumulates rounding


def _check(ok: bool, what: str) -> None:
    if not ok:
        raise ValueError(what)


def _unit(x) -> bool:
    return 0.0 <= x <= 1.0


#: Field name -> (test, wording): checked for every spec that has the field.
_RULES = {
    "corner": (lambda x: x is None or x in range(4), "0..3"),
    "direction": (lambda x: x in DIRECTIONS, f"one of {DIRECTIONS}"),
    "rate": (_unit, "in [0, 1]"), "probability": (_unit, "in [0, 1]"),
    "every_s": (lambda x: x > 0, "> 0"), "length_s": (lambda x: x >= 0, ">= 0"),
    "count": (lambda x: x >= 0 and x == int(x), "a whole number >= 0"),
    "delay_s": (lambda x: x >= 0, ">= 0"), "rate_per_cycle": (lambda x: x >= 0, ">= 0"),
    "byte": (lambda x: x in range(8), "0..7"), "bit": (lambda x: x is None or x in range(8), "0..7"),
    "jump": (lambda x: x in range(1, e2e.COUNTER_MODULO - 1), f"1..{e2e.COUNTER_MODULO - 2}"),
    "frame_id": (lambda x: x in range(0x800), "an 11-bit ID 0..0x7FF"), "dlc": (lambda x: x in range(9), "0..8"),
}


@dataclass(frozen=True, kw_only=True)
class FaultSpec:
    """Target of a fault: all given conditions must hold (empty ``frames`` = any frame)."""

    start_s: float = 0.0
    end_s: float = math.inf
    frames: tuple[str, ...] = ()  # DBC message names, e.g. ("SNS_FL_Velocity", "DMP_Command")
    corner: int | None = None  # 0..3: the frames of that corner's sensor
    direction: str = "any"  # "tx" plant -> bus, "rx" bus -> plant, or "any"
    seed: int = 0  # mixed with the injector's seed and the fault's position

    def __post_init__(self) -> None:
        object.__setattr__(self, "frames", (self.frames,) if isinstance(self.frames, str) else tuple(self.frames))
        _check(self.end_s > self.start_s, f"end_s ({self.end_s}) must be after start_s ({self.start_s})")
        for f in fields(self):
            test, wording = _RULES.get(f.name, (None, ""))
            x = getattr(self, f.name)
            try:
                ok = test is None or bool(test(x))
            except TypeError:
                ok = False
            _check(ok, f"{type(self).__name__}: {f.name} must be {wording}, got {x!r}")
        self._validate()

    def _validate(self) -> None:
        """Checks across fields, per kind."""

    def active(self, t_s: float) -> bool:
        return self.start_s - _EPS_S <= t_s < self.end_s - _EPS_S


@dataclass(frozen=True)
class DropRandom(FaultSpec):
    """Each targeted frame is lost with probability ``rate``."""
    rate: float = 0.0


@dataclass(frozen=True)
class DropBurst(FaultSpec):
    """Every ``every_s`` from ``start_s``, all targeted frames for ``length_s``, or the first ``count``, are lost."""
    every_s: float = 1.0
    length_s: float = 0.0
    count: int = 0

    def _validate(self):
        _check((self.length_s > 0) != (self.count > 0), "DropBurst: give exactly one of length_s > 0 or count > 0")
        _check(self.length_s <= self.every_s, f"DropBurst: length_s ({self.length_s}) must be <= every_s")


@dataclass(frozen=True)
class Delay(FaultSpec):
    """Targeted frames are held back ``delay_s`` and released, unchanged and in order, on a later call."""
    delay_s: float = 0.0


@dataclass(frozen=True)
class Reorder(FaultSpec):
    """With ``probability`` a targeted frame is held and sent after the next frame (adjacent swap)."""
    probability: float = 0.0


@dataclass(frozen=True)
class CorruptCrc(FaultSpec):
    """With ``rate`` one bit of byte ``byte`` is flipped (bit ``bit``, or a random one): E2E fails."""
    rate: float = 0.0
    byte: int = 0
    bit: int | None = None


@dataclass(frozen=True)
class FreezeCounter(FaultSpec):
    """The alive counter stays at its value when the fault became active; the CRC is recomputed."""


@dataclass(frozen=True)
class SkipCounter(FaultSpec):
    """With ``rate`` the alive counter jumps ``jump`` extra steps (and stays shifted until the
    window ends, then jumps back to the sender's own count); the CRC is recomputed."""
    jump: int = 1
    rate: float = 1.0


@dataclass(frozen=True)
class StuckSensor(FaultSpec):
    """The corner reports a stuck body and/or wheel value, re-encoded with valid E2E.

    Values are in the unit of the corner's frame (m/s for velocity sensors, m/s^2 for
    accelerometers). A value left ``None`` stays live; with both ``None`` both stay at their
    values of the first frame the fault saw."""
    body: float | None = None
    wheel: float | None = None

    def _validate(self):
        _check(self.corner is not None, "StuckSensor needs a corner (0..3)")


@dataclass(frozen=True)
class SensorSilent(FaultSpec):
    """The corner's sensor stops sending."""

    def _validate(self):
        _check(self.corner is not None, "SensorSilent needs a corner (0..3)")


@dataclass(frozen=True)
class CommandLost(FaultSpec):
    """DMP_Command is lost with probability ``rate`` on its way to the damper driver (rx)."""
    rate: float = 0.0

    def _validate(self):
        _check(self.direction != "tx", "CommandLost acts on the rx side (bus -> driver)")
        object.__setattr__(self, "direction", "rx")


@dataclass(frozen=True)
class Babbler(FaultSpec):
    """``rate_per_cycle`` extra frames (ID ``frame_id``, random payload of ``dlc`` bytes) per cycle, on tx.

    A fractional rate is spread evenly: 0.25 is one frame every fourth cycle."""
    rate_per_cycle: float = 1.0
    frame_id: int = 0x000
    dlc: int = 8

    def _validate(self):
        _check(self.direction != "rx", "Babbler injects on the tx side only")


@dataclass(frozen=True)
class ErrorFrames(FaultSpec):
    """``rate_per_cycle`` error frames per cycle, on tx (fractional rates spread evenly)."""
    rate_per_cycle: float = 1.0

    def _validate(self):
        _check(self.direction != "rx", "ErrorFrames injects on the tx side only")


@dataclass
class InjectorCounters:
    """What the injector did, frame by frame."""

    seen: int = 0  # frames handed in (not counting injected ones)
    dropped: int = 0  # DropRandom, DropBurst
    delayed: int = 0
    released: int = 0  # delayed frames let go
    reordered: int = 0  # swaps done
    corrupted: int = 0
    counter_frozen: int = 0
    counter_skipped: int = 0
    stuck: int = 0
    silenced: int = 0
    commands_lost: int = 0
    injected: int = 0  # babbler frames
    error_frames: int = 0

    def as_dict(self) -> dict[str, int]:
        return {f.name: getattr(self, f.name) for f in fields(self)}

    def summary(self) -> str:
        return ", ".join(f"{k}={v}" for k, v in self.as_dict().items() if v)


def _copy(msg: can.Message, data) -> can.Message:
    return can.Message(timestamp=msg.timestamp, arbitration_id=msg.arbitration_id,
                       is_extended_id=msg.is_extended_id, data=bytes(data), dlc=len(data),
                       channel=msg.channel, is_rx=msg.is_rx, is_remote_frame=msg.is_remote_frame,
                       is_error_frame=msg.is_error_frame, is_fd=msg.is_fd)


class _Stage:
    __slots__ = ("spec", "rng", "state", "names")

    def __init__(self, spec: FaultSpec, rng: random.Random, names: frozenset[str] | None):
        self.spec, self.rng, self.state, self.names = spec, rng, {}, names


class FaultInjector:
    """Applies fault specs, in order, to frames passing either way (pure; time passed in)."""

    def __init__(self, faults=(), seed: int = 0, matrix: Matrix | None = None) -> None:
        self.matrix = matrix or default_matrix()
        self.seed = seed
        self.faults = tuple(faults)
        self.counters = InjectorCounters()
        self.cycle = -1  # last index given to on_cycle
        self._name_of = {m.frame_id: m.name for m in self.matrix.db.messages}
        known = set(self._name_of.values())
        self._stages: list[_Stage] = []
        for i, f in enumerate(self.faults):
            _check(isinstance(f, FaultSpec), f"fault {i} is not a fault spec: {f!r}")
            bad = [n for n in f.frames if n not in known]
            _check(not bad, f"fault {i} ({type(f).__name__}): unknown frame name(s) {', '.join(bad)}")
            names = set(f.frames) if f.frames else None
            if f.corner is not None:
                mine = {f"SNS_{CORNERS[f.corner]}_Velocity", f"SNS_{CORNERS[f.corner]}_Accel"}
                names = mine if names is None else names & mine
            if isinstance(f, CommandLost):
                names = {"DMP_Command"} if names is None else names & {"DMP_Command"}
            rng = random.Random(f"{seed}/{i}/{f.seed}")
            self._stages.append(_Stage(f, rng, None if names is None else frozenset(names)))
        self._queue: list[tuple[float, int, str, int, can.Message]] = []  # (due, order, dir, stage, msg)
        self._order = 0
        self._new_cycle = True
        self._last_tx_t: float | None = None

    # -- hooks ----------------------------------------------------------------------------------
    def on_cycle(self, k: int) -> None:
        """Start of control cycle ``k``: the next tx call gets this cycle's injected frames."""
        self.cycle = k
        self._new_cycle = True

    def filter(self, msgs, t_s: float, rx: bool = False) -> list[can.Message]:
        """Frames ``msgs`` passing at time ``t_s`` (``rx``: bus -> plant), after the faults.

        Delayed frames now due come first. On tx, a call at a new time (or the first after
        ``on_cycle``) starts a cycle: babbler and error frames are added then."""
        direction = "rx" if rx else "tx"
        msgs = list(msgs)
        self.counters.seen += len(msgs)
        new_cycle = False
        if not rx and (self._new_cycle or self._last_tx_t is None or abs(t_s - self._last_tx_t) > _EPS_S):
            new_cycle, self._new_cycle, self._last_tx_t = True, False, t_s
        out = self._release(t_s, direction)
        out += self._run(msgs, t_s, direction, 0, new_cycle)
        return out

    def flush(self, t_s: float, rx: bool | None = None) -> list[can.Message]:
        """Delayed frames due at ``t_s`` (one direction, or both when ``rx`` is None)."""
        out = []
        for d in (("tx", "rx") if rx is None else ("rx" if rx else "tx",)):
            out += self._release(t_s, d)
        return out

    @property
    def pending(self) -> int:
        """Frames held in the delay queue."""
        return len(self._queue)

    # -- core -----------------------------------------------------------------------------------
    def _release(self, t_s: float, direction: str) -> list[can.Message]:
        due = [q for q in self._queue if q[2] == direction and q[0] <= t_s + _EPS_S]
        if not due:
            return []
        self._queue = [q for q in self._queue if not (q[2] == direction and q[0] <= t_s + _EPS_S)]
        out = []
        for _, _, _, stage, msg in sorted(due, key=lambda q: (q[0], q[1])):
            self.counters.released += 1
            out += self._run([msg], t_s, direction, stage + 1, False)
        return out

    def _targets(self, st: _Stage, msg: can.Message, direction: str) -> bool:
        if st.spec.direction not in ("any", direction):
            return False
        if st.names is None:
            return True
        if msg.is_error_frame or msg.is_remote_frame or msg.is_extended_id:
            return False
        return self._name_of.get(msg.arbitration_id) in st.names

    def _run(self, msgs, t_s, direction, first, new_cycle) -> list[can.Message]:
        for i in range(first, len(self._stages)):
            st = self._stages[i]
            if not st.spec.active(t_s):
                continue
            kind = type(st.spec)
            if kind in (Babbler, ErrorFrames):
                if direction == "tx" and new_cycle:
                    msgs = self._inject(st, t_s) + msgs
                continue
            if kind is Reorder:
                msgs = self._reorder(st, msgs, direction)
                continue
            out = []
            for m in msgs:
                if not self._targets(st, m, direction):
                    out.append(m)
                elif kind is Delay:
                    if st.spec.delay_s <= _EPS_S:
                        out.append(m)
                    else:
                        self._queue.append((t_s + st.spec.delay_s, self._order, direction, i, m))
                        self._order += 1
                        self.counters.delayed += 1
                else:
                    m = _FRAME_FAULTS[kind](self, st, m, t_s)
                    if m is not None:
                        out.append(m)
            msgs = out
        return msgs

    def _inject(self, st: _Stage, t_s: float) -> list[can.Message]:
        acc = st.state.get("acc", 0.0) + st.spec.rate_per_cycle
        n = int(acc + 1e-9)
        st.state["acc"] = acc - n
        if isinstance(st.spec, ErrorFrames):
            self.counters.error_frames += n
            return [can.Message(timestamp=t_s, is_error_frame=True, arbitration_id=0, dlc=0, data=b"")
                    for _ in range(n)]
        self.counters.injected += n
        return [can.Message(timestamp=t_s, arbitration_id=st.spec.frame_id, is_extended_id=False,
                            data=st.rng.randbytes(st.spec.dlc)) for _ in range(n)]

    def _reorder(self, st: _Stage, msgs, direction) -> list[can.Message]:
        out = []
        for m in msgs:
            held = st.state.get(direction)
            if held is not None:
                out += [m, held]
                st.state[direction] = None
                self.counters.reordered += 1
            elif self._targets(st, m, direction) and st.rng.random() < st.spec.probability:
                st.state[direction] = m
            else:
                out.append(m)
        return out

    # -- per-frame faults: return the frame to pass on, or None when it is lost -------------------
    def _drop_random(self, st, m, t_s):
        if st.rng.random() < st.spec.rate:
            self.counters.dropped += 1
            return None
        return m

    def _drop_burst(self, st, m, t_s):
        f = st.spec
        since = t_s - f.start_s + _EPS_S
        if f.length_s > 0:
            lost = since % f.every_s < f.length_s
        else:
            burst = math.floor(since / f.every_s)
            if st.state.get("burst") != burst:
                st.state.update(burst=burst, n=0)
            lost = st.state["n"] < f.count
            st.state["n"] += lost
        if lost:
            self.counters.dropped += 1
            return None
        return m

    def _corrupt(self, st, m, t_s):
        if not m.data or st.rng.random() >= st.spec.rate:
            return m
        data = bytearray(m.data)
        bit = st.spec.bit if st.spec.bit is not None else st.rng.randrange(8)
        data[min(st.spec.byte, len(data) - 1)] ^= 1 << bit
        self.counters.corrupted += 1
        return _copy(m, data)

    def _protected(self, m):
        """(name, data ID) of a frame of the matrix with a valid CRC, else None."""
        name = self._name_of.get(m.arbitration_id)
        if name is None or m.is_error_frame or m.is_extended_id:
            return None
        data_id = self.matrix.data_id(name)
        return (name, data_id) if e2e.crc_ok(m.data, data_id) else None

    def _freeze(self, st, m, t_s):
        p = self._protected(m)
        if p is None:
            return m
        frozen = st.state.setdefault(m.arbitration_id, e2e.counter_of(m.data))
        if frozen == e2e.counter_of(m.data):
            return m  # the first frame of the freeze goes out as it is
        data = bytearray(m.data)
        e2e.protect(data, p[1], frozen)
        self.counters.counter_frozen += 1
        return _copy(m, data)

    def _skip(self, st, m, t_s):
        p = self._protected(m)
        if p is None:
            return m
        shift = st.state.get(m.arbitration_id, 0)
        hit = st.rng.random() < st.spec.rate
        if hit:
            shift += st.spec.jump
            st.state[m.arbitration_id] = shift
            self.counters.counter_skipped += 1
        if shift == 0:
            return m
        data = bytearray(m.data)
        e2e.protect(data, p[1], e2e.counter_of(m.data) + shift)
        return _copy(m, data)

    def _stuck(self, st, m, t_s):
        d = self.matrix.decode_message(m)
        if d.status is not FrameStatus.OK or not isinstance(d.value, (CornerVelocity, CornerAccel)):
            return m
        v = d.value
        fb, fw = ("body_velocity_mps", "wheel_velocity_mps") if isinstance(v, CornerVelocity) \
            else ("body_accel_mps2", "wheel_accel_mps2")
        body, wheel = st.spec.body, st.spec.wheel
        if body is None and wheel is None:
            body, wheel = st.state.setdefault(m.arbitration_id, (getattr(v, fb), getattr(v, fw)))
        stuck = replace(v, **{fb: getattr(v, fb) if body is None else body,
                              fw: getattr(v, fw) if wheel is None else wheel})
        out = self.matrix.message_for(stuck, d.counter, timestamp=m.timestamp)
        out.channel = m.channel
        self.counters.stuck += 1
        return out

    def _silent(self, st, m, t_s):
        self.counters.silenced += 1
        return None

    def _command_lost(self, st, m, t_s):
        if st.rng.random() < st.spec.rate:
            self.counters.commands_lost += 1
            return None
        return m


_FRAME_FAULTS = {DropRandom: FaultInjector._drop_random, DropBurst: FaultInjector._drop_burst,
                 CorruptCrc: FaultInjector._corrupt, FreezeCounter: FaultInjector._freeze,
                 SkipCounter: FaultInjector._skip, StuckSensor: FaultInjector._stuck,
                 SensorSilent: FaultInjector._silent, CommandLost: FaultInjector._command_lost}

# -- the CLI form: "kind:key=value,key=value" -------------------------------------------------------

_COMMON = {"start": "start_s", "end": "end_s", "frames": "frames", "corner": "corner", "dir": "direction",
           "seed": "seed"}
_KINDS = {
    "drop": (DropRandom, {"rate": "rate"}),
    "burst": (DropBurst, {"every": "every_s", "length": "length_s", "count": "count"}),
    "delay": (Delay, {"s": "delay_s"}),
    "reorder": (Reorder, {"p": "probability"}),
    "crc": (CorruptCrc, {"rate": "rate", "byte": "byte", "bit": "bit"}),
    "freeze": (FreezeCounter, {}),
    "skip": (SkipCounter, {"jump": "jump", "rate": "rate"}),
    "stuck": (StuckSensor, {"body": "body", "wheel": "wheel"}),
    "silent": (SensorSilent, {}),
    "cmdlost": (CommandLost, {"rate": "rate"}),
    "babble": (Babbler, {"rate": "rate_per_cycle", "id": "frame_id", "dlc": "dlc"}),
    "errors": (ErrorFrames, {"rate": "rate_per_cycle"}),
}
_INTS = {"corner", "seed", "count", "byte", "bit", "jump", "frame_id", "dlc"}


def _value(field: str, text: str, where: str):
    try:
        if field == "frames":
            return tuple(n for n in text.split("+") if n)
        if field == "direction":
            return text
        if field in _INTS:
            return int(text, 0)
        x = float(text)
    except ValueError:
        raise ValueError(f"{where}: {text!r} is not a valid value") from None
    _check(math.isfinite(x) or field == "end_s", f"{where}: {text!r} is not a finite number")
    return x


def parse_fault(text: str) -> FaultSpec:
    """A fault spec from its CLI form, e.g. ``"drop:rate=0.1"``, ``"silent:corner=1,start=2.0"``.

    Keys of every kind: start, end (s), frames (names joined by '+'), corner, dir (tx/rx), seed.
    Raises ``ValueError`` naming the problem."""
    kind, _, args = str(text).strip().partition(":")
    kind = kind.strip().lower()
    _check(kind in _KINDS, f"fault {text!r}: unknown kind {kind!r} (one of {', '.join(_KINDS)})")
    cls, keys = _KINDS[kind]
    kw = {}
    for item in (a.strip() for a in args.split(",")):
        if not item:
            continue
        key, eq, val = item.partition("=")
        key = key.strip().lower()
        _check(bool(eq) and val.strip() != "", f"fault {text!r}: {item!r} is not key=value")
        field = keys.get(key) or _COMMON.get(key)
        _check(field is not None, f"fault {text!r}: unknown key {key!r} for {kind} "
                                  f"(keys: {', '.join(list(keys) + list(_COMMON))})")
        _check(field not in kw, f"fault {text!r}: key {key!r} given twice")
        kw[field] = _value(field, val.strip(), f"fault {text!r}, {key}")
    try:
        return cls(**kw)
    except ValueError as exc:
        raise ValueError(f"fault {text!r}: {exc}") from None


def parse_faults(texts) -> list[FaultSpec]:
    return [parse_fault(t) for t in texts]


__all__ = ["Babbler", "CommandLost", "CorruptCrc", "Delay", "DropBurst", "DropRandom", "ErrorFrames",
           "FaultInjector", "FaultSpec", "FreezeCounter", "InjectorCounters", "Reorder", "SensorSilent",
           "SkipCounter", "StuckSensor", "parse_fault", "parse_faults"]
