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
:class:`~gcs_regulator.theory.design.Design`, :class:`~gcs_regulator.verdict.check.CheckReport`, …); their
fields carry their units in their names.  ``docs/api.md`` has a worked example that runs as a test.
"""

from __future__ import annotations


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
        A ``.plan``'s segments are timed at this speed (default its hover speed, else 5 m/s).

    Returns
    -------
    Mission
    """
    from .mission.toml_file import load_mission as _load, load_vehicle_file
    from .mission.qgc_plan import DEFAULT_SPEED_M_S, is_plan_path, load_plan

    if isinstance(vehicle, str):
        vehicle = load_vehicle_file(vehicle)
    if is_plan_path(path):
        return load_plan(path, vehicle, speed_m_s or DEFAULT_SPEED_M_S, False)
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


def check_mission(mission, design=None, start_state=None, **options):
    """The pre-flight check (sections 3.2–3.4 and docs/theory.md §7f).

    Parameters
    ----------
    mission : Mission
    design : Design, optional
        Default :func:`design_for` ``(mission)``.
    start_state : array of 12 floats, optional
        The vehicle's state in the model frame (NWU); default the mission's start state.
    **options
        :func:`gcs_regulator.verdict.check.run_check`'s keywords: ``rate_hz`` (the loop as flown, 50 Hz;
        None for the continuous loop only), ``disturbance_m_s2``, ``gust_m_s2``,
        ``noise_sigma``, ``disturbance_model``.

    Returns
    -------
    CheckReport
        ``feasible``, ``segments`` (per-segment dwell times), ``min_permissible_error_m``,
        ``to_json()`` (the ``check --json`` object).
    """
    from .verdict.check import run_check

    return run_check(mission, design or design_for(mission), start_state, **options)


def confirm_nonlinear(report, rate_hz: float = 50.0):
    """The report with the nonlinear simulation of its mission with the vehicle's limits
    (what ``check`` runs where the linear prediction leaves them)."""
    from .verdict.retime import confirm_nonlinear as _confirm

    return _confirm(report, rate_hz)


def simulate_mission(mission, design=None, start_state=None, **options):
    """The nonlinear closed loop flown through the hybrid exosystem (compiled RK4).

    Parameters
    ----------
    mission : Mission
    design : Design, optional
    start_state : array of 12 floats, optional
    **options
        :func:`gcs_regulator.verdict.simulate.simulate`'s keywords: ``dt``, ``control_rate_hz``
        (sample-and-hold as ``fly``), ``delay_s``, ``wind_force_n``, ``disturbance_model``, …

    Returns
    -------
    SimResult
        ``t_s``, ``x``, ``position_error_norm``, ``waypoint_errors()``, ``arrival_time(eps, j)``.
    """
    import numpy as np

    from .verdict.simulate import simulate as _simulate

    x0 = np.asarray(mission.start_or_first_waypoint() if start_state is None else start_state, float)
    return _simulate(mission, design or design_for(mission), x0, **options)


def plan_mission(mission, design=None, start_state=None, **options):
    """The fastest timing of the mission that passes the check and the vehicle's limits
    (``gcs-regulator plan``); ``lead_in=True`` adds a lead-in from the start state.

    Returns
    -------
    PlanResult
        ``feasible``, ``mission`` (retimed), ``durations_new_s``, ``total_new_s``, ``reason``.
    """
    from .verdict.retime import retime

    return retime(mission, design or design_for(mission), start_state, **options)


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
    """A flight log's summary judged against its verdict (``gcs-regulator replay --json``)."""
    from . import replay

    return replay.analyse(replay.load(path))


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
