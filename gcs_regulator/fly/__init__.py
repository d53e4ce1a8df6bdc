"""``gcs-regulator fly``: the regulator loop over MAVLink, with every byte logged to MCAP.

:mod:`.session` (the flight as a script of its phases), :mod:`.opening` (log, link, the
built-in vehicle), :mod:`.connect` (heartbeat to gate, arming), :mod:`.protections`
(failsafes, fence), :mod:`.gate` (the pre-flight check), :mod:`.linkplan` (the link's budget
and neighbours), :mod:`.phases` (the phase machine), :mod:`.loop` (one tick: drain, estimate,
control, send, log), :mod:`.handover` (every way out), :mod:`.summary`, :mod:`.simproc` (the
built-in vehicle as a child process).  The names below are imported on first use, so that
``gcs_regulator.fly.options`` (the CLI's defaults) stays light.
"""

__all__ = ["FlightSummary", "FlyOptions", "fly", "stop_process"]

_WHERE = {"FlightSummary": "summary", "FlyOptions": "options", "fly": "session", "stop_process": "simproc"}


def __getattr__(name: str):
    if name in _WHERE:
        import importlib

        return getattr(importlib.import_module(f".{_WHERE[name]}", __name__), name)
    raise AttributeError(f"module 'gcs_regulator.fly' has no attribute {name!r}")


def __dir__():
    return sorted(list(globals()) + __all__)
