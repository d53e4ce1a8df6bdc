"""The Python API: what a researcher needs in a notebook, in the CLI's own terms.

Every function here is what a subcommand does, without the printing (named ``*_mission``
and so on: ``gcs_regulator.verdict.check`` is the module the check lives in)::

    import gcs_regulator as gr

    mission = gr.load_mission("missions/short_hop.toml")
    design = gr.design_for(mission)
    report = gr.check_mission(mission, design)
    print(report.feasible, report.min_permissible_error_m)
    sim = gr.simulate_mission(mission, design)
    print(sim.waypoint_errors())

The objects are the package's own frozen dataclasses (:class:`~gcs_regulator.mission.core.Mission`,
:class:`~gcs_regulator.theory.design.Design`, :class:`~gcs_regulator.verdict.check_report.CheckReport`, …); their
fields carry their units in their names.  ``docs/api.md`` has a worked example that runs as a test.
"""

from __future__ import annotations

from .verdict.check_report import CheckReport as _CheckReport
from .verdict.simulate import SimResult as _SimResult


def load_mission(path: str, vehicle=None, speed_m_s: float | None = None):
    """Read a mission: a mission TOML file or a QGroundControl ``.plan``.

    Parameters
    ----------
    path : str
        The file.  A ``.plan`` is placed in metres about its home (pymap3d).
    vehicle : Vehicle or str, optional
        The vehicle (a :class:`~gcs_regulator.theory.vehicle.Vehicle` or a vehicle TOML file) the
        mission's own ``[vehicle]`` keys go over; default the paper's quadrotor.
    speed_m_s : float, optional
        A ``.plan``'s segments are timed at this speed (default its ``hoverSpeed``, else its
        ``cruiseSpeed``, else 5 m/s — as ``check`` and ``fly`` time it).

    Returns
    -------
    Mission
    """
    from .mission.toml_file import load_mission as _load, load_vehicle_file
    from .mission.qgc_plan import is_plan_path, load_plan

    if isinstance(vehicle, str):
        vehicle = load_vehicle_file(vehicle)
    if is_plan_path(path):
        return load_plan(path, vehicle, speed_m_s, False)  # None: its hoverSpeed, as the CLI times it
    return _load(path, vehicle)


def load_vehicle(path: str):
    """Read a vehicle TOML file (a ``[vehicle]`` table), e.g. one ``identify`` wrote.

    Returns
    -------
    Vehicle
    """
    from .mission.toml_file import load_vehicle_file

    return load_vehicle_file(path)


def design_for(mission, plant: str | None = None, gain: str | None = None, poles=None):
    """The regulator design the mission asks for: K, the Francis solution Π, Γ and L = Γ + K Π
    (eq. (16)–(17)) for its vehicle.

    Parameters
    ----------
    mission : Mission
    plant : {"attitude", "rotor"}, optional
        Default the mission's ``[design] plant``.
    gain : {"lqr", "place", "paper"}, optional
        Default the mission's ``[design] gain``.
    poles : sequence of 12 floats, optional
        For ``gain="place"``.

    Returns
    -------
    Design
    """
    from .theory.design import design
    from .theory.plants import make_plant

    ch = mission.design
    return design(make_plant(plant or ch.plant, mission.vehicle), gain or ch.gain, poles=poles or ch.poles)


