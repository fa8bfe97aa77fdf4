"""Offboard attitude setpoints (SET_ATTITUDE_TARGET) flown by each law's own attitude loop on
the Eq. 1 plant, the position laws standing aside: the attitude is reached, body rates are
tracked, and the thrust asked is the thrust flown."""

from __future__ import annotations

import math

import pytest

from quadlink.config import Config
from quadlink.controller import modes, shaping
from quadlink.controller.flight import attitude_step, make_laws
from quadlink.sitl.disturbances import make_disturbance
from quadlink.sitl.dynamics import State
from quadlink.sitl.plant import plant_advance

CFG = Config()
P = CFG.plant
HOVER = P.m * P.g / (4.0 * P.kt * CFG.rotor.omega_max**2)  # thrust over its maximum
HOVER_AT_5 = State(z=5.0)


def fly(kind: str, angles, rates, thrust, t_end: float, start: State = HOVER_AT_5):
    """States every control period from `start` (a level hover at 5 m), the attitude setpoint
    held, shaped as the vehicle shapes it (modes.follow_attitude) and flown by attitude_step."""
    laws = make_laws(kind, CFG.nominal, CFG.gains, CFG.pid, CFG.rotor)
    d = make_disturbance(CFG.disturbance, P, "none")
    dt_us = CFG.sim.control_dt_us
    s, w = start, (0.0,) * 4
    w_prev = (math.sqrt(P.m * P.g / (4.0 * P.kt)),) * 4
    v, _ = modes.offboard(modes.Vehicle(armed=True, landed=False), s)
    sp = modes.AttitudeSetpoint(angles, rates, thrust)
    rows = []
    for k in range(round(t_end * 1e6 / dt_us)):
        v = modes.follow_attitude(v, sp, s, dt_us * 1e-6, CFG.gains.attitude_filter_wn)
        out = attitude_step(laws, s, *v.attitude_ref, thrust, w_prev)
        w_prev = out.w
        s, w = plant_advance(s, w, out.w, k * dt_us, CFG.sim.physics_dt_us, CFG.sim.substeps,
                             P, CFG.rotor, d)  # fmt: skip
        rows.append(s)
    return rows


def test_the_hover_thrust_is_the_readmes():
    assert abs(HOVER - 0.385) < 0.0005


@pytest.mark.parametrize("kind", ["hybrid", "pid"])
def test_an_attitude_is_reached_and_the_tilted_thrust_holds_the_weight(kind):
    target = (math.radians(10.0), math.radians(-5.0), math.radians(30.0))
    thrust = HOVER / (math.cos(target[0]) * math.cos(target[1]))
    rows = fly(kind, target, (0.0, 0.0, 0.0), thrust, 12.0)
    s = rows[-1]
    assert max(abs(s[3 + i] - target[i]) for i in range(3)) < math.radians(0.5)
    assert abs(s[8]) < 0.2  # the vertical thrust balances the weight (drag aside)
    # Over the last second the vehicle accelerates where the attitude points the thrust,
    # R (0, 0, U1) / m with U1 / m = g / (cos phi cos theta) (Eq. 1, paper-notes 1), less the
    # drag at the mean velocity.
    phi, theta, psi = target
    u1_m = P.g / (math.cos(phi) * math.cos(theta))
    ex = (math.cos(phi) * math.sin(theta) * math.cos(psi) + math.sin(phi) * math.sin(psi)) * u1_m
    ey = (math.cos(phi) * math.sin(theta) * math.sin(psi) - math.sin(phi) * math.cos(psi)) * u1_m
    v0, v1 = rows[-251], rows[-1]
    ax, ay = v1[6] - v0[6], v1[7] - v0[7]  # over 250 periods: 1 s
    assert ax == pytest.approx(ex - P.k1 / P.m * (v0[6] + v1[6]) / 2, abs=0.05)
    assert ay == pytest.approx(ey - P.k2 / P.m * (v0[7] + v1[7]) / 2, abs=0.05)


@pytest.mark.parametrize("kind", ["hybrid", "pid"])
def test_a_yaw_rate_is_tracked_level_with_the_weight_held(kind):
    """Rates integrate into the attitude reference, so either law's angle loop keeps the
    heading on the rate's way: the rate asked is flown (the PID's P-only rate loop alone would
    fall short by the yaw drag, l k6 psi_dot)."""
    rows = fly(kind, None, (0.0, 0.0, 0.5), None, 8.0)
    s = rows[-1]
    assert s[11] == pytest.approx(0.5, abs=0.01)
    assert abs(s[3]) < math.radians(1.0) and abs(s[4]) < math.radians(1.0)
    assert abs(s[8]) < 0.1 and abs(s[2] - 5.0) < 0.5


