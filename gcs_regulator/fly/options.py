"""How to fly: the flags of ``gcs-regulator fly`` as one dataclass (:class:`FlyOptions`)."""

from __future__ import annotations

from dataclasses import dataclass

from ..verdict.question import DEFAULT_CONFIDENCE, SURVEY_S


#: fly's own MAVLink system id by default: not 255, which QGroundControl, MAVProxy and Mission
#: Planner all use, so that fly beside any of them is a second station, not a clash (with
#: --set-params, ArduCopter's MAV_GCS_SYSID is set to it; PX4 accepts any)
DEFAULT_SYSID = 250


@dataclass
class FlyOptions:
    """How to fly (the flags of ``gcs-regulator fly``); times in s of vehicle time unless named."""

    connect: str | None = None
    sim: bool = False
    autopilot: str | None = None
    rate_hz: float = 50.0
    log_path: str | None = None
    force: bool = False
    land: bool = False
    signing_key: bytes | None = None
    signing_key_path: str | None = None
    set_params: bool = False
    hover_s: float = 5.0
    #: the take-off's hover before the mission (s after the climb): the disturbance estimate
    #: converges in it, which the verdict counts on (verdict.question.SURVEY_S)
    survey_s: float = SURVEY_S
    #: the answer the pre-flight gate judges by: "probable" (at ``confidence``) or "worst-case"
    gate: str = "probable"
    confidence: float = DEFAULT_CONFIDENCE
    telemetry_timeout_s: float = 0.3
    max_error_m: float | None = None  # --abort-error-m; None: the larger of 1 m and 20 ε_s
    on_loss: str = (
        "land"  # the safe mode every way out ends in, and the stack's own failsafes (docs/safety.md)
    )
    accept_unsafe_failsafe: bool = False  # fly a stack whose failsafes would leave it flying with no GCS
    fence_margin_m: float = 3.0  # the fence box: the mission's bounding box grown by this much
    sim_speed: float = 1.0
    sim_loss: float = 0.0
    sim_delay_ms: float = 0.0
    sim_extra: tuple = ()
    heartbeat_timeout_s: float = 15.0
    quiet: bool = False
    plan: bool = False
    lead_in: bool = False
    disturbance_model: bool = True  # u = u0 − K x + L w + L_d d̂ with the online estimate (docs/theory.md §7)
    setpoints: str = "attitude"  # "attitude": the regulator; "position": the autopilot's own position control fed p, v, a (the baseline)
    identify: bool = False  # fly the identification manoeuvre (identify.excitation) in hover at the first waypoint instead of the mission
    sim_start: str = "ground"  # with --sim: "ground" (at home, as a real flight) or "air" (the mission's start state: reproduction runs)
    live: tuple[str, int] | None = (
        None  # (host, port): serve the flight live to Foxglove (log.live); port 0 = a free one
    )
    max_home_distance_m: float = (
        100.0  # a geodetic mission whose home is farther from the vehicle's is refused
    )
    loop_delay_ms: float | None = (
        None  # the loop delay predicted over (predictor); None: the vehicle's loop_delay_s
    )
    #: the vehicle file flown with (--vehicle); None: nothing identified, so the check assumes the
    #: stack's unidentified floors and gusts (vehicle.UNIDENTIFIED)
    vehicle_file: str | None = None
    #: --link-bps: a capacity both directions share (a radio's air rate); None: the link's own
    link_bps: float | None = None
    sysid: int = DEFAULT_SYSID  # this ground station's MAVLink system id
    #: the command that flew it, for the log's ``run`` metadata (None: called from Python)
    command: str | None = None