def check_mission(
    mission,
    design=None,
    start_state=None,
    *,
    rate_hz: float | None = 50.0,
    disturbance_m_s2=None,
    disturbance_model: bool = True,
    gust_m_s2=None,
    drift_m_s3=None,
    noise_sigma: float | None = 3.0,
    grid_step_s: float = 0.02,
):
    """The pre-flight check (sections 3.2–3.4 and docs/theory.md §7f).

    Parameters
    ----------
    mission : Mission
    design : Design, optional
        Default :func:`design_for` ``(mission)``.
    start_state : array of 12 floats, optional
        The vehicle's state in the model frame (NWU); default the mission's start state.
    rate_hz : float or None, optional
        The loop as flown, sampled at this rate with the vehicle's loop delay (default 50 Hz,
        ``fly``'s); None judges the continuous loop only.
    disturbance_m_s2 : 3 floats, optional
        The box of constant disturbance accelerations the verdict holds for (default the
        mission's ``[design] disturbance_m_s2``; zeros: the nominal check).
    disturbance_model : bool, optional
        With the internal model of constant disturbances and its observer (default, as ``fly``
        flies); False: the paper's plain regulator.
    gust_m_s2, drift_m_s3 : 3 floats, optional
        The gusts' bound and the drift of the disturbance's slow course (default the mission's
        or the vehicle's).
    noise_sigma : float or None, optional
        The estimate noise at k σ (default 3); None: its bounded worst case.
    grid_step_s : float, optional
        The time grid of the dwell-time search (s).

    Returns
    -------
    CheckReport
        ``feasible``, ``segments`` (per-segment dwell times), ``min_permissible_error_m``,
        ``to_json()`` (the ``check --json`` object).
    """
    from .verdict.check import run_check

    return _notebook(
        run_check(
            mission,
            design or design_for(mission),
            start_state,
            grid_step_s,
            rate_hz=rate_hz,
            disturbance_m_s2=disturbance_m_s2,
            disturbance_model=disturbance_model,
            gust_m_s2=gust_m_s2,
            drift_m_s3=drift_m_s3,
            noise_sigma=noise_sigma,
        )
    )


def confirm_nonlinear(report, rate_hz: float = 50.0):
    """The report with the nonlinear simulation of its mission with the vehicle's limits
    (what ``check`` runs where the linear prediction leaves them).

    Parameters
    ----------
    report : CheckReport
        From :func:`check_mission`.
    rate_hz : float, optional
        The control's sample-and-hold rate in the simulation (default 50 Hz, ``fly``'s).

    Returns
    -------
    CheckReport
        The same report, its verdict confirmed or overturned by the simulation (``nonlinear``).
    """
    from .verdict.retime import confirm_nonlinear as _confirm

    return _notebook(_confirm(report, rate_hz))


def simulate_mission(
    mission,
    design=None,
    start_state=None,
    *,
    control_rate_hz: float | None = 50.0,
    delay_s: float | None = None,
    disturbance_model: bool = True,
    model: str = "nonlinear",
    dt: float = 1e-3,
    hold_s: float = 0.0,
    vehicle=None,
    wind_force_n=(0.0, 0.0, 0.0),
    position_noise_m: float = 0.0,
    noise_seed: int = 0,
):
    """The closed loop flown through the hybrid exosystem (compiled RK4), by default the loop
    :func:`check_mission` judges: sampled at 50 Hz, the vehicle's loop delay, the internal
    model of constant disturbances.

    Parameters
    ----------
    mission : Mission
    design : Design, optional
        Default :func:`design_for` ``(mission)``.
    start_state : array of 12 floats, optional
        Default the mission's start state, else its first waypoint at rest.
    control_rate_hz : float or None, optional
        Sample-and-hold rate of the control, as ``fly`` (default 50 Hz); None: continuous.
    delay_s : float, optional
        A pure delay of the measured state (default the vehicle's ``loop_delay_s``; 0 with a
        continuous control).
    disturbance_model : bool, optional
        Fly with the internal model and its sampled observer (default, as ``fly``; needs
        ``control_rate_hz``).
    model : {"nonlinear", "linear"}, optional
    dt : float, optional
        The RK4 step (s).
    hold_s : float, optional
        Hover this long at the last waypoint.
    vehicle : Vehicle, optional
        The simulated vehicle where it differs from the design's.
    wind_force_n : 3 floats, optional
        A constant force on the vehicle (N, NWU).
    position_noise_m, noise_seed : optional
        White noise (σ, m) on the measured position at each control sample, seeded.

    Returns
    -------
    SimResult
        ``t_s``, ``x``, ``position_error_norm``, ``waypoint_errors()``, ``arrival_time(eps, j)``.
    """
    import numpy as np

    from .theory.disturbance import disturbance_model as _dm
    from .verdict.simulate import simulate as _simulate

    d = design or design_for(mission)
    x0 = np.asarray(mission.start_or_first_waypoint() if start_state is None else start_state, float)
    if delay_s is None:
        delay_s = float(mission.vehicle.loop_delay_s) if control_rate_hz else 0.0
    dm = _dm(d, mission.design.estimator_bandwidth_rad_s) if disturbance_model and control_rate_hz else None
    return _notebook(
        _simulate(
            mission,
            d,
            x0,
            model=model,
            dt=dt,
            hold_s=hold_s,
            control_rate_hz=control_rate_hz,
            delay_s=delay_s,
            vehicle=vehicle,
            wind_force_n=wind_force_n,
            disturbance_model=dm,
            position_noise_m=position_noise_m,
            noise_seed=noise_seed,
        )
    )


