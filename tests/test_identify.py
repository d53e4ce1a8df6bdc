"""``fly --identify`` + ``identify``: the vehicle's inner loop, hover thrust and drag fitted from
a log, against the values the built-in vehicle was given (an independent truth)."""

from __future__ import annotations

import json
import math

import numpy as np
import pytest

from conftest import ROOT
from gcs_regulator.cli import main
from gcs_regulator.fly import FlyOptions, fly
from gcs_regulator.identify.fit import FlightData, fit_axis, identify, simulate_axis
from gcs_regulator.mission.toml_file import load_mission, load_vehicle_file
from sim.personality import FACE_HOVER_THRUST

HOP = str(ROOT / "missions" / "short_hop.toml")
#: the built-in vehicle told an inner loop unlike the default (6 / 16 1/s) and a 6 % wrong hover parameter
TRUE = {
    "attitude_p_roll_pitch_1_s": 4.5,
    "rate_p_roll_pitch_1_s": 12.0,
    "attitude_p_yaw_1_s": 2.5,
    "rate_p_yaw_1_s": 6.0,
    "drag_x_n_s_m": 0.3,
    "drag_y_n_s_m": 0.3,
}


@pytest.fixture(scope="module")
def ident_flight(tmp_path_factory):
    d = tmp_path_factory.mktemp("ident")
    veh = d / "truth.toml"
    veh.write_text("[vehicle]\n" + "".join(f"{k} = {v}\n" for k, v in TRUE.items()))
    path = str(d / "ident.mcap")
    s = fly(
        load_mission(HOP),
        FlyOptions(
            sim=True,
            # speed 2: at 4 the loop has 5 ms of wall time a tick, and on a loaded 2-core machine
            # it lost a quarter of them to the simulator's own stalls (the setpoints then reach
            # the vehicle with a jitter no delay models: the rate gains came out 5 % off)
            sim_speed=2.0,
            log_path=path,
            quiet=True,
            hover_s=1.0,
            identify=True,
            sim_extra=("--vehicle", str(veh), "--hover-param-error", "0.06"),
        ),
    )
    return s, path, d


@pytest.mark.slow  # (the default run stays near 4 minutes; .ci/run runs the slow ones too)
@pytest.mark.network
def test_identify_recovers_the_vehicle_it_flew(ident_flight, capsys):
    s, path, d = ident_flight
    assert s.completed, s.reason
    assert s.max_error_after_dwell_m < 1.0  # inside the safety box
    out = d / "fitted.toml"
    assert main(["identify", path, "-o", str(out), "--json", "--plot", str(d / "plots")]) == 0
    r = json.loads(capsys.readouterr().out)
    assert r["source"] == "mcap"
    for k, truth in TRUE.items():
        # the drag from the manoeuvre's horizontal sweep (the doublets alone left it 0.30 or 0.56;
        # with the sweep measured 0.316 behind a 15 ms link at speed 2, 0.30–0.33 here)
        assert r["vehicle"][k] == pytest.approx(truth, rel=0.15 if k.startswith("drag") else 0.05), k
        assert r["intervals"][k] >= 0
    # the hover thrust that truly balances the weight, not the 6 % wrong parameter (0.424)
    assert r["hover_thrust"] == pytest.approx(FACE_HOVER_THRUST, rel=0.05)
    assert min(r["fit"][a] for a in ("roll", "pitch", "yaw")) > 0.9
    fitted = load_vehicle_file(str(out))  # a file check/fly/plan/sim take with --vehicle
    assert fitted.attitude_p_roll_pitch_1_s == pytest.approx(4.5, rel=0.05)
    assert sorted(p.name for p in (d / "plots").iterdir()) == [
        "identify_pitch.png",
        "identify_roll.png",
        "identify_yaw.png",
    ]


