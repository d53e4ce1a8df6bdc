"""The brake before a blind hand-over (fly.brake) on the model's dead reckoning
(gcs_regulator.fly.dead_reckoning), and the built-in vehicle's lost position (sim.estimate)."""

from __future__ import annotations

import dataclasses
import math
import threading
import time

import numpy as np
import pytest

from gcs_regulator.fly.dead_reckoning import DeadReckoner
from gcs_regulator.fly.brake import Brake, TickHistory
from gcs_regulator.theory.vehicle import Vehicle
from sim.config import SimConfig
from sim.estimate import FAKE_FUSION_TAU_S, EstimateErrors

from simtools import vehicle_for_fly


def test_the_reckoning_is_the_closed_form_of_a_held_tilt_against_linear_drag():
    """Pitch θ, roll 0, yaw ψ, thrust T = m g / cos θ held: v̇ = g tan θ (cos ψ, sin ψ) − (k/m) v
    + d, so v(t) = v∞ + (v0 − v∞) e^{−kt/m} and p the integral of it."""
    veh = Vehicle(drag_x_n_s_m=0.3, drag_y_n_s_m=0.3, drag_quadratic_n_s2_m2=0.0)
    m, g = veh.mass_kg, veh.gravity_m_s2
    theta, psi, d = math.radians(8.0), math.radians(30.0), np.array([0.05, -0.02, 0.0])
    x0 = np.zeros(12)
    x0[1], x0[3] = 1.2, -0.4
    r = DeadReckoner(veh.as_array(), x0, 0.0, d)
    att = np.zeros(12)
    att[8], att[10] = theta, psi
    thrust = m * g / math.cos(theta)
    t = 1.7
    for tk in np.arange(0.02, t + 1e-9, 0.02):  # ticks at 50 Hz
        x = r.advance(tk, att, thrust)
    k = 0.3 / m
    acc = g * math.tan(theta) * np.array([math.cos(psi), math.sin(psi)]) + d[:2]
    v0, vinf = np.array([1.2, -0.4]), acc / k
    v = vinf + (v0 - vinf) * math.exp(-k * t)
    p = vinf * t + (v0 - vinf) * (1 - math.exp(-k * t)) / k
    assert np.allclose([x[1], x[3]], v, atol=1e-9) and np.allclose([x[0], x[2]], p, atol=1e-9)
    assert np.allclose(r.acceleration_m_s2, k * (vinf - v), atol=1e-9)  # v̇ = k (v∞ − v)
    assert x[8] == theta  # the attitude is the measured one


def test_the_brake_reckons_from_the_tick_before_the_fault_was_seen():
    """Ticks 0.02 s apart, the fault seen TRUST_MARGIN_S after 0.701 s: the reckoning starts from
    the tick at 0.70 s, whatever the later (corrupted) ticks say of p, v, and carries it level
    against the linear drag to the last tick (1.18 s)."""
    from gcs_regulator.fly.brake import HANDOVER_S, TRUST_MARGIN_S

    veh = Vehicle(drag_quadratic_n_s2_m2=0.0)
    h = TickHistory(50.0)
    for i in range(60):
        x = np.zeros(12)
        t = i * 0.02
        good = t < 0.71
        x[0], x[1] = (0.5 * t, 0.5) if good else (0.0, 0.0)  # after the loss: "at rest"
        h.add(t, t, x, veh.mass_kg * veh.gravity_m_s2, np.zeros(3) if good else np.array([9.0, 9.0, 9.0]))
    b = Brake(veh.as_array(), h, 0.701 + TRUST_MARGIN_S)
    assert np.all(b.d_hat_m_s2 == 0.0)  # the disturbance estimate of the trusted tick, not the corrupted one
    assert not b.stopping
    b.stop("GPS fix lost", 1.18, np.zeros(12))
    assert b.start_speed_m_s == pytest.approx(
        0.5 * math.exp(-veh.drag_x_n_s_m / veh.mass_kg * (1.18 - 0.7)), rel=1e-6
    )
    assert b.done(1.18) is None and b.done(1.18 + HANDOVER_S - 0.01) is None
    assert "braked" in b.done(1.18 + HANDOVER_S)  # at the latest HANDOVER_S after the fault was seen