def plan_mission(
    mission,
    design=None,
    start_state=None,
    *,
    lead_in: bool = False,
    margin: float = 0.10,
    rate_hz: float = 50.0,
    max_scale: float = 16.0,
    rel_tol: float = 0.01,
):
    """The fastest timing of the mission that passes the check and the vehicle's limits
    (``gcs-regulator plan``).

    Parameters
    ----------
    mission : Mission
    design : Design, optional
        Default :func:`design_for` ``(mission)``.
    start_state : array of 12 floats, optional
        Default the mission's start state, else its first waypoint at rest.
    lead_in : bool, optional
        Add a lead-in segment from the start state, so that the first dwell is zero.
    margin : float, optional
        Each dwell time kept this fraction shorter than its segment (default 10 %).
    rate_hz : float, optional
        The loop as flown the verdict judges (default 50 Hz).
    max_scale, rel_tol : float, optional
        The search's largest slow-down and its relative tolerance.

    Returns
    -------
    PlanResult
        ``feasible``, ``mission`` (retimed), ``durations_new_s``, ``total_new_s``, ``reason``.
    """
    from .verdict.retime import retime

    return retime(
        mission,
        design or design_for(mission),
        start_state,
        margin=margin,
        lead_in=lead_in,
        rate_hz=rate_hz,
        max_scale=max_scale,
        rel_tol=rel_tol,
    )


def identify_vehicle(log_path: str, mass_kg: float = 1.0) -> dict:
    """The vehicle as flown, from a log (this project's MCAP, an ArduPilot ``.BIN``, a PX4 ``.ulg``).

    Returns
    -------
    dict
        ``vehicle`` (the fitted fields of :class:`~gcs_regulator.theory.vehicle.Vehicle`, floors
        included when the log gives them), ``identification`` (the fit, with intervals),
        ``floors`` (:class:`~gcs_regulator.identify.floors.Floors` or None).
    """
    from .identify.fit import flight_floors, identify as _identify
    from .replay.sources import load_flight_data

    data = load_flight_data(log_path)
    r = _identify(data)
    fields = r.vehicle_fields(mass_kg)
    fl = flight_floors(data, r)
    if fl is not None:
        fields.update(fl.vehicle_fields())
    return {"vehicle": fields, "identification": r, "floors": fl}


def read_log(path: str) -> dict:
    """A flight log's summary judged against its verdict (``gcs-regulator replay --json``), with
    its tick series under ``"ticks"``: one numpy array per tick field (vehicle time
    ``time_boot_ms``, ``t_mission_s``, ``segment``, ``phase``; the state ``x`` (N, 12), the
    exosystem ``w`` (N, 16), ``error`` (N, 4), the input ``u`` (N, 4), ``d_hat_m_s2`` (N, 3), …;
    model frame NWU/FLU, entries named as in ``gcs_regulator.log.schemas.TICK_COMPONENTS``).

    Parameters
    ----------
    path : str
        A flight log of ``fly`` (MCAP).

    Returns
    -------
    dict
        ``replay --json``'s keys (``segments``, ``metrics``, ``agrees``, …) and ``ticks``.
    """
    import numpy as np

    from . import replay

    log = replay.load(path, keep_ticks=True)
    out = replay.analyse(log)
    keys = list(dict.fromkeys(k for t in log.ticks for k in t))
    ticks = {}
    for k in keys:
        col = [t.get(k) for t in log.ticks]
        if all(isinstance(v, (int, float, bool)) for v in col):
            ticks[k] = np.asarray(col)
        elif all(isinstance(v, list) for v in col) and len({len(v) for v in col}) == 1:
            ticks[k] = np.asarray(col, float)
        else:
            ticks[k] = np.asarray(col, object)
    out["ticks"] = ticks
    return out


