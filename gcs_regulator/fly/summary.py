"""What ``fly`` prints and logs at the end of a flight (``--json``: its keys)."""

from __future__ import annotations

import math
from dataclasses import asdict, dataclass, field

from ..verdict.check_report import finite_or_none
from ..verdict.metrics import TickArrays, flight_metrics


@dataclass
class FlightSummary:
    """What ``fly`` prints at the end (``--json``: these keys); the metrics are
    :class:`~gcs_regulator.verdict.metrics.FlightMetrics`, shared with ``replay``."""

    completed: bool
    reason: str
    waypoint_errors_m: list
    max_error_after_dwell_m: float
    rms_error_after_dwell_m: float
    loop_rate_hz: float
    deadline_misses: int
    telemetry_gaps: int
    ticks: int
    latency_p50_ms: float
    latency_p99_ms: float
    jitter_ms: float
    arrival_s: float
    log: str
    autopilot: str
    check_feasible: bool
    dwell_exact_s: list = field(default_factory=list)
    dwell_robust_s: list = field(default_factory=list)  # the check's verdict times (null: never settles)
    #: per segment, the largest error after its verdict time up to its waypoint (null: none measured)
    error_after_each_dwell_m: list = field(default_factory=list)
    max_error_after_each_dwell_m: float | None = None
    refused: bool = False
    log_error: str | None = None  # why the flight log is incomplete; None when whole
    disturbance_model: bool = True
    d_hat_final_m_s2: list = field(default_factory=list)  # the disturbance estimate at the end (NWU, m/s²)
    setpoints: str = "attitude"
    clipped_ticks: int = 0  # ticks whose setpoint was clipped to the tilt limit or the thrust range
    started_on_ground: bool = False
    takeoff_s: float | None = None  # arming → a steady hover (s of vehicle time); None for an air start
    lead_in_s: float | None = (
        None  # the lead-in from the measured hover to the first waypoint (s); None without one
    )
    foreign_datagrams: int = (
        0  # datagrams from other addresses than the vehicle's, ignored (udpin: the link is locked)
    )
    foreign_peers: int = 0
    live_url: str | None = None  # fly --live: the Foxglove WebSocket the flight was served on
    live_error: str | None = None  # why the live view stopped early (the flight and its log went on)
    loop_delay_s: float = (
        0.0  # the loop delay the regulator predicted over (0: no prediction, the paper's loop)
    )
    #: the stack's failsafe configuration flown: policy, each parameter as read back, why unsafe
    failsafe: dict | None = None
    #: the mode commanded on the way out and whether a HEARTBEAT confirmed it (None: none needed)
    exit_action: dict | None = None
    #: the guard that ended the flight (estimator, tracking error, fence, disturbance box,
    #: telemetry, mode), or None
    aborted: str | None = None
    #: GCS heartbeats held back because the control loop had stopped ticking (handover.Watchdog)
    heartbeats_withheld: int = 0
    #: wall seconds the disturbance estimate spent outside the certified box (constant box +
    #: gusts) in the mission and hover: the verdict was not for such a disturbance
    disturbance_outside_box_s: float = 0.0
    #: the link budget (link.budget): what the link carries (bit/s on its binding constraint;
    #: None: not limited), what the loop needs at the rate planned, and that rate (Hz);
    #: ``loop_rate_hz`` stays the rate measured
    link_capacity_bps: float | None = None
    link_needed_bps: float | None = None
    loop_rate_planned_hz: float | None = None
    link: str | None = None
    sysid: int = 255
    #: the vehicle's replies addressed to another station, or answering nothing we asked: ignored
    stray_replies: int = 0
    #: times the loop's telemetry streams were asked again after slowing (another station reset them)
    stream_reasserts: int = 0
    #: what showed another ground station with our system id (None: none heard)
    sysid_clash: str | None = None
    #: the vehicle clock's rate against the wall clock (1 on a real vehicle; a simulator's time factor)
    vehicle_clock_x: float = 1.0
    #: today's air measured in the survey hover (identify.air.Air's keys; None: not measured,
    #: why in ``floors_note``) and the floors the flight's last check judged with
    floors_measured: dict | None = None
    floors_used: dict | None = None
    floors_note: str | None = None

    def to_json(self) -> dict:
        d = asdict(self)
        for k, v in d.items():
            if isinstance(v, float) and not math.isfinite(v):
                d[k] = None
        return d


def flight_summary(f, reason: str, refused: bool = False) -> FlightSummary:
    tau1 = f.check.segments[0].dwell_time_exact_s if f.check else 0.0
    m = flight_metrics(
        TickArrays.from_columns(f.cols),
        f.exo.t_jumps_s,
        tau1,
        f.mission.permissible_error_m,
        f.opts.rate_hz,
        [s.verdict_dwell_s for s in f.check.segments] if f.check else (),
    )
    return FlightSummary(
        completed=reason == "completed",
        reason=reason,
        **asdict(m),
        log=f.log.path if f.log else "",
        autopilot=f.profile.name if f.profile else "?",
        check_feasible=bool(f.check.feasible) if f.check else False,
        dwell_exact_s=[s.dwell_time_exact_s for s in f.check.segments] if f.check else [],
        refused=refused,
        dwell_robust_s=[finite_or_none(s.verdict_dwell_s) for s in f.check.segments] if f.check else [],
        setpoints=f.opts.setpoints,
        clipped_ticks=f.clipped_ticks,
        disturbance_model=f.dm is not None and f.opts.setpoints == "attitude",
        d_hat_final_m_s2=[float(v) for v in f.d_hat],
        started_on_ground=bool(f.phases.on_ground) if f.phases else False,
        takeoff_s=f.phases.takeoff_s if f.phases else None,
        lead_in_s=f.lead_in_s,
        loop_delay_s=f.loop_delay_s,
        live_url=f.live.url if f.live else None,
        live_error=f.log.live_error if f.log else None,
        foreign_datagrams=f.link.peer_lock.foreign_datagrams if f.link else 0,
        foreign_peers=f.link.peer_lock.foreign_peers if f.link else 0,
        failsafe=f.failsafe,
        exit_action=f.exit_action,
        aborted=f.aborted,
        heartbeats_withheld=f.link.heartbeats_withheld if f.link else 0,
        disturbance_outside_box_s=f.guards.outside_box_s if f.guards else 0.0,
        vehicle_clock_x=float(f.speed),
        floors_measured=f.air.to_json() if f.air is not None else None,
        floors_used=(f.check.mission if f.check is not None else f.mission).vehicle.floors(),
        floors_note=f.air_note,
        **_link_fields(f),
    )


def _link_fields(f) -> dict:
    b = f.budget
    return dict(
        link_capacity_bps=b.capacity_bps if b else None,
        link_needed_bps=round(b.needed_bps, 1) if b else None,
        loop_rate_planned_hz=b.planned_hz if b else None,
        link=b.link.what if b else None,
        sysid=f.opts.sysid,
        stray_replies=f.link.stray_replies if f.link else 0,
        stream_reasserts=(f.stream_keeper.reasserts + f.stream_keeper.late_requests)
        if f.stream_keeper
        else 0,
        sysid_clash=f.link.sysid_clash if f.link else None,
    )
