"""The flight's protections, set before arming: the stack's own failsafes for ``--on-loss`` (set
with ``--set-params`` or on the built-in vehicle, read back; docs/safety.md) and the fence the
guards keep the vehicle in (the stack's own fence set around it with ``--set-params``)."""

from __future__ import annotations

import json

import numpy as np

from ..link.failsafes import fence_box
from .guards import Fence


def configure_failsafes(f) -> bool:
    """The stack's own failsafes for ``--on-loss`` (set with ``--set-params`` or on the
    built-in vehicle fly starts, read back; docs/safety.md); False when they would leave the
    vehicle flying with no ground station and ``--accept-unsafe-failsafe`` is not given."""
    o = f.opts
    fs = f.profile.configure_failsafes(f.link, o.on_loss, o.set_params or o.sim, f.say)
    fs["policy"] = o.on_loss
    fs["accepted_unsafe"] = bool(fs["unsafe"] and o.accept_unsafe_failsafe)
    f.failsafe = fs
    f.log.metadata("failsafe", {k: json.dumps(v) for k, v in fs.items()})
    if fs["unsafe"] is None:
        listed = ", ".join(f"{k} {v:g}" for k, v in fs["parameters"].items())
        f.say(f"fly: failsafes for --on-loss {o.on_loss}: {listed}")
        return True
    if o.accept_unsafe_failsafe:
        f.event("warning", f"{f.profile.name} {fs['unsafe']}; flown because of --accept-unsafe-failsafe")
        return True
    f.event(
        "refused",
        f"{f.profile.name} {fs['unsafe']}: not arming (--set-params sets the failsafes for --on-loss "
        f"{o.on_loss}; --accept-unsafe-failsafe flies anyway)",
    )
    f.refusal = f"refused: unsafe failsafe ({fs['unsafe']})"
    return False


def fence_for(f, x0) -> Fence:
    """The box the guards keep the vehicle in: the mission's path, its start and home, grown
    by ``--fence-margin-m``; with ``--set-params`` the stack's own fence is set around it."""
    pts = [s.position(np.linspace(s.t_start_s, s.t_end_s, 60)) for s in f.mission.segments()]
    pts.append(np.array([[x0[0], x0[2], x0[4]], [0.0, 0.0, 0.0]]))
    fence = Fence.around(np.vstack(pts), f.opts.fence_margin_m, f.mission.min_clearance_m)
    if f.opts.set_params:
        settings = f.profile.fence_settings(f.opts.on_loss, *fence_box(fence.lo_m, fence.hi_m))
        f.failsafe["parameters"].update(f.profile.apply_settings(f.link, settings, True, f.say))
        if settings:
            listed = ", ".join(f"{st.name} {f.failsafe['parameters'][st.name]:g}" for st in settings)
            f.say(f"fly: the {f.profile.name} fence: {listed}")
            f.log.metadata("failsafe", {k: json.dumps(v) for k, v in f.failsafe.items()})
    box = {"lo_m": json.dumps(fence.lo_m), "hi_m": json.dumps(fence.hi_m), "floor_m": repr(fence.floor_m)}
    f.log.metadata("fence", box)
    return fence
