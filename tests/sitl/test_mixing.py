"""Eq. 2 and its inverse; Eq. 3; the rotor layout read off Eq. 2."""

from __future__ import annotations

import numpy as np
import pytest
from hypothesis import given
from hypothesis import strategies as st

from quadlink.sitl.mixing import (
    QUAD_X,
    inputs_from_rotor_speeds,
    mixing_matrix,
    rotor_speeds_squared,
    w_r_of,
)
from quadlink.sitl.params import Table1

P = Table1()
speeds = st.floats(min_value=0.0, max_value=1200.0)


@given(st.tuples(speeds, speeds, speeds, speeds))
def test_mixing_then_inverse_is_the_identity(w):
    U = inputs_from_rotor_speeds(w, P)
    w2 = rotor_speeds_squared(*U, P)
    assert w2 == pytest.approx([v * v for v in w], rel=1e-9, abs=1e-6)


@given(st.tuples(speeds, speeds, speeds, speeds))
def test_rows_match_the_matrix_of_eq2(w):
    B = mixing_matrix(P)
    assert inputs_from_rotor_speeds(w, P) == pytest.approx(B @ np.square(w), rel=1e-12, abs=1e-15)


def test_inverse_is_the_matrix_inverse():
    B = mixing_matrix(P)
    U = (5.0, 0.1, -0.05, 0.01)
    assert rotor_speeds_squared(*U, P) == pytest.approx(np.linalg.solve(B, U), rel=1e-12)


def test_equal_speeds_give_pure_thrust_and_no_gyroscopic_speed():
    U = inputs_from_rotor_speeds((700.0,) * 4, P)
    assert U[1:] == (0.0, 0.0, 0.0)
    assert w_r_of((700.0,) * 4) == 0.0


def test_layout_rotor1_raises_plus_y_rotor4_raises_minus_x():
    """More thrust on rotor 1 rolls positive (+y side up); on rotor 4 pitches positive."""
    base = (600.0,) * 4
    U_roll = inputs_from_rotor_speeds((650.0, 600.0, 600.0, 600.0), P)
    U_pitch = inputs_from_rotor_speeds((600.0, 600.0, 600.0, 650.0), P)
    assert U_roll[1] > 0.0 and U_roll[2] == 0.0
    assert U_pitch[2] > 0.0 and U_pitch[1] == 0.0
    assert inputs_from_rotor_speeds(base, P)[1:] == (0.0, 0.0, 0.0)


@given(st.tuples(speeds, speeds, speeds, speeds))
def test_quad_x_mixing_then_inverse_is_the_identity(w):
    U = inputs_from_rotor_speeds(w, P, QUAD_X)
    assert rotor_speeds_squared(*U, P, QUAD_X) == pytest.approx([v * v for v in w], rel=1e-9,
                                                                abs=1e-6)  # fmt: skip
    assert pytest.approx(mixing_matrix(P, QUAD_X) @ np.square(w), rel=1e-12, abs=1e-15) == U


def test_quad_x_in_px4_numbering():
    """Motor 1 front-right CCW, 2 rear-left CCW, 3 front-left CW, 4 rear-right CW."""
    base = 600.0
    boost = [inputs_from_rotor_speeds(tuple(650.0 if j == i else base for j in range(4)), P,
                                      QUAD_X) for i in range(4)]  # fmt: skip
    sign = [tuple(int(np.sign(u)) for u in U[1:]) for U in boost]
    # (roll, pitch, yaw) in the paper's frame: roll > 0 lifts the left side, pitch > 0 lowers
    # the nose, yaw > 0 is the reaction of a clockwise rotor.
    assert sign == [(-1, -1, -1), (1, 1, -1), (1, -1, 1), (-1, 1, 1)]
    # The lever arm about each axis is l / sqrt(2): a 45-degree arm.
    d = inputs_from_rotor_speeds((650.0, base, base, base), P, QUAD_X)[1]
    assert d == pytest.approx(-P.kt * (650.0**2 - base**2) / np.sqrt(2))
    assert w_r_of((1.0, 2.0, 3.0, 4.0), QUAD_X) == -1.0 - 2.0 + 3.0 + 4.0
