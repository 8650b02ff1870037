"""firmware_py: the semi-active suspension ECU (modified skyhook over CAN)."""

__version__ = "0.1.0"