@pytest.mark.parametrize("kind", ["hybrid-bl", "pid"])
def test_an_attitude_asked_mid_swing_is_reached_without_flipping(kind):
    """Entered while the vehicle rolls at 0.6 rad/s through -13 deg (the hybrid-bl laws'
    ripple in a velocity setpoint, as MAVSDK's offboard example flies it), a 10 deg roll with a
    90 deg turn: the shaped reference starts from the vehicle's own attitude and rates, so the
    roll stays within a few degrees of its way and the altitude is kept."""
    start = State(z=5.0, phi=-0.22, phi_dot=0.6, psi=-math.pi / 2, y_dot=1.0)
    target = (math.radians(10.0), 0.0, 0.0)
    rows = fly(kind, target, (0.0, 0.0, 0.0), HOVER / math.cos(target[0]), 6.0, start)
    assert max(abs(r[3]) for r in rows) < math.radians(16.0)
    assert max(abs(r[3] - target[0]) for r in rows[-250:]) < math.radians(0.5)
    assert abs(rows[-1][5]) < math.radians(0.5)
    assert min(r[2] for r in rows) > 4.5


def fly_altitude_mode(kind: str, sticks_at, t_end: float):
    """ALTCTL on the Eq. 1 plant from a level hover at 5 m: the sticks (x, y, z, r) at each t
    read as PX4's altitude mode reads them (shaping.altitude_sticks), the thrust from the climb
    rate asked (flight.climb_thrust), flown by attitude_step. Rows of (t, the 12 states)."""
    from quadlink.controller.flight import climb_thrust

    laws = make_laws(kind, CFG.nominal, CFG.gains, CFG.pid, CFG.rotor)
    d = make_disturbance(CFG.disturbance, P, "none")
    dt_us = CFG.sim.control_dt_us
    s, w = HOVER_AT_5, (0.0,) * 4
    w_prev = (math.sqrt(P.m * P.g / (4.0 * P.kt)),) * 4
    v, why = modes.altitude_control(modes.Vehicle(armed=True, landed=False), s, 0.0)
    assert why is None and v.custom_mode == 2 << 16 and v.mode_name == "altitude"
    rows = []
    for k in range(round(t_end * 1e6 / dt_us)):
        t = k * dt_us * 1e-6
        sp, vz = shaping.altitude_sticks(*sticks_at(t))
        v = modes.follow_attitude(v, sp, s, dt_us * 1e-6, CFG.gains.attitude_filter_wn)
        out = attitude_step(laws, s, *v.attitude_ref, climb_thrust(laws, s, vz), w_prev)
        w_prev = out.w
        s, w = plant_advance(s, w, out.w, k * dt_us, CFG.sim.physics_dt_us, CFG.sim.substeps,
                             P, CFG.rotor, d)  # fmt: skip
        rows.append((t, *s))
    return rows


@pytest.mark.parametrize("kind", ["hybrid", "pid"])
def test_altitude_mode_tilts_by_the_stick_holds_the_height_and_coasts_level(kind):
    """Forward stick 0.55 (half past the deadzone): pitched half of MPC_MAN_TILT_MAX (17.5 deg)
    the vehicle speeds up along the nose at its height; released, it levels and coasts, Eq. 1's
    drag alone slowing it (altitude mode holds no position); full throttle climbs at
    MPC_Z_VEL_MAX_UP."""

    def sticks(t: float):
        if t < 4.0:
            return (550.0, 0.0, 500.0, 0.0)
        if t < 8.0:
            return (0.0, 0.0, 500.0, 0.0)
        return (0.0, 0.0, 1000.0, 0.0)

    rows = fly_altitude_mode(kind, sticks, 11.0)
    at = {round(r[0], 3): r for r in rows}
    tilted, coasting, climbing = at[3.9], at[7.9], at[10.9]
    assert tilted[5] == pytest.approx(math.radians(17.5), abs=math.radians(1.0))  # theta
    assert tilted[7] > 2.0 and abs(tilted[3] - 5.0) < 0.2  # east, along the nose, at 5 m
    assert max(abs(r[3] - 5.0) for r in rows if r[0] < 8.0) < 0.3
    assert abs(coasting[5]) < math.radians(1.0) and abs(coasting[4]) < math.radians(1.0)
    # Level, nothing but Eq. 1's drag slows it: x'' = -k1 x' / m, so x' decays as exp(-k1 t / m).
    level = at[5.0]
    assert coasting[7] / level[7] == pytest.approx(math.exp(-P.k1 / P.m * 2.9), rel=0.03)
    assert climbing[9] == pytest.approx(3.0, abs=0.2)