def example_mission(name: str = "paper_example", vehicle=None):
    """A mission shipped with the package (the repository's ``missions/``), by name.

    Parameters
    ----------
    name : str
        ``paper_example`` (the paper's), ``short_hop``, ``square``, ``tight_sprint``,
        ``cmac_box`` (a ``.plan``), …: :func:`example_names` lists them.
    vehicle : Vehicle or str, optional
        As :func:`load_mission`'s; a name of :func:`example_names` ``("vehicles")`` is the
        shipped vehicle file (``"arducopter_sitl"``, ``"px4_sih"``).

    Returns
    -------
    Mission
    """
    from .mission.examples import example_names, example_path

    if isinstance(vehicle, str) and vehicle in example_names("vehicles"):
        vehicle = str(example_path("vehicles", vehicle))
    return load_mission(str(example_path("missions", name)), vehicle)


def example_names(kind: str = "missions") -> list[str]:
    """The names of the shipped missions or vehicle files.

    Parameters
    ----------
    kind : {"missions", "vehicles"}, optional

    Returns
    -------
    list of str
        Names :func:`example_mission` takes.
    """
    from .mission.examples import example_names as names

    return names(kind)


def fly_mission(
    connect: str | None,
    mission,
    *,
    sim: bool = False,
    autopilot: str | None = None,
    log_path: str | None = None,
    set_params: bool = False,
    hover_s: float = 5.0,
    on_loss: str = "land",
    sim_speed: float = 1.0,
    force: bool = False,
    quiet: bool = True,
):
    """Fly ``mission`` (``gcs-regulator fly``): gate on the check, arm, fly, hand over to land.

    Parameters
    ----------
    connect : str or None
        The vehicle's connection (``udpin:127.0.0.1:14550``, ``tcp:…``, ``serial:…``, MAVSDK's
        ``udp://:14540`` forms); None with ``sim=True``.
    mission : Mission
    sim : bool, optional
        Start the built-in vehicle for this flight.
    autopilot : {"ardupilot", "px4", "builtin"}, optional
        Default: from the vehicle's HEARTBEAT.
    log_path : str, optional
        The MCAP log to write (default ``flights/<mission>-<time>.mcap``).
    set_params : bool, optional
        Set the stack's failsafes as the on-loss policy needs (``--set-params``).
    hover_s : float, optional
        Hover this long at the last waypoint.
    on_loss : {"land", "hold", "rtl"}, optional
        The safe mode every way out ends in.
    sim_speed : float, optional
        With ``sim=True``: times faster than real time.
    force : bool, optional
        Fly though the check says INFEASIBLE.
    quiet : bool, optional
        No progress lines (default).

    Returns
    -------
    (FlightSummary, str)
        The summary (``completed``, ``waypoint_errors_m``, … as ``fly --json``) and the log's path.
    """
    from .fly import FlyOptions, fly

    opts = FlyOptions(
        connect=connect,
        sim=sim,
        autopilot=autopilot,
        log_path=log_path,
        set_params=set_params,
        hover_s=hover_s,
        on_loss=on_loss,
        sim_speed=sim_speed,
        force=force,
        quiet=quiet,
    )
    summary = fly(mission, opts, say=(lambda line: None) if quiet else None)
    return summary, summary.log


def sweep_mission(
    mission, samples: int, seed: int = 0, spec: dict | None = None, scheduler: str | None = None
):
    """A Monte-Carlo robustness sweep of the mission (``gcs-regulator sweep``).

    Parameters
    ----------
    samples : int
    seed : int
        Every sample is a function of (seed, index): any engine gives the same results.
    spec : dict, optional
        A spec table (``[parameters]``, ``[simulation]``); default the documented spec.
    scheduler : str, optional
        ``local:K`` threads, or ``tcp://HOST:PORT`` of a Dask scheduler.

    Returns
    -------
    SweepResult
        ``summary()``: the success probability with its Wilson interval.
    """
    from .verdict.robustness import SweepSpec
    from .scale.sweep import run_sweep, sweep_job

    sp = SweepSpec.from_dict(spec or {})
    kwargs = {} if scheduler is None else {"scheduler": scheduler}
    return run_sweep(sweep_job(mission, sp, False, seed), samples, **kwargs)


