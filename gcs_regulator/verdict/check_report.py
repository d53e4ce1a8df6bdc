"""What the pre-flight check answers: the verdict of each segment (:class:`SegmentCheck`) and of
the mission (:class:`CheckReport`, with its JSON form), as :func:`~gcs_regulator.verdict.check.run_check`
returns them.  Pure: no I/O."""

from __future__ import annotations

from dataclasses import dataclass, field

import numpy as np

from ..mission.core import Mission
from ..theory.design import Design
from ..theory.vehicle import VECTOR_FIELDS
from .flown import LoopAsFlown


@dataclass(frozen=True)
class SegmentCheck:
    index: int
    t_start_s: float
    t_end_s: float
    control_points_m: np.ndarray
    w0: np.ndarray
    initial_error_norm: float  # ‖C ε0‖ (m)
    initial_state_error_norm: float  # ‖ε0‖
    dwell_time_paper_s: float  # eq. (37), α of the design
    dwell_time_paper_alpha1_s: float  # eq. (37), α = 1 (the paper's Table 1)
    dwell_time_bound_s: float
    dwell_time_exact_s: float
    dwell_time_robust_s: float  # the largest exact dwell time over the disturbance box's vertices
    dwell_time_robust_bound_s: float  # the largest modal bound over the vertices: rigorous for the whole box
    available_s: float
    peak_error_m: float
    peak_tilt_rad: float
    peak_input: float  # max rotor speed (rad/s, rotor plant) or thrust (N, attitude plant)
    min_input: float
    warnings: tuple[str, ...]
    min_height_m: float = float(
        "inf"
    )  # the planned path's lowest height above the ground (exact, Bézier minimum)
    min_height_t_s: float = 0.0
    min_height_flown_m: float = float(
        "inf"
    )  # the predicted flown path's (linear closed loop from the start state)
    min_height_flown_t_s: float = 0.0
    min_clearance_m: float = 0.0
    #: the predicted response beyond the vehicle's limits (tilt, thrust or rotor speeds): there
    #: the linear prediction no longer holds, so the segment is INFEASIBLE by the linear check
    limit_violations: tuple[str, ...] = ()
    #: the loop as flown (:mod:`gcs_regulator.verdict.flown`): sampled at the loop rate, delayed,
    #: nominal and over the box with the gusts and the estimate's noise floor; NaN when not computed
    dwell_time_sampled_s: float = float("nan")
    dwell_time_robust_sampled_s: float = float("nan")
    #: the smallest ε_s the loop as flown holds at the segment's end in the worst case (m)
    worst_case_min_permissible_error_m: float = float("nan")
    #: the probable answer (:mod:`gcs_regulator.verdict.probable`): the probability the segment's
    #: last sample before its waypoint is within ε_s, its dwell time and smallest ε_s at the
    #: confidence asked; NaN when not computed
    p_meet: float = float("nan")
    dwell_time_probable_s: float = float("nan")
    probable_min_permissible_error_m: float = float("nan")
    #: "probable P" or "worst case": which answer the verdict is
    verdict_basis: str = "worst case"

    @property
    def probable(self) -> bool:
        return self.verdict_basis.startswith("probable")

    @property
    def min_permissible_error_m(self) -> float:
        """The smallest ε_s the segment holds by the verdict's basis (m)."""
        return (
            self.probable_min_permissible_error_m
            if self.probable
            else self.worst_case_min_permissible_error_m
        )

    @property
    def verdict_dwell_s(self) -> float:
        """The dwell time the verdict uses: the probable one on that basis, else the loop as
        flown's robust one where computed."""
        return self.dwell_time_probable_s if self.probable else self.worst_case_dwell_s

    @property
    def worst_case_dwell_s(self) -> float:
        """The worst case's dwell time: the loop as flown's robust one where computed, else the
        continuous loop's."""
        return (
            self.dwell_time_robust_s
            if np.isnan(self.dwell_time_robust_sampled_s)
            else self.dwell_time_robust_sampled_s
        )

    @property
    def worst_case_timing_ok(self) -> bool:
        """The worst case's dwell time (the loop as flown's robust one where computed) fits the
        segment, clear of the ground — whatever the verdict's basis."""
        return self.worst_case_dwell_s <= self.available_s and self.clear_of_ground

    @property
    def clear_of_ground(self) -> bool:
        return min(self.min_height_m, self.min_height_flown_m) >= self.min_clearance_m

    @property
    def within_limits(self) -> bool:
        return not self.limit_violations

    @property
    def timing_ok(self) -> bool:
        """The verdict's dwell time (the loop as flown's robust one, with gusts and the noise
        floor; the continuous robust one where that is not computed) fits the segment, clear of
        the ground."""
        return self.verdict_dwell_s <= self.available_s and self.clear_of_ground

    @property
    def feasible(self) -> bool:
        """The linear verdict: the timing holds, neither the planned nor the predicted path
        comes nearer the ground than the clearance, and the prediction stays within the limits."""
        return self.timing_ok and self.within_limits

    @property
    def bound_feasible(self) -> bool:
        return self.dwell_time_bound_s <= self.available_s


