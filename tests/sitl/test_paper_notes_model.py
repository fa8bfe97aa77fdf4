"""paper-notes items 1-4 (Eq. 1) and 10-11 (Table 1): each test passes on the corrected model in
sitl.dynamics and fails on the form the paper prints (transcribed here, one typo at a time)."""

from __future__ import annotations

from dataclasses import replace
from math import cos, sin

import numpy as np
import pytest

from quadlink.sitl.dynamics import State, eq1_rhs, rotational_energy
from quadlink.sitl.integrate import rk4_step


def printed_eq1_rhs(s, U1, U2, U3, U4, w_r, d, p, typos):
    """Eq. 1 with the typos of the items in `typos` put back (paper.md as printed)."""
    x, y, z, phi, theta, psi, xd, yd, zd, phid, thetad, psid = s
    m, Ix, Iy, Iz, Jr, l = p.m, p.Ix, p.Iy, p.Iz, p.Jr, p.l
    cph, sph, cth, sth, cps, sps = cos(phi), sin(phi), cos(theta), sin(theta), cos(psi), sin(psi)
    xdd = U1 / m * (cph * sth * cps + sph * sps) - p.k1 / m * xd + d[0]
    if 1 in typos:  # the x term repeated
        ydd = U1 / m * (cph * cps * sth + sph * sps) - p.k2 / m * yd + d[1]
    else:
        ydd = U1 / m * (cph * sth * sps - sph * cps) - p.k2 / m * yd + d[1]
    zdd = U1 / m * cph * cth - p.g - p.k3 / m * zd + d[2]
    gyro_roll = Jr * w_r / Ix if 2 in typos else Jr / Ix * thetad * w_r
    gyro_pitch = phid * Jr * w_r / Ix if 2 in typos else Jr / Iy * phid * w_r
    coupling_pitch = thetad * psid if 3 in typos else phid * psid
    I5, I6 = (Ix, Ix) if 4 in typos else (Iy, Iz)
    phidd = thetad * psid * (Iy - Iz) / Ix + gyro_roll + l * U2 / Ix - l * p.k4 / Ix * phid
    thetadd = coupling_pitch * (Iz - Ix) / Iy - gyro_pitch + l * U3 / Iy - l * p.k5 / I5 * thetad
    psidd = thetad * phid * (Ix - Iy) / Iz + p.C * U4 / Iz - l * p.k6 / I6 * psid
    return (xd, yd, zd, phid, thetad, psid, xdd, ydd, zdd, phidd, thetadd, psidd)


def corrected(s, U1, U2, U3, U4, w_r, d, p):
    return eq1_rhs(s, U1, U2, U3, U4, w_r, d, p)


def fly(rhs, s, U, w_r, p, t_end, h=1e-3):
    f = lambda t, y: rhs(y, *U, w_r, (0.0, 0.0, 0.0), p)  # noqa: E731
    for k in range(round(t_end / h)):
        s = rk4_step(f, k * h, s, h)
    return State(*s)


def test_transcription_without_typos_is_the_corrected_model(table1):
    rng = np.random.default_rng(1)
    for _ in range(20):
        s = tuple(rng.normal(size=12))
        U = tuple(rng.normal(size=4))
        args = (s, *U, 700.0, (0.1, 0.2, 0.3), table1)
        assert printed_eq1_rhs(*args, typos=()) == pytest.approx(corrected(*args), rel=1e-12)


def yaw_covariance_holds(rhs, p) -> bool:
    """Rotating the vehicle by delta about z rotates its thrust acceleration by delta."""
    rng = np.random.default_rng(2)
    for _ in range(20):
        phi, theta, psi, delta = rng.uniform(-1, 1, size=4)
        a0 = rhs((0, 0, 0, phi, theta, psi, 0, 0, 0, 0, 0, 0), 5.0, 0, 0, 0, 0, (0, 0, 0), p)
        a1 = rhs(
            (0, 0, 0, phi, theta, psi + delta, 0, 0, 0, 0, 0, 0), 5.0, 0, 0, 0, 0, (0, 0, 0), p
        )
        rot = (cos(delta) * a0[6] - sin(delta) * a0[7], sin(delta) * a0[6] + cos(delta) * a0[7])
        if not np.allclose(rot, a1[6:8], atol=1e-12):
            return False
    return True