# ------------------------------------------------------------------ a notebook's views
def _pandas():
    try:
        import pandas
    except ImportError:  # pragma: no cover - pandas comes with the [notebook] extra
        raise ImportError("to_frame() needs pandas: pip install 'gcs_regulator[notebook]'") from None
    return pandas


def _notebook(result):
    """``result`` (a CheckReport or a SimResult) as the API's subclass of its type, which adds
    ``to_frame()``, ``plot()`` and a short ``repr`` / ``_repr_html_`` (the fields are the same)."""
    from dataclasses import fields

    cls = CheckReport if isinstance(result, _CheckReport) else SimResult
    if isinstance(result, cls):
        return result
    return cls(**{f.name: getattr(result, f.name) for f in fields(result)})


class CheckReport(_CheckReport):
    """The check's report (:class:`gcs_regulator.verdict.check_report.CheckReport`) with a notebook's
    views: :meth:`to_frame` (one row per segment), :meth:`plot` (``check --plot``'s figure)
    and a one-line ``repr``."""

    def to_frame(self):
        """One row per segment: its start and time, the dwell times (the verdict's is
        ``verdict_dwell_s``), the smallest ε_s it holds, its peaks and its verdict."""
        import math

        from .report import segment_passes

        return (
            _pandas()
            .DataFrame(
                [
                    {
                        "segment": sg.index,
                        "t_start_s": sg.t_start_s,
                        "available_s": sg.available_s,
                        "dwell_time_exact_s": sg.dwell_time_exact_s,
                        "dwell_time_robust_s": sg.dwell_time_robust_s,
                        "verdict_dwell_s": sg.verdict_dwell_s,
                        "min_permissible_error_m": sg.min_permissible_error_m,
                        "peak_error_m": sg.peak_error_m,
                        "peak_tilt_deg": math.degrees(sg.peak_tilt_rad),
                        "passes": segment_passes(sg, self),
                    }
                    for sg in self.segments
                ]
            )
            .set_index("segment")
        )

    def plot(self):
        """The 3-D path with the linear prediction and the error norm with ε_s and each
        segment's verdict time (a matplotlib Figure)."""
        from .plots import check_fig

        return check_fig(self)

    def __repr__(self) -> str:
        verdict = "FEASIBLE" if self.feasible else "INFEASIBLE"
        return (
            f"CheckReport({self.mission.name!r}: {verdict}, {len(self.segments)} segments, "
            f"eps_s {self.mission.permissible_error_m:g} m, smallest {self.min_permissible_error_m:.4g} m)"
        )

    def _repr_html_(self) -> str:
        return f"<p>{repr(self)}</p>" + self.to_frame().to_html(float_format=lambda v: f"{v:.4g}")


class SimResult(_SimResult):
    """A simulation (:class:`gcs_regulator.verdict.simulate.SimResult`) with a notebook's
    views: :meth:`to_frame` (one row per recorded step), :meth:`plot` and a one-line ``repr``."""

    def to_frame(self):
        """One row per recorded step: t_s, the segment, the state (NWU/FLU, named with units),
        the output error and its norm."""
        from .log.schemas import TICK_COMPONENTS

        cols = {"t_s": self.t_s, "segment": self.segment}
        cols |= {name: self.x[:, k] for k, name in enumerate(TICK_COMPONENTS["x"])}
        cols |= {f"error_{name}": self.error[:, k] for k, name in enumerate(TICK_COMPONENTS["error"])}
        cols["position_error_m"] = self.position_error_norm
        return _pandas().DataFrame(cols).set_index("t_s")

    def plot(self):
        """Per-axis tracking against the exosystem's reference (as the paper's Fig. 4–6)."""
        from .plots import tracking_figure

        return tracking_figure(self.t_s, self.x, self.w, self.jump_times_s, "simulated", "simulated")

    def __repr__(self) -> str:
        wp = ", ".join(f"{e:.4g}" for e in self.waypoint_errors())
        return f"SimResult({self.model}, {self.t_s.size} steps to {self.t_s[-1]:.1f} s, waypoint errors [{wp}] m)"

    def _repr_html_(self) -> str:
        return f"<p>{repr(self)}</p>"