def _listed(v):
    return list(v) if isinstance(v, tuple) else v


@dataclass(frozen=True)
class CheckReport:
    mission: Mission = field(repr=False)
    design: Design = field(repr=False)
    start_state: np.ndarray
    segments: tuple[SegmentCheck, ...]
    max_initial_error_paper_m: float
    max_initial_error_exact_m: float
    disturbance_m_s2: tuple  # the box the robust dwell times hold for
    disturbance_model: bool  # whether the regulator has the internal model of constant disturbances
    t_grid_s: np.ndarray = field(repr=False)  # dense predicted response, for plots
    error_grid_m: np.ndarray = field(repr=False)
    x_grid: np.ndarray = field(repr=False)
    #: ``check --nonlinear``: the nonlinear simulation with the limits applied
    #: ({"tracked", "waypoint_errors_m", "peak_tilt_rad", "diverged"}); None when not run
    nonlinear: dict | None = None
    #: the loop as flown: its rate and delay, the gust box, the noise floor (None: not computed)
    flown: LoopAsFlown | None = None
    #: the vehicle file the check is for (None: none given, the mission's own vehicle)
    vehicle_source: str | None = None
    #: the probable answer for all segments jointly (NaN: not computed) and its confidence
    p_meet: float = float("nan")
    probable_min_permissible_error_m: float = float("nan")
    confidence: float | None = None
    #: the probable answer's floor: the confidence-quantile of the error's fluctuation alone (m)
    probable_floor_m: float = float("nan")
    #: why the verdict is the worst case although the probable answer was asked (None: it was not)
    basis_note: str | None = None
    #: today's air as measured in fly's survey hover (identify.air.Air.to_json(), with the
    #: vehicle's own floors as ``floors_stated``; None: not measured — a check on the ground, or
    #: a flight without a survey): the vehicle's floors are then the larger of its file's and today's
    floors_measured: dict | None = None

    @property
    def vehicle_named(self) -> str:
        """Which vehicle the verdict is for, in words: the vehicle file's, an unidentified
        stack's assumed one, or the noise-free built-in vehicle — in today's air when the
        survey hover measured it."""
        if self.floors_measured:
            lv = ", ".join("unstated" if k is None else f"{k:.2g}" for k in self.floors_measured["level"])
            return (
                f"{self._vehicle_named()} in today's air (measured in a {self.floors_measured['seconds']:.1f} s "
                f"hover: {lv} x the stated gusts in x, y, z; the larger of each floor used)"
            )
        return self._vehicle_named()

    def _vehicle_named(self) -> str:
        if self.vehicle_source:
            return f"the vehicle of {self.vehicle_source}"
        ua = self.mission.unidentified_autopilot
        if ua:
            return f"an unidentified {ua} vehicle (its SITL's calm-air floors assumed)"
        v = self.mission.vehicle
        stated = (self.floors_measured or {}).get("floors_stated") or {
            n: getattr(v, n) for n in VECTOR_FIELDS
        }
        if not any(any(stated[name]) for name in VECTOR_FIELDS):
            return (
                "the noise-free built-in vehicle (no estimate noise, gusts or drift; "
                "--vehicle FILE from identify, or --autopilot ardupilot|px4, for a real one)"
            )
        return "the mission's own [vehicle] (its floors as written)"

    @property
    def verdict_basis(self) -> str:
        """``"probable P"`` or ``"worst case"`` (``"continuous"`` without the loop as flown)."""
        if self.flown is None:
            return "continuous"
        return self.segments[0].verdict_basis if self.segments else "worst case"

    @property
    def probable(self) -> bool:
        return self.verdict_basis.startswith("probable")

    @property
    def floor_m(self) -> float:
        """What the verdict's basis says no timing gets the error below (m): the probable
        answer's fluctuation at its confidence, or the worst case's gusts, drift and noise floor."""
        if self.probable:
            return self.probable_floor_m
        return self.flown.disturbance_peak_m + self.flown.noise_floor_m if self.flown else 0.0

    @property
    def worst_case_min_permissible_error_m(self) -> float:
        """The smallest ε_s the loop as flown holds at every waypoint in the time it has, in the worst case (m)."""
        v = [s.worst_case_min_permissible_error_m for s in self.segments]
        return float(max(v)) if v and not np.isnan(v).any() else float("nan")

    @property
    def min_permissible_error_m(self) -> float:
        """The smallest ε_s the verdict's basis holds at every waypoint (m): at the confidence
        asked, jointly over the segments, or the worst case."""
        return (
            self.probable_min_permissible_error_m
            if self.probable
            else self.worst_case_min_permissible_error_m
        )

    @property
    def within_limits(self) -> bool:
        return all(s.within_limits for s in self.segments)

    @property
    def feasible(self) -> bool:
        """Every segment's timing and clearance hold, and its prediction stays within the
        limits — or, where it leaves them, the nonlinear simulation with the limits tracks."""
        if not all(s.timing_ok for s in self.segments):
            return False
        if self.probable and not self.p_meet >= self.confidence:
            return False  # every segment on its own, but not all of them together at the confidence
        return self.within_limits or bool(self.nonlinear and self.nonlinear["tracked"])

    @property
    def worst_case_feasible(self) -> bool:
        """The verdict the worst case gives, whatever the basis: every segment's worst-case
        timing and clearance hold, and the limits (or the nonlinear simulation)."""
        if not all(s.worst_case_timing_ok for s in self.segments):
            return False
        return self.within_limits or bool(self.nonlinear and self.nonlinear["tracked"])

    @property
    def alpha(self) -> float:
        return self.design.alpha

    def to_json(self) -> dict:
        """The ``check --json`` object (keys fixed by the check issue)."""
        # long: the check --json object, key by key (its keys are a contract)
        return {
            "mission": self.mission.name,
            "source": self.mission.geo.kind if self.mission.geo is not None else "toml",
            "feasible": self.feasible,
            "alpha": self.alpha,
            "design": {"plant": self.design.plant.name, "gain": self.design.gain},
            "permissible_error_m": self.mission.permissible_error_m,
            "start_state": [float(v) for v in self.start_state],
            "segments": [
                {
                    "index": s.index,
                    "t_start_s": s.t_start_s,
                    "t_end_s": s.t_end_s,
                    "control_points_m": s.control_points_m.tolist(),
                    "w0": s.w0.tolist(),
                    "initial_error_norm": s.initial_error_norm,
                    "initial_state_error_norm": s.initial_state_error_norm,
                    "dwell_time_paper_s": s.dwell_time_paper_s,
                    "dwell_time_paper_alpha1_s": s.dwell_time_paper_alpha1_s,
                    "dwell_time_bound_s": s.dwell_time_bound_s,
                    "dwell_time_exact_s": s.dwell_time_exact_s,
                    "dwell_time_robust_s": finite_or_none(s.dwell_time_robust_s),
                    "dwell_time_robust_bound_s": finite_or_none(s.dwell_time_robust_bound_s),
                    "available_s": s.available_s,
                    "feasible": s.feasible,
                    "bound_feasible": s.bound_feasible,
                    "peak_error_m": s.peak_error_m,
                    "peak_tilt_rad": s.peak_tilt_rad,
                    "peak_input": s.peak_input,
                    "warnings": list(s.warnings),
                    "min_height_m": s.min_height_m,
                    "min_height_flown_m": s.min_height_flown_m,
                    "within_limits": s.within_limits,
                    "limit_violations": list(s.limit_violations),
                    "dwell_time_sampled_s": finite_or_none(s.dwell_time_sampled_s),
                    "dwell_time_robust_sampled_s": finite_or_none(s.dwell_time_robust_sampled_s),
                    "min_permissible_error_m": finite_or_none(s.min_permissible_error_m),
                    "worst_case_min_permissible_error_m": finite_or_none(
                        s.worst_case_min_permissible_error_m
                    ),
                    "p_meet": finite_or_none(s.p_meet),
                    "dwell_time_probable_s": finite_or_none(s.dwell_time_probable_s),
                    "verdict": "FEASIBLE" if s.feasible else "INFEASIBLE",
                    "verdict_basis": s.verdict_basis,
                    **(
                        {"lat_lon_alt": list(self.mission.lat_lon_alt(s.index))}
                        if self.mission.geo is not None
                        else {}
                    ),
                }
                for s in self.segments
            ],
            "max_initial_error_m": {
                "paper": finite_or_none(self.max_initial_error_paper_m),
                "exact": finite_or_none(self.max_initial_error_exact_m),
            },
            "disturbance_m_s2": [float(v) for v in self.disturbance_m_s2],
            "min_clearance_m": self.mission.min_clearance_m,
            "loop_delay_s": self.flown.loop_delay_s if self.flown else self.mission.vehicle.loop_delay_s,
            "loop_rate_hz": _listed(self.flown.loop_rate_hz) if self.flown else None,
            "gust_m_s2": _listed(self.flown.gust_m_s2) if self.flown else None,
            "position_noise_m": _listed(self.flown.position_noise_m) if self.flown else None,
            "velocity_noise_m_s": _listed(self.flown.velocity_noise_m_s) if self.flown else None,
            "gust_peak_m": _listed(self.flown.gust_peak_m) if self.flown else None,
            "drift_m_s3": _listed(self.flown.drift_m_s3) if self.flown else None,
            "drift_peak_m": _listed(self.flown.drift_peak_m) if self.flown else None,
            "noise_floor_m": _listed(self.flown.noise_floor_m) if self.flown else None,
            "noise_model": _listed(self.flown.noise_model) if self.flown else None,
            "min_permissible_error_m": finite_or_none(self.min_permissible_error_m),
            "worst_case_min_permissible_error_m": finite_or_none(self.worst_case_min_permissible_error_m),
            "p_meet": finite_or_none(self.p_meet),
            "confidence": self.confidence,
            "verdict": "FEASIBLE" if self.feasible else "INFEASIBLE",
            "verdict_basis": self.verdict_basis,
            "verdict_basis_note": self.basis_note,
            "worst_case_verdict": "FEASIBLE" if self.worst_case_feasible else "INFEASIBLE",
            "settled_s": self.flown.settled_s if self.flown else None,
            "kernels_truncated": self.flown.kernels_truncated if self.flown else None,
            "floors_measured": self.floors_measured,
            "floors_used": self.mission.vehicle.floors(),
            "vehicle": self.vehicle_named,
            "vehicle_source": self.vehicle_source,
            "vehicle_identified": self.mission.unidentified_autopilot is None,
            "unidentified_autopilot": self.mission.unidentified_autopilot,
            "disturbance_model": self.disturbance_model,
            "within_limits": self.within_limits,
            "nonlinear": self.nonlinear,
        }


def finite_or_none(v: float) -> float | None:
    """JSON has no infinity: a dwell time that never ends (or an unbounded error) is null."""
    return float(v) if np.isfinite(v) else None
