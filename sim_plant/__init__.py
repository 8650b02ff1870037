"""sim_plant: the 7-DOF full vehicle with modified Bouc-Wen MR dampers, and its CAN node.

    from sim_plant import Plant, VehicleParams, DamperParams, DriverParams, simulate, roads

The model, parameters and integrator do not depend on the firmware; the offline runner
(:func:`simulate`, :func:`simulate_batch`, :func:`frequency_sweep`) builds controllers from
``firmware_py.laws`` and is imported on first use.
"""

from . import roads
from .params import DamperParams, DriverParams, ParamError, ParamSet, VehicleParams, load_params
from .plant import Plant, Sensors
from .trace import Trace

__all__ = ["Plant", "Sensors", "Trace", "VehicleParams", "DamperParams", "DriverParams", "ParamSet",
           "ParamError", "load_params", "roads", "simulate", "simulate_batch", "frequency_sweep"]

_LAZY = {"simulate": "runner", "simulate_batch": "runner", "frequency_sweep": "sweep"}


def __getattr__(name):
    if name in _LAZY:
        import importlib

        return getattr(importlib.import_module(f".{_LAZY[name]}", __name__), name)
    raise AttributeError(f"module 'sim_plant' has no attribute {name!r}")
