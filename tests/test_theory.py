"""The paper's misprints that docs/theory.md lists and no other test pins down."""

from __future__ import annotations

import numpy as np
from numpy.testing import assert_allclose

from conftest import X01
from gcs_regulator.theory.plants import rotor_plant
from gcs_regulator.theory.vehicle import Vehicle


def test_output_matrix_selects_x_y_z_psi():
    """C(1,1) = C(2,3) = C(3,5) = C(4,11) = 1 — the paper prints C(1,3) for the y row."""
    C = np.zeros((4, 12))
    C[0, 0] = C[1, 2] = C[2, 4] = C[3, 10] = 1.0
    assert_allclose(rotor_plant().C, C, atol=0)


def test_roll_chain_has_its_integrator():
    """A(7,8) = 1 (φ̇ integrates to φ), which the paper omits from its list."""
    assert rotor_plant().A[6, 7] == 1.0


def test_yaw_torque_carries_no_arm_length():
    """B(12, ·) = 2 d u0 / I_zz = 0.0330 (printed) — with the arm length of eq. (4) it would be 0.0079."""
    v = Vehicle()
    b12 = abs(rotor_plant().B[11, 0])
    assert_allclose(
        b12, 2 * v.drag_coefficient_n_m_s2 * v.hover_rotor_speed_rad_s / v.inertia_zz_kg_m2, rtol=1e-12
    )
    assert abs(b12 - 0.0330) < 6e-5 and abs(b12 * v.arm_length_m - 0.0330) > 0.02


def test_start_error_of_the_example(paper_mission, paper_design):
    """‖C (x01 − Π w01)‖ = 6.083 with x01 = [9 0 7 0 −1 0 0 0 0 0 1 0] and the corrected w01."""
    e = paper_design.plant.C @ (X01 - paper_design.Pi @ paper_mission.exosystem().w0[0])
    assert abs(np.linalg.norm(e) - 6.083) < 5e-4


def test_fourth_jump_vectors_are_not_copies_of_the_third(paper_mission):
    """The paper prints y(90), z(90) and x(90)'s last entry as copies of the j = 3 values;
    the segment from P4 = (9, 1, 5) starts there, not at P3 = (0, −10, 0)."""
    w0 = paper_mission.exosystem().w0
    assert_allclose(w0[3][[0, 4, 8]], [9, 1, 5], atol=1e-12)
    assert not np.allclose(w0[3][4:12], w0[2][4:12])
    assert w0[3][3] != w0[2][3]
