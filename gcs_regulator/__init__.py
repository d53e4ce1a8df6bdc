"""gcs_regulator: output linear regulation with a hybrid Bézier exosystem, over MAVLink.

The Python API (:mod:`gcs_regulator.api`) is exported here and imported on first use, so that
``import gcs_regulator`` (and the CLI's start) stays light::

    import gcs_regulator as gr
    report = gr.check_mission(gr.load_mission("missions/short_hop.toml"))
"""

from __future__ import annotations

__all__ = [
    "load_mission",
    "load_vehicle",
    "design_for",
    "check_mission",
    "confirm_nonlinear",
    "simulate_mission",
    "plan_mission",
    "identify_vehicle",
    "read_log",
    "sweep_mission",
    "example_mission",
    "example_names",
    "fly_mission",
    "Vehicle",
]


def __getattr__(name: str):
    if name == "__version__":
        from .log.provenance import version

        return version()
    if name == "Vehicle":
        from .theory.vehicle import Vehicle

        return Vehicle
    if name in __all__:
        from . import api

        return getattr(api, name)
    raise AttributeError(f"module 'gcs_regulator' has no attribute {name!r}")


def __dir__():
    return sorted(list(globals()) + __all__)
