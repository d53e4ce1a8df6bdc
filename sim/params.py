"""PARAM_SET on the built-in vehicle: range-checked, answered with PARAM_VALUE, and the
parameters that are physics applied to its model (refused values left unchanged)."""

from __future__ import annotations

import math

from gcs_regulator.errors import InputError

from gcs_regulator.link.mavlink import param_from_wire

from .wire import param_name


def param_set(core, msg) -> None:
    """Set a parameter and answer PARAM_VALUE; a value that is not finite, outside the
    parameter's range or that the physics refuse leaves it unchanged (answered, counted)."""
    if msg.target_system not in (0, core.system_id):
        return
    params = core.personality.params
    pid = param_name(msg)
    if pid not in params:
        core.statustext(f"unknown parameter {pid}")
        return
    prm = params[pid]
    bytewise = core.personality.param_bytewise
    if bytewise and msg.param_type != prm.type:  # PX4 ignores a PARAM_SET of the wrong type
        core.counters["params_rejected"] += 1
        core.statustext(f"{pid}: PARAM_SET type {msg.param_type} is not the parameter's {prm.type}")
        core.wire.param_value(params, pid, bytewise)
        return
    value = param_from_wire(msg.param_value, msg.param_type if bytewise else prm.type, bytewise)
    if not prm.readonly:
        if not (math.isfinite(value) and prm.lo <= value <= prm.hi):
            core.counters["params_rejected"] += 1
            core.statustext(f"{pid}: {value:g} refused (range {prm.lo:g} to {prm.hi:g})")
        else:
            old, prm.value = prm.value, value
            if not apply_params(core):
                prm.value = old
                apply_params(core)
                core.statustext(f"{pid}: {value:g} refused by the vehicle model")
    core.wire.param_value(params, pid, bytewise)


def apply_params(core) -> bool:
    """The physics parameters into the vehicle model; False (counted) when it refuses them."""
    p = core.personality
    changes = {
        fld: p.params[name].value * scale
        for name, (fld, scale) in p.physics_params.items()
        if name in p.params
    }
    try:
        core.physics.set_vehicle(core.vehicle.replace(**changes))
    except (ValueError, InputError):
        core.counters["bad_params"] += 1
        return False
    return True