def test_note1_thrust_turns_with_yaw(table1):
    """Item 1: the y row as printed repeats the x row, so the thrust does not turn with psi."""
    assert yaw_covariance_holds(corrected, table1)
    assert not yaw_covariance_holds(lambda *a: printed_eq1_rhs(*a, typos=(1,)), table1)


def test_note1_pitch_at_yaw_90_moves_along_y(table1):
    """With psi = pi/2 a nose-down pitch (theta > 0) accelerates along +y, not +x."""
    s = (0, 0, 0, 0.0, 0.2, np.pi / 2, 0, 0, 0, 0, 0, 0)
    a = corrected(s, 5.0, 0, 0, 0, 0, (0, 0, 0), table1)
    assert a[6] == pytest.approx(0.0, abs=1e-12)
    assert a[7] == pytest.approx(5.0 / table1.m * sin(0.2), rel=1e-12)


def energy_drift(rhs, p, w_r) -> float:
    s0 = State(phi_dot=1.0, theta_dot=-2.0, psi_dot=0.5)
    s = fly(rhs, s0, (0.0, 0.0, 0.0, 0.0), w_r, p, 2.0)
    return abs(rotational_energy(s, p) / rotational_energy(s0, p) - 1.0)


@pytest.mark.parametrize("w_r", [0.0, 800.0])
def test_notes2_3_gyroscopic_and_coupling_terms_do_no_work(table1_no_drag, w_r):
    """Items 2 and 3: without drag and inputs, E = (Ix p^2 + Iy q^2 + Iz r^2)/2 is conserved."""
    assert energy_drift(corrected, table1_no_drag, w_r) < 1e-9


def test_note2_printed_gyroscopic_term_does_work(table1_no_drag):
    assert energy_drift(lambda *a: printed_eq1_rhs(*a, typos=(2,)), table1_no_drag, 800.0) > 0.1


def test_note3_printed_pitch_coupling_does_work(table1_no_drag):
    assert energy_drift(lambda *a: printed_eq1_rhs(*a, typos=(3,)), table1_no_drag, 0.0) > 0.1


def decay_time_constant(rhs, p, axis: int) -> float:
    """Fit tau of a free rate decaying from 1 rad/s on `axis` (9: phi, 10: theta, 11: psi)."""
    s0 = [0.0] * 12
    s0[axis] = 1.0
    s = fly(rhs, tuple(s0), (0.0, 0.0, 0.0, 0.0), 0.0, p, 0.2)
    return -0.2 / np.log(s[axis])


def test_note4_yaw_drag_decays_with_Iz_over_l_k6(table1):
    tau = table1.Iz / (table1.l * table1.k6)  # 0.326 s
    assert decay_time_constant(corrected, table1, 11) == pytest.approx(tau, rel=1e-6)
    assert decay_time_constant(
        lambda *a: printed_eq1_rhs(*a, typos=(4,)), table1, 11
    ) == pytest.approx(table1.Ix / (table1.l * table1.k6), rel=1e-6)  # 0.180 s


def test_note4_pitch_drag_decays_with_Iy_over_l_k5(table1):
    p = replace(table1, Iy=2 * table1.Ix)  # Table 1 has Ix = Iy, which hides the typo
    tau = p.Iy / (p.l * p.k5)
    assert decay_time_constant(corrected, p, 10) == pytest.approx(tau, rel=1e-6)
    assert decay_time_constant(lambda *a: printed_eq1_rhs(*a, typos=(4,)), p, 10) != pytest.approx(
        tau, rel=0.1
    )


def test_note10_table1_units_and_printed_values(table1):
    """Item 10: kt in N/(rad/s)^2 (a force), kb in N m/(rad/s)^2; the printed values kept."""
    from dataclasses import fields

    units = {f.name: f.metadata["unit"] for f in fields(table1)}
    assert units["kt"] == "N/(rad/s)^2" and units["kb"] == "N m/(rad/s)^2"
    assert (table1.kt, table1.kb) == (2.980e-6, 3.357e-7)
    # A force balance only works with kt a force coefficient: 4 kt w^2 = m g at about 620 rad/s.
    assert 4 * table1.kt * 620.3**2 == pytest.approx(table1.m * table1.g, rel=1e-3)
