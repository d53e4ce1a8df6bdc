"""What ``fly`` prints and logs at the end of a flight (``--json``: its keys)."""

from __future__ import annotations

import math
from dataclasses import asdict, dataclass, field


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

    def to_json(self) -> dict:
        d = asdict(self)
        for k, v in d.items():
            if isinstance(v, float) and not math.isfinite(v):
                d[k] = None
        return d
