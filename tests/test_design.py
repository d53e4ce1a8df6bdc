import json

import numpy as np
import pytest
from hypothesis import given, settings, strategies as st
from numpy.testing import assert_allclose

from gcs_regulator.cli import main
from gcs_regulator.theory.design import design, paper_gain, solve_francis
from gcs_regulator.errors import DesignError
from gcs_regulator.theory.exosystem import chain_exosystem
from gcs_regulator.theory.plants import attitude_plant, make_plant, rotor_plant
from gcs_regulator.theory.vehicle import Vehicle


def test_paper_pi_gamma_corrected(paper_design):
    g = 9.81
    Pi = np.zeros((12, 16))
    for i, j in [(1, 1), (2, 2), (3, 5), (4, 6), (5, 9), (6, 10), (11, 13), (12, 14)]:
        Pi[i - 1, j - 1] = 1.0
    Pi[6, 6] = Pi[7, 7] = -1 / g
    Pi[8, 2] = Pi[9, 3] = 1 / g
    assert_allclose(paper_design.Pi, Pi, atol=1e-12)
    Gam = np.zeros((4, 16))
    u0 = Vehicle().hover_rotor_speed_rad_s
    Gam[:, 10] = 1 / (4 * 2 * 54.2e-6 * u0)  # thrust channel: z'' = 4 B(6,1) u
    Gam[:, 14] = np.array([1, -1, 1, -1]) / (4 * 2 * 1.1e-6 * u0 / 14.2e-3)
    assert_allclose(paper_design.Gamma, Gam, rtol=1e-10, atol=1e-12)
    assert_allclose(paper_design.Gamma[0, [10, 14]], [10.8419, 7.5858], atol=5e-5)


def test_paper_gain_slowest_eigenvalue(paper_design):
    assert paper_design.alpha == pytest.approx(0.786, abs=5e-4)
    assert paper_gain().shape == (4, 12)


@pytest.mark.parametrize("plant", ["rotor", "attitude"])
@pytest.mark.parametrize(
    "vehicle",
    [Vehicle(), Vehicle(mass_kg=1.7, inertia_xx_kg_m2=0.02, inertia_zz_kg_m2=0.03, arm_length_m=0.3)],
)
def test_francis_residuals_and_default_alpha(plant, vehicle):
    d = design(make_plant(plant, vehicle))
    assert d.residuals["sylvester"] < 1e-9 and d.residuals["output"] < 1e-9
    A, B, C = d.plant.A, d.plant.B, d.plant.C
    assert np.linalg.norm(A @ d.Pi + B @ d.Gamma - d.Pi @ d.S) < 1e-9
    assert np.linalg.norm(C @ d.Pi - d.Q) < 1e-12
    assert_allclose(d.L, d.Gamma + d.K @ d.Pi)
    assert d.alpha >= 1.0


def test_francis_agrees_with_kronecker_solve():
    """Independent: the plain (n+m)r Kronecker system."""
    p = attitude_plant()
    S, Q = chain_exosystem()
    n, m, r = 12, 4, 16
    M = np.block(
        [
            [np.kron(np.eye(r), p.A) - np.kron(S.T, np.eye(n)), np.kron(np.eye(r), p.B)],
            [np.kron(np.eye(r), p.C), np.zeros((4 * r, m * r))],
        ]
    )
    rhs = np.concatenate([np.zeros(n * r), Q.flatten(order="F")])
    sol = np.linalg.solve(M, rhs)
    sol_s = solve_francis(p.A, p.B, p.C, S, Q)
    assert_allclose(sol_s.Pi, sol[: n * r].reshape((n, r), order="F"), atol=1e-10)
    assert_allclose(sol_s.Gamma, sol[n * r :].reshape((m, r), order="F"), atol=1e-10)


def test_francis_general_exosystem_via_schur():
    """A non-triangular S (an oscillator) goes through the Schur path."""
    p = rotor_plant()
    S = np.kron(np.eye(4), np.array([[0.0, 1.0], [-4.0, 0.0]]))
    Q = np.zeros((4, 8))
    Q[np.arange(4), np.arange(4) * 2] = 1
    sol = solve_francis(p.A, p.B, p.C, S, Q)
    assert np.linalg.norm(p.A @ sol.Pi + p.B @ sol.Gamma - sol.Pi @ S) < 1e-9


