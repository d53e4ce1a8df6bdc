"""The registry of the built-in vehicle's faces: the one module that imports every personality."""

from __future__ import annotations

from gcs_regulator.errors import InputError

from .ardupilot import ArduCopter
from .personality import Personality
from .px4 import PX4

PERSONALITIES = {"builtin": Personality, "ardupilot": ArduCopter, "px4": PX4}


def make_personality(name: str, vehicle, hover_param_error: float = 0.0) -> Personality:
    """The face ``name`` (builtin, ardupilot, px4) of a vehicle with parameters ``vehicle``;
    its hover-thrust parameter reads (1 + ``hover_param_error``) × the truth."""
    cls = PERSONALITIES.get(name)
    if cls is None:
        raise InputError(f"--autopilot: unknown autopilot {name!r} (choose {', '.join(PERSONALITIES)})")
    return cls(vehicle, hover_param_error)
