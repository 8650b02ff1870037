"""Diagnostics over UDS (ISO 14229-1) on ISO-TP (ISO 15765-2): the server beside the ECU core,
the DID / DTC / routine definitions as data, the fault memory and its state files, security
access, calibration, and the tester's functions (``mr-ecu diag``). See docs/diagnostics.md."""

from .server import DiagServer

__all__ = ["DiagServer"]