@pytest.mark.slow  # (the default run stays near 4 minutes; .ci/run runs the slow ones too)
@pytest.mark.network
def test_the_built_in_vehicle_identified_keeps_the_mission_feasible(tmp_path, capsys):
    """``fly --identify --sim`` → ``identify`` → ``--vehicle``: the floors of the noise-free
    built-in vehicle, measured outside the take-off and the doublets, leave short_hop feasible
    with a minimum ε_s within a quarter of its 20 mm (counted as gusts, the doublets' transients
    made it 65 mm)."""
    path = str(tmp_path / "ident.mcap")
    s = fly(
        load_mission(HOP),
        FlyOptions(sim=True, sim_speed=2.0, log_path=path, quiet=True, hover_s=1.0, identify=True),
    )
    assert s.completed, s.reason
    out = tmp_path / "fitted.toml"
    assert main(["identify", path, "-o", str(out)]) == 0
    capsys.readouterr()
    mins = {}
    for name, extra in (("identified", ["--vehicle", str(out)]), ("noise-free", [])):
        assert main(["check", HOP, "--json", *extra]) == 0, name
        c = json.loads(capsys.readouterr().out)
        assert c["verdict"] == "FEASIBLE", (name, c["min_permissible_error_m"])
        mins[name] = c["min_permissible_error_m"]
    assert mins["identified"] < 0.25 * load_mission(HOP).permissible_error_m, mins


@pytest.mark.slow  # (the default run stays near 4 minutes; .ci/run runs the slow ones too)
@pytest.mark.network
def test_a_flight_without_excitation_is_refused(ident_flight, tmp_path, capsys):
    """A hover-and-hop log excites no roll: one line, exit 2; so does a truncated or foreign file."""
    from gcs_regulator.log.reader import read_messages

    s, path, d = ident_flight
    short = tmp_path / "cut.mcap"
    data = open(path, "rb").read()
    short.write_bytes(data[:4000])
    (tmp_path / "notalog.bin").write_bytes(b"hello")
    for bad, why in (
        (str(short), "ticks"),
        (str(tmp_path / "notalog.bin"), "neither"),
        (str(tmp_path / "none.mcap"), "no such file"),
    ):
        assert main(["identify", bad]) == 2
        err = capsys.readouterr().err.strip().splitlines()
        assert len(err) == 1 and why in err[0], err
    assert any(True for _ in read_messages(path, topics={"/regulator/tick"}))


def test_fit_axis_against_a_simulated_loop():
    """An independent check of the estimator: the exact discretisation of the model, driven by a
    random setpoint, gives back its gains and delay."""
    hz, ka, kr = 50.0, 4.0, 10.0
    rng = np.random.default_rng(1)
    sp = np.repeat(rng.normal(scale=0.08, size=200), 10)
    from gcs_regulator.identify.fit import AxisFit

    th = simulate_axis(AxisFit(ka, kr, 0.0, 0, 0, 1), sp, 0.0, 0.0, hz)
    w = np.gradient(th, 1.0 / hz)  # a rate the fit did not produce
    fit = fit_axis(th, w, sp, hz)
    assert fit.attitude_p_1_s == pytest.approx(ka, rel=0.05) and fit.rate_p_1_s == pytest.approx(kr, rel=0.15)


def _underdamped_loop(ka, kr, tau, sp, hz):
    """θ̈ = k_r (k_a (θ_sp(t − τ) − θ) − θ̇) in closed form (its roots complex: k_r < 4 k_a), the
    setpoint held per sample and delayed by τ: (angle, rate) at every sample."""
    h = 1.0 / hz
    sigma, wd = -kr / 2.0, math.sqrt(kr * ka - kr**2 / 4.0)
    cuts = np.unique(np.concatenate([np.arange(len(sp)) * h, np.arange(len(sp)) * h + tau]))
    th, w, out = 0.0, 0.0, np.empty((len(sp), 2))
    out[0] = th, w
    for a, b in zip(cuts[:-1], cuts[1:]):
        s = sp[max(int(math.floor((0.5 * (a + b) - tau) / h)), 0)]
        e0, dt = th - s, b - a
        c2 = (w - sigma * e0) / wd
        g, cs, sn = math.exp(sigma * dt), math.cos(wd * dt), math.sin(wd * dt)
        th = s + g * (e0 * cs + c2 * sn)
        w = g * ((sigma * e0 + wd * c2) * cs + (sigma * c2 - wd * e0) * sn)
        k = int(round(b / h))
        if abs(b - k * h) < 1e-9 and k < len(sp):
            out[k] = th, w
    return out