def test_transmission_zero_at_origin_refused():
    A = np.array([[0.0, 1.0], [-1.0, -1.0]])
    B = np.array([[0.0], [1.0]])
    C = np.array([[0.0, 1.0]])  # G(s) = s / (s^2 + s + 1): zero at s = 0
    S, Q = chain_exosystem(1, 2)
    with pytest.raises(DesignError, match=r"lambda = 0"):
        solve_francis(A, B, C, S, Q)


def test_non_hurwitz_gain_refused():
    with pytest.raises(DesignError, match="eigenvalues with Re >= 0"):
        design(rotor_plant(), K=np.zeros((4, 12)))


def test_lqr_equals_python_control():
    import control

    from gcs_regulator.theory.design import DEFAULT_LQR

    for name in ("rotor", "attitude"):
        p = make_plant(name)
        w = DEFAULT_LQR[name]
        k, _, _ = control.lqr(p.A + w["alpha"] * np.eye(12), p.B, np.diag(w["q"]), np.diag(w["r"]))
        assert_allclose(design(p).K, k, rtol=1e-7, atol=1e-9)


def test_place_puts_poles_where_asked():
    poles = -np.linspace(1.0, 3.2, 12)
    d = design(rotor_plant(), "place", poles=poles)
    assert_allclose(np.sort(d.eigenvalues.real), np.sort(poles), rtol=1e-6)


@st.composite
def stabilisable_systems(draw):
    n = draw(st.integers(2, 6))
    m = draw(st.integers(1, 3))
    seed = draw(st.integers(0, 2**31 - 1))
    order = draw(st.integers(1, 4))
    rng = np.random.default_rng(seed)
    A = rng.normal(size=(n, n))
    B = rng.normal(size=(n, m))
    C = rng.normal(size=(m, n))
    return A, B, C, order


@settings(max_examples=60, deadline=None)
@given(stabilisable_systems())
def test_property_francis_residuals_vanish(sys_):
    A, B, C, order = sys_
    p = C.shape[0]
    S, Q = chain_exosystem(p, order)
    try:
        sol = solve_francis(A, B, C, S, Q)
    except DesignError:
        return  # resonant or singular: refused, which is allowed
    scale = max(1.0, np.linalg.norm(sol.Pi), np.linalg.norm(sol.Gamma))
    assert np.linalg.norm(A @ sol.Pi + B @ sol.Gamma - sol.Pi @ S) <= 1e-8 * scale
    assert np.linalg.norm(C @ sol.Pi - Q) <= 1e-8 * scale


def test_cli_design_json(capsys):
    assert main(["design", "--plant", "rotor", "--gain", "paper", "--json"]) == 0
    out = json.loads(capsys.readouterr().out)
    for key in ("A", "B", "C", "K", "S", "Q", "Pi", "Gamma", "L", "eigenvalues", "alpha", "residuals"):
        assert key in out
    assert np.array(out["K"]).shape == (4, 12)
    assert np.array(out["L"]).shape == (4, 16)
    assert out["alpha"] == pytest.approx(0.786258, abs=1e-6)
    assert_allclose(np.array(out["A"])[3, 6], -9.81)


def test_cli_design_table(capsys):
    assert main(["design"]) == 0
    out = capsys.readouterr().out
    assert "alpha =" in out and "Pi(1,1) =  1" in out


@pytest.mark.parametrize(
    "content,msg",
    [
        ("[vehicle]\nmass_kg = -1\n", "mass_kg"),
        ("[vehicle]\nmass = 1\n", "unknown key 'mass'"),
        ("[vehicle]\nmass_kg = nan\n", "mass_kg"),
        ("[vehicel]\n", "unknown table 'vehicel'"),
        ("[vehicle\n", "not valid TOML"),
    ],
)
def test_cli_design_bad_vehicle_file(tmp_path, capsys, content, msg):
    f = tmp_path / "v.toml"
    f.write_text(content)
    assert main(["design", "--vehicle", str(f)]) == 2
    err = capsys.readouterr().err
    assert msg in err and str(f) in err and err.count("\n") == 1


def test_cli_paper_gain_needs_rotor(capsys):
    assert main(["design", "--plant", "attitude", "--gain", "paper"]) == 2
    assert "rotor" in capsys.readouterr().err