def test_the_brake_comes_down_to_its_handover_height_and_hands_over_at_rest_and_low():
    """Stopped at 2.0 m over ground at 0.1 m: the reference height falls at DESCENT_M_S (with
    its rate) to HANDOVER_AGL_M over the ground and stays; the hand-over comes once the vehicle
    is at rest and no longer accelerating, or HANDOVER_S after the fault was seen.  A flight that started
    in the air holds its height."""
    from gcs_regulator.fly.brake import DESCENT_M_S, HANDOVER_AGL_M, HANDOVER_S

    veh = Vehicle(drag_quadratic_n_s2_m2=0.0)
    h = TickHistory(50.0)
    for i in range(10):
        h.add(i * 0.02, i * 0.02, np.zeros(12), veh.mass_kg * veh.gravity_m_s2, np.zeros(3))
    b = Brake(veh.as_array(), h, 0.18 + 0.3, ground_z_m=0.1)
    x = np.zeros(12)
    x[4] = 2.0
    b.stop("GPS fix lost", 0.5, x)
    w = np.zeros(16)
    for t in (0.5, 1.0, 2.5, 3.0, 4.0):
        ref = b.reference(x, w, t)
        z = max(2.0 - DESCENT_M_S * (t - 0.5), 0.1 + HANDOVER_AGL_M)
        assert ref[8] == pytest.approx(z) and ref[9] == (-DESCENT_M_S if z > 0.1 + HANDOVER_AGL_M else 0.0)
    assert "at 1.9 m" in b.done(1.0, 2.0)  # at rest (reckoned speed and acceleration 0)
    pushed = TickHistory(50.0)  # level, but d̂ = 0.2 m/s²: slow yet still accelerating
    for i in range(10):
        pushed.add(
            i * 0.02, i * 0.02, np.zeros(12), veh.mass_kg * veh.gravity_m_s2, np.array([0.2, 0.0, 0.0])
        )
    p = Brake(veh.as_array(), pushed, 0.0 + 0.3, ground_z_m=0.1)  # trusted tick 0: reckoned over 0.18 s
    p.stop("GPS fix lost", 0.18, x)
    assert p.reckoner.horizontal_speed_m_s < 0.05 and p.done(1.0, 2.0) is None
    assert "braked" in p.done(0.18 + HANDOVER_S, 1.5)  # the deadline, however it moves
    air = Brake(veh.as_array(), h, 0.18 + 0.3)
    air.stop("GPS fix lost", 0.5, x)
    assert air.reference(x, w, 3.0)[8] == 2.0 and "braked" in air.done(0.6, 2.0)


def test_the_reckoning_starts_from_the_gps_receivers_velocity_of_the_last_fix():
    """The estimate says 0.3 m/s while the receiver's fixes (5 Hz) said 0.5: the reckoning starts
    at the last fix before the trusted tick, with the receiver's velocity, and carries it against
    the linear drag from there; without fixes it starts from the estimate's velocity."""
    from gcs_regulator.fly.brake import TRUST_MARGIN_S

    veh = Vehicle(drag_quadratic_n_s2_m2=0.0)
    hover = veh.mass_kg * veh.gravity_m_s2
    k = veh.drag_x_n_s_m / veh.mass_kg
    with_gps, without = TickHistory(50.0), TickHistory(50.0)
    for i in range(60):
        t = i * 0.02
        x = np.zeros(12)
        x[1] = 0.3
        gps = np.array([0.5, 0.0]) if i % 10 == 0 else None  # a fix every 0.2 s
        with_gps.add(t, t, x, hover, np.zeros(3), gps)
        without.add(t, t, x, hover, np.zeros(3))
    b = Brake(veh.as_array(), with_gps, 0.75 + TRUST_MARGIN_S)  # trusted tick 0.74 s, last fix at 0.60 s
    assert b.from_gps and b.trusted_age_s == pytest.approx(1.18 - 0.60)
    b.stop("GPS fix lost", 1.18, np.zeros(12))
    assert b.start_speed_m_s == pytest.approx(0.5 * math.exp(-k * (1.18 - 0.60)), rel=1e-6)
    plain = Brake(veh.as_array(), without, 0.75 + TRUST_MARGIN_S)
    plain.stop("GPS fix lost", 1.18, np.zeros(12))
    assert not plain.from_gps
    assert plain.start_speed_m_s == pytest.approx(0.3 * math.exp(-k * (1.18 - 0.74)), rel=1e-6)


