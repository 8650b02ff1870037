"""sim_plant: the 7-DOF full vehicle with modified Bouc-Wen MR dampers, and its CAN node.

    from sim_plant import Plant, VehicleParams, DamperParams, DriverParams, simulate, roads

The model, parameters and integrator do not depend on the firmware; the offline runner
(:func:`simulate`, :func:`simulate_batch`, :func:`frequency_sweep`) builds controllers from
``firmware_py.laws``. Every name is imported on first use, so that ``mr-sim`` can say plainly
when the ``sim`` extra (numpy, scipy, numba, matplotlib) is not installed.
"""

import importlib

__all__ = [
    "Plant",
    "Sensors",
    "Trace",
    "VehicleParams",
    "DamperParams",
    "DriverParams",
    "ParamSet",
    "ParamError",
    "load_params",
    "roads",
    "simulate",
    "simulate_batch",
    "frequency_sweep",
]

_LAZY = {
    "simulate": "offline.runner",
    "simulate_batch": "offline.runner",
    "frequency_sweep": "offline.sweep",
    "Plant": "physics.plant",
    "Sensors": "physics.plant",
    "Trace": "physics.trace",
    "VehicleParams": "physics.params",
    "DamperParams": "physics.params",
    "DriverParams": "physics.params",
    "ParamSet": "physics.params",
    "ParamError": "physics.params",
    "load_params": "physics.params",
}


def __getattr__(name):
    if name == "roads":
        return importlib.import_module(".physics.roads", __name__)
    if name in _LAZY:
        return getattr(importlib.import_module(f".{_LAZY[name]}", __name__), name)
    raise AttributeError(f"module 'sim_plant' has no attribute {name!r}")