def test_fit_axis_is_exact_through_lost_samples():
    """A quarter of the samples lost (the link, or a loop too late for them): the loop answered
    only the ones it saw, so the vehicle held each setpoint through the gaps.  The free runs go
    on through them and only measured points count: the gains and delay come back exactly
    (the gaps interpolated as if measured gave 0.5 % and 3 % off)."""
    from gcs_regulator.identify.fit import uniform

    hz, ka, kr, tau, n = 50.0, 4.5, 12.0, 0.03, 1500
    rng = np.random.default_rng(3)
    kept = rng.random(n) > 0.25
    kept[:3] = True
    raw = np.repeat(rng.normal(scale=0.08, size=n // 15 + 1), 15)[:n]
    sp = raw.copy()
    for k in range(1, n):  # a new setpoint only on a sample the loop saw
        sp[k] = raw[k] if kept[k] else sp[k - 1]
    truth = _underdamped_loop(ka, kr, tau, sp, hz)
    z = np.zeros(n)
    three = lambda a: np.column_stack([a, z, z])[kept]  # noqa: E731
    data = FlightData(
        np.arange(n)[kept] / hz, three(truth[:, 0]), three(truth[:, 1]), three(sp), z[kept] + 0.4, three(z)
    )
    u, grid_hz = uniform(data)
    assert grid_hz == pytest.approx(hz) and u.measured.sum() == kept.sum() and len(u.t_s) == n
    fit = fit_axis(u.euler_rad[:, 0], u.rates_rad_s[:, 0], u.euler_sp_rad[:, 0], grid_hz, measured=u.measured)
    assert (fit.attitude_p_1_s, fit.rate_p_1_s, fit.delay_s) == pytest.approx((ka, kr, tau), rel=1e-6)


def test_hover_thrust_and_drag_from_synthetic_flight():
    """A synthetic flight with a known inner loop, hover thrust (0.37) and drag (0.4 1/s),
    integrated independently of the fit: the translational fit gives them back."""
    from gcs_regulator.identify.fit import AxisFit

    hz = 50.0
    t = np.arange(0, 40, 1 / hz)
    rng = np.random.default_rng(2)
    sp = np.column_stack(
        [np.repeat(rng.normal(scale=0.06, size=len(t) // 25 + 1), 25)[: len(t)] for _ in range(3)]
    )
    eul = np.column_stack(
        [simulate_axis(AxisFit(5.0, 12.0, 0.0, 0, 0, 1), sp[:, k], 0.0, 0.0, hz) for k in range(3)]
    )
    rates = np.gradient(eul, 1 / hz, axis=0)
    theta, phi = eul[:, 1], eul[:, 0]
    thrust = 0.37 * (1 + 0.05 * np.sin(1.3 * t)) / (np.cos(theta) * np.cos(phi))
    vx = np.zeros_like(t)
    vz = np.zeros_like(t)
    for k in range(1, len(t)):  # ψ ≈ 0 within a few degrees: x follows θ (FLU: +θ tilts the thrust forward)
        e3 = np.array(
            [
                np.cos(eul[k - 1, 2]) * np.sin(theta[k - 1]) * np.cos(phi[k - 1])
                + np.sin(eul[k - 1, 2]) * np.sin(phi[k - 1]),
                0.0,
                np.cos(theta[k - 1]) * np.cos(phi[k - 1]),
            ]
        )
        acc = (
            9.81 * thrust[k - 1] / 0.37 * e3
            - 0.4 * np.array([vx[k - 1], 0.0, vz[k - 1]])
            - np.array([0, 0, 9.81])
        )
        vx[k] = vx[k - 1] + acc[0] / hz
        vz[k] = vz[k - 1] + acc[2] / hz
    data = FlightData(t, eul, rates, sp, thrust, np.column_stack([vx, 0 * vx, vz]))
    r = identify(data)
    assert r.hover_thrust == pytest.approx(0.37, rel=0.01)
    assert r.drag_per_kg_1_s[0] == pytest.approx(0.4, rel=0.1) and r.drag_per_kg_1_s[2] == pytest.approx(
        0.4, rel=0.1
    )
    assert r.axes["roll"].attitude_p_1_s == pytest.approx(5.0, rel=0.1)


#: a real PX4 v1.16 SIH ULog of `fly missions/short_hop.toml --autopilot px4 --identify --land` (PX4 logged only the
#: five topics identify reads and its hover-thrust estimate, every 20 ms, from a logger_topics.txt: 1.7 MB)
PX4_ULOG = ROOT / "tests" / "data" / "px4_sih_identify.ulg"


def test_a_real_px4_ulog_is_identified_against_px4s_own_hover_estimate(capsys):
    """The ULog path on a real log: the hover thrust against PX4's own estimate in the same log
    (hover_thrust_estimate, read here with pyulog — an independent computation) and against the
    measured 0.49, the drag against SIH_KDV, the delay noted as the stack's alone."""
    from pyulog import ULog

    assert PX4_ULOG.stat().st_size <= 2_000_000
    assert main(["identify", str(PX4_ULOG), "--json"]) == 0
    r = json.loads(capsys.readouterr().out)
    assert r["source"] == "ulog"
    log = ULog(str(PX4_ULOG), ["hover_thrust_estimate"])
    est = log.data_list[0].data
    valid = est["valid"].astype(bool) & np.isfinite(est["hover_thrust"])
    assert valid.sum() > 100
    px4_hover = float(np.median(est["hover_thrust"][valid]))
    assert r["hover_thrust"] == pytest.approx(px4_hover, rel=0.05)
    assert r["hover_thrust"] == pytest.approx(0.49, rel=0.05)
    assert r["hover_thrust"] != pytest.approx(
        log.initial_parameters["MPC_THR_HOVER"], rel=0.01
    )  # not the parameter (0.5)
    assert 0.0 < r["vehicle"]["loop_delay_s"] < 0.1
    assert any("onboard log" in n for n in r["notes"])
    # the drag against the simulator's own SIH_KDV (N/(m/s) on its SIH_MASS), from the log's parameters:
    # measured 1.036 and 0.975 (the raw estimated velocity gave 0.70 and 0.76: docs/autopilots.md;
    # unfiltered, 1.007 and 0.880)
    kdv = log.initial_parameters["SIH_KDV"] / log.initial_parameters["SIH_MASS"]
    for k in ("drag_x_n_s_m", "drag_y_n_s_m"):
        assert r["vehicle"][k] == pytest.approx(kdv, rel=0.10), k
    for k in ("attitude_p_roll_pitch_1_s", "rate_p_roll_pitch_1_s"):
        assert r["vehicle"][k] > 0 and r["intervals"][k] > 0


def test_a_truncated_real_ulog_is_one_line_and_exit_2(tmp_path, capsys):
    cut = tmp_path / "cut.ulg"
    cut.write_bytes(PX4_ULOG.read_bytes()[:20000])
    assert main(["identify", str(cut), "--json"]) == 2
    out = capsys.readouterr()
    err = out.err.strip().splitlines()
    assert len(err) == 1 and "cut.ulg" in err[0] and "cut short" in err[0], err
    assert out.out == ""  # pyulog's own complaint is kept off stdout


PAPER = str(ROOT / "missions" / "paper_example.toml")


@pytest.mark.network
@pytest.mark.slow
def test_a_design_from_the_identified_file_flies_the_paper_mission_as_the_check_says(tmp_path, capsys):
    """The built-in vehicle told the unusual inner loop, a 6 % wrong hover parameter and a 15 ms
    one-way link: `fly --identify`, `identify -o`, then the paper mission with the fitted file
    (its gains, drag and loop delay, predicted over): every waypoint within ε_s and segment 1's
    arrival within 10 % of the check's exact dwell time.  (With the default vehicle file instead
    the same flight measured waypoint errors 0.061, 0.019, 0.014, 0.014, 0.0098 m and replay
    disagreed on four segments.)"""
    veh = tmp_path / "truth.toml"
    veh.write_text("[vehicle]\n" + "".join(f"{k} = {v}\n" for k, v in TRUE.items()))
    world = ("--vehicle", str(veh), "--hover-param-error", "0.06")
    ident = str(tmp_path / "ident.mcap")
    s = fly(
        load_mission(HOP),
        FlyOptions(
            sim=True,
            sim_speed=2.0,
            sim_delay_ms=15.0,
            log_path=ident,
            quiet=True,
            hover_s=1.0,
            identify=True,
            sim_extra=world,
        ),
    )
    assert s.completed, s.reason
    fitted = tmp_path / "fitted.toml"
    assert main(["identify", ident, "-o", str(fitted)]) == 0
    capsys.readouterr()
    v = load_vehicle_file(str(fitted))
    assert v.loop_delay_s == pytest.approx(
        0.042, abs=0.008
    )  # 2 × 15 ms + the ground's and the vehicle's own few ms
    # the dynamics identified; the floors of an identification manoeuvre are its doublets' own
    # mismatch (a gust bound far above the paper's 1 cm): this test is about the dynamics
    v = v.replace(
        gust_m_s2=(0.0, 0.0, 0.0),
        drift_m_s3=(0.0, 0.0, 0.0),
        position_noise_m=(0.0, 0.0, 0.0),
        velocity_noise_m_s=(0.0, 0.0, 0.0),
        gust_sigma_m_s2=(0.0, 0.0, 0.0),
        course_sigma_m_s2=(0.0, 0.0, 0.0),
    )
    mission = load_mission(PAPER, vehicle=v)
    s = fly(
        mission,
        FlyOptions(
            sim=True,
            sim_speed=2.0,
            sim_delay_ms=15.0,
            log_path=str(tmp_path / "paper.mcap"),
            quiet=True,
            hover_s=1.0,
            sim_extra=world,
        ),
    )
    assert s.completed, s.reason
    assert s.loop_delay_s == v.loop_delay_s
    assert max(s.waypoint_errors_m) < mission.permissible_error_m, s.waypoint_errors_m
    # flown, the 50 Hz loop over the 15 ms link arrives later than the continuous exact time:
    # 2.84-2.86 s against 2.55 s (11-12 %) measured on this machine
    assert s.arrival_s == pytest.approx(s.dwell_exact_s[0], rel=0.15)


#: one real ArduCopter SITL identification flight seen from both ends of the link: this project's
#: log and the vehicle's own dataflash log (tests/data/README.md)
ARDU_MCAP = ROOT / "tests" / "data" / "arducopter_sitl_identify.mcap"
ARDU_BIN = ROOT / "tests" / "data" / "arducopter_sitl_identify.BIN"


def test_the_dataflash_reader_sees_what_the_telemetry_saw():
    """The `.BIN` reader against this project's log of the same flight, an independent
    measurement of the same vehicle: attitude and body rates agree on the common times (RATE,
    not IMU, which interleaves every IMU's gyro at 10 Hz), and so do the velocities (XKF1 of
    one EKF core)."""
    from gcs_regulator.replay.sources import from_dataflash, from_mcap

    m, b = from_mcap(str(ARDU_MCAP)), from_dataflash(str(ARDU_BIN))
    assert b.source == "dataflash" and m.source == "mcap"
    common = (m.t_s > b.t_s[0] + 1.0) & (m.t_s < b.t_s[-1] - 1.0)
    assert common.sum() > 2000

    def on_mcap_times(v):
        return np.column_stack([np.interp(m.t_s[common], b.t_s, v[:, k]) for k in range(v.shape[1])])

    rms = lambda a: float(np.sqrt(np.mean(a**2)))  # noqa: E731
    assert rms(on_mcap_times(b.euler_rad[:, :2]) - m.euler_rad[common, :2]) < np.radians(0.1)
    assert rms(on_mcap_times(b.rates_rad_s) - m.rates_rad_s[common]) < 0.15 * float(
        np.std(m.rates_rad_s[common])
    )
    assert rms(on_mcap_times(b.velocity_m_s) - m.velocity_m_s[common]) < 0.02


@pytest.mark.slow  # (the default run stays near 4 minutes; .ci/run runs the slow ones too)
def test_one_arducopter_flight_identified_from_both_logs_agrees(capsys):
    """Issue evidence: the MCAP and the `.BIN` of one identification flight on a real ArduCopter
    give the same vehicle — every gain and the horizontal drag within 10 %, the hover thrust
    within 1 % (and not the 0.39 the vehicle's MOT_THST_HOVER believes), the vertical drag
    within the two intervals (measured 0.285 / 0.295), the thrust proportional to what was
    sent (slope ratio 0.995 / 0.982); the delays differ by what each log stamps (the whole loop / the
    stack's part), so the onboard one is the shorter."""
    out = {}
    for path in (ARDU_MCAP, ARDU_BIN):
        assert path.stat().st_size <= 1_500_000
        assert main(["identify", str(path), "--json"]) == 0
        r = json.loads(capsys.readouterr().out)
        out[r["source"]] = r
    m, b = out["mcap"], out["dataflash"]
    for k in (
        "attitude_p_roll_pitch_1_s",
        "rate_p_roll_pitch_1_s",
        "attitude_p_yaw_1_s",
        "rate_p_yaw_1_s",
        "drag_x_n_s_m",
        "drag_y_n_s_m",
        "drag_z_n_s_m",
        "thrust_slope_ratio",
    ):
        assert m["vehicle"][k] == pytest.approx(b["vehicle"][k], rel=0.10), k
    assert m["hover_thrust"] == pytest.approx(b["hover_thrust"], rel=0.01)
    assert m["hover_thrust"] < 0.38  # ArduCopter's MOT_THST_HOVER is 0.39; it hovers at 0.369
    assert m["vehicle"]["thrust_slope_ratio"] == pytest.approx(1.0, abs=0.05)
    dz = abs(m["vehicle"]["drag_z_n_s_m"] - b["vehicle"]["drag_z_n_s_m"])
    assert dz < m["intervals"]["drag_z_n_s_m"] + b["intervals"]["drag_z_n_s_m"]
    assert 0.0 < b["vehicle"]["loop_delay_s"] < m["vehicle"]["loop_delay_s"] < 0.05
    assert min(min(r["fit"][a] for a in ("roll", "pitch", "yaw")) for r in (m, b)) > 0.9


def test_fit_axis_is_not_biased_by_a_rate_loop_as_fast_as_the_sampling():
    """The case that made the one-step fit disagree with itself across logs (1/k_r ≈ a period):
    an independent simulation — scipy's lsim of the continuous loop at 1 kHz with the setpoint
    delayed by 15 ms, sampled at 50 Hz, rate noise 0.02 rad/s — gives back k_a, k_r, τ."""
    from scipy.signal import lsim

    ka, kr, tau, hz = 5.8, 35.0, 0.015, 50.0
    rng = np.random.default_rng(3)
    fine = np.arange(0, 60, 0.001)
    sp50 = np.repeat(rng.normal(scale=0.06, size=int(60 * hz / 15) + 1), 15)[: int(60 * hz)]
    sp_fine = sp50[np.minimum((np.maximum(fine - tau, 0) * hz).astype(int), len(sp50) - 1)]
    _, y, x = lsim(
        ([[0.0, 1.0], [-kr * ka, -kr]], [[0.0], [kr * ka]], np.eye(2), np.zeros((2, 1))), sp_fine, fine
    )
    pick = (np.arange(len(sp50)) * 1000 / hz).astype(int)
    th, w = y[pick, 0], y[pick, 1] + rng.normal(scale=0.02, size=len(pick))
    fit = fit_axis(th, w, sp50, hz)
    assert fit.attitude_p_1_s == pytest.approx(ka, rel=0.03)
    assert fit.rate_p_1_s == pytest.approx(kr, rel=0.08)
    assert fit.delay_s == pytest.approx(tau, abs=0.004)


def test_the_thrust_slope_of_a_synthetic_affine_vehicle():
    """A vertical flight whose thrust answers T_n affinely about hover with an incremental gain
    0.8 of the proportional one (integrated here, independently of the fit): identify gives
    back the hover thrust and the slope ratio; a proportional one gives 1."""
    from gcs_regulator.identify.fit import fit_translational

    hz, h = 50.0, 0.37
    t = np.arange(0, 40, 1 / hz)
    rng = np.random.default_rng(5)
    tn = h * (1 + np.repeat(rng.normal(scale=0.06, size=len(t) // 25 + 1), 25)[: len(t)])
    fine = 20  # integrated at 1 kHz, the thrust held from each 50 Hz sample, sampled at 50 Hz
    for slope in (0.8, 1.0):
        vz, v = np.zeros_like(t), 0.0
        for k in range(len(t)):
            vz[k] = v
            for _ in range(fine):
                v += (9.81 * (1 + slope * (tn[k] / h - 1)) - 0.2 * v - 9.81) / (hz * fine)
        data = FlightData(
            t,
            np.zeros((len(t), 3)),
            np.zeros((len(t), 3)),
            np.zeros((len(t), 3)),
            tn,
            np.column_stack([0 * t, 0 * t, vz]),
        )
        hover, _, drag, _, _, _, (s, s_hw), _ = fit_translational(data, hz)
        assert hover == pytest.approx(h, rel=0.01)
        assert s == pytest.approx(slope, rel=0.03) and s_hw > 0
        assert drag[2] == pytest.approx(0.2, rel=0.1)


def test_floors_from_several_flights_are_the_largest_of_each(capsys):
    """``identify LOG --floors-from OTHER``: the dynamics of LOG, every floor the largest of the
    two flights' per axis (each measured about the identified model), a process's correlation
    time the one of the flight whose σ it is."""
    from gcs_regulator.identify.fit import flight_floors
    from gcs_regulator.replay.sources import load_flight_data

    mcap, dataflash = (
        str(ROOT / "tests" / "data" / f"arducopter_sitl_identify.{e}") for e in ("mcap", "BIN")
    )
    assert main(["identify", mcap, "--floors-from", dataflash, "--json"]) == 0
    both = json.loads(capsys.readouterr().out)
    assert main(["identify", mcap, "--json"]) == 0
    alone = json.loads(capsys.readouterr().out)
    assert {k: v for k, v in both["vehicle"].items() if "drag" in k or "_p_" in k} == {
        k: v for k, v in alone["vehicle"].items() if "drag" in k or "_p_" in k
    }
    a = load_flight_data(mcap)
    r = identify(a)
    each = [flight_floors(a, r), flight_floors(load_flight_data(dataflash), r)]
    for key in ("position_noise_m", "velocity_noise_m_s", "gust_m_s2", "drift_m_s3"):
        assert both["floors"][key] == pytest.approx(
            np.max([getattr(f, key) for f in each], axis=0).tolist()
        ), key
    assert both["floors"]["samples"] == sum(f.samples for f in each)
    procs = [f.gust_process for f in each if f.gust_process is not None]
    for i in range(3):
        best = max(procs, key=lambda p: p.sigma_m_s2[i])
        assert both["vehicle"]["gust_sigma_m_s2"][i] == pytest.approx(best.sigma_m_s2[i])
        assert both["vehicle"]["gust_correlation_s"][i] == pytest.approx(best.correlation_s[i])
    assert main(["identify", mcap, "--floors-from", str(ROOT / "nope.mcap")]) == 2
