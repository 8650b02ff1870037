"""Shared pytest fixtures."""

from __future__ import annotations

import os

import pytest


@pytest.fixture(scope="session")
def vcan_channel() -> str:
    """Name of an up SocketCAN vcan channel.

    ``MR_VCAN`` (set by ``scripts/with-vcan``) promises the channel: if it then
    cannot be opened the test fails. Without it, ``vcan0`` is tried and the test
    is skipped when it cannot be opened.
    """
    promised = os.environ.get("MR_VCAN")
    channel = promised or "vcan0"
    try:
        import can

        bus = can.Bus(interface="socketcan", channel=channel)
    except Exception as exc:  # python-can raises OSError, CanError, ImportError...
        if promised:
            pytest.fail(f"MR_VCAN={promised} promises a vcan channel, but opening it failed: {exc}")
        pytest.skip(f"no SocketCAN {channel} ({type(exc).__name__}: {exc}); run via scripts/with-vcan")
    bus.shutdown()
    return channel
