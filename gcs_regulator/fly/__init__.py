"""``gcs-regulator fly``: the regulator loop over MAVLink, with every byte logged to MCAP.

:mod:`.session` (connect, profile, arm, close), :mod:`.gate` (the pre-flight check),
:mod:`.linkplan` (the link's budget and neighbours), :mod:`.phases` (the phase machine),
:mod:`.loop` (one tick: drain, estimate, control, send, log), :mod:`.simproc` (the built-in
vehicle as a child process).
"""

from .session import FlightSummary, FlyOptions, fly
from .simproc import stop_process

__all__ = ["FlightSummary", "FlyOptions", "fly", "stop_process"]
