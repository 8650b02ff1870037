"""Calibration DIDs <-> EcuConfig. A write is checked twice: against the DID's own range (its
field's lo/hi, docs/diagnostics.md) and then by building the new :class:`EcuConfig`, whose
validation is the TOML file's (e.g. c_max_nspm > c_min_nspm). Either failing changes nothing.

The set persisted in ``calibration.json`` is ``{"version": n, "values": {name: physical}}``;
at start it is laid over the TOML configuration, through the same checks.
"""

from __future__ import annotations

import zlib
from typing import Any

from ..config import ConfigError, EcuConfig
from ..laws import LAW_NAMES
from . import definitions as D


def value_of(cfg: EcuConfig, did: D.Did) -> Any:
    """The physical value of a calibration DID in ``cfg`` (law: its code)."""
    path = did.config_path
    if path == "law":
        return LAW_NAMES.index(cfg.law)
    if path.startswith("gains."):
        return getattr(cfg.gains, path[6:])
    return getattr(cfg, path)


def values_of(cfg: EcuConfig) -> dict[str, float]:
    return {d.name: value_of(cfg, d) for d in D.CALIBRATION_DIDS}


def record_of(cfg: EcuConfig, did: D.Did) -> bytes:
    return D.encode_fields(did.fields, (value_of(cfg, did),))


def crc_of(cfg: EcuConfig) -> int:
    """CRC-32 (zlib) over the calibration records in DID order."""
    return zlib.crc32(b"".join(record_of(cfg, d) for d in D.CALIBRATION_DIDS))


def with_values(cfg: EcuConfig, values: dict[str, float]) -> EcuConfig:
    """``cfg`` with the calibration ``values`` (by DID name); ValueError/ConfigError naming the
    field when a value is outside its DID range or the configuration rules."""
    changes: dict[str, Any] = {}
    gains: dict[str, Any] = {}
    for name, v in values.items():
        did = D.DID_BY_NAME.get(name)
        if did is None or not did.config_path:
            raise ValueError(f"{name}: not a calibration value")
        f = did.fields[0]
        if isinstance(v, bool) or not isinstance(v, (int, float)) or not f.in_range(v):
            raise ValueError(f"{name}: must be in {f.lo:g}..{f.hi:g} {f.unit}".rstrip() + f", got {v!r}")
        path = did.config_path
        if path == "law":
            if int(v) != v:
                raise ValueError(f"{name}: must be a whole number, got {v!r}")
            changes["law"] = LAW_NAMES[int(v)]
        elif path.startswith("gains."):
            gains[path[6:]] = float(v)
        else:
            changes[path] = float(v)
    if gains:
        changes["gains"] = cfg.gains.replace(**gains)
    return cfg.replace(**changes)  # EcuConfig validation: ConfigError with the TOML field name


def apply_record(cfg: EcuConfig, did: D.Did, data: bytes) -> EcuConfig:
    """The configuration after writing ``data`` (the DID's record) to ``did``."""
    value = D.decode_fields(did.fields, data)[did.fields[0].name]
    return with_values(cfg, {did.name: value})


__all__ = ["ConfigError", "apply_record", "crc_of", "record_of", "value_of", "values_of", "with_values"]