def test_a_lost_position_reports_the_vehicle_coming_to_rest_while_it_coasts():
    e = EstimateErrors(SimConfig(), np.random.default_rng(0))
    x = np.zeros(12)
    x[1] = 1.0
    e.lose_position(1000, x)
    for ms in range(1000, 3001, 20):  # the truth coasts at 1 m/s
        x[0] = (ms - 1000) / 1000.0
        rep = e.reported(x, ms)
    assert rep[1] == pytest.approx(math.exp(-2.0 / FAKE_FUSION_TAU_S))
    assert rep[0] < 0.55 and x[0] == 2.0  # the estimate stopped after ≈ τ of the 2 m coasted


@pytest.mark.network
def test_a_lost_fix_mid_mission_is_braked_before_the_blind_landing(tmp_path):
    """The built-in vehicle loses its fix mid-mission: its estimate soon says "at rest" (as
    PX4's EKF2 does) and its land is blind.  fly flies on the dead reckoning from the moment
    the fault shows, brakes on it once it persists, and hands over to LAND nearly at rest in the
    truth, and the blind landing coasts less than 0.3 m (from the speed it had at the loss it
    would coast that speed × the landing's seconds)."""
    from gcs_regulator.cli import main

    seen = {}
    plain = tmp_path / "plain.toml"  # a vehicle file: no unidentified PX4's floors assumed
    plain.write_text("[vehicle]\nmass_kg = 1.0\n")
    with vehicle_for_fly(speed=4.0, autopilot="builtin") as (url, veh):
        stop = threading.Event()

        def watch():
            while not stop.is_set():
                # the fault once the vehicle moves: mid-mission whatever the set-up took
                if "injected" not in seen and veh.armed and float(np.hypot(veh.x[1], veh.x[3])) > 0.3:
                    seen["injected"] = veh.t
                    veh.config = dataclasses.replace(veh.config, faults=(("gps", 0.0),))
                if veh.lost_position_at is not None and "lost" not in seen:
                    seen["lost"] = float(np.hypot(veh.x[1], veh.x[3]))
                if veh.mode == "LAND" and "land" not in seen:
                    seen["land"] = float(np.hypot(veh.x[1], veh.x[3]))
                    seen["at"] = veh.x[[0, 2]].copy()
                time.sleep(0.002)

        th = threading.Thread(target=watch, daemon=True)
        th.start()
        rc = main(
            ["fly", "missions/short_hop.toml", "--connect", url, "--set-params", "--json",
             "--vehicle", str(plain), "--log", str(tmp_path / "gps.mcap")]
        )  # fmt: skip
        deadline = time.monotonic() + 30
        while veh.armed and time.monotonic() < deadline:
            time.sleep(0.05)
        stop.set()
        th.join(2)
        assert veh.lost_position_at is not None, "the fault never came"
        blind = float(np.hypot(*(veh.x[[0, 2]] - seen["at"])))
    assert rc == 3 and not veh.armed
    assert seen["lost"] > 0.2, seen  # the fault came while the vehicle moved
    assert seen["land"] < 0.15 and seen["land"] < 0.5 * seen["lost"], (
        seen
    )  # handed over nearly at rest in the truth
    assert blind < 0.3, (blind, seen)  # the blind landing coasts little
